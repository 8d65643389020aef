# Method 3's gains tuned on training seeds 0-4 (mean error_norm of batches 2-10), the
# tuned config then checked against the default on held-out seeds 100-109:
#   mlmpc-study tune studies/tune_m3.yaml --out runs/tune_m3
base: config/reactor_m3.yaml
set: {output.figures: false, output.trajectories: false}
axes:
  seed: {range: [0, 5]}
tune:
  space:
    learner.m3.gamma_theta: {low: 0.01, high: 10.0, log: true}
    learner.m3.lambda_d: {low: 0.05, high: 1.0}
    learner.m3.smooth_cutoff: {low: 0.02, high: 0.5, log: true}
  objective: {metric: error_norm, batches: [2, 10]}
  trials: 40
  heldout: {seed: {range: [100, 110]}}
