# Method 2's identification filter and regularisation tuned on training seeds 0-4,
# checked on held-out seeds 100-109:
#   mlmpc-study tune studies/tune_m2.yaml --out runs/tune_m2
base: config/reactor_m2.yaml
set: {output.figures: false, output.trajectories: false}
axes:
  seed: {range: [0, 5]}
tune:
  space:
    learner.m2.lambda: {low: 1.0, high: 300.0, log: true}
    learner.m2.filter_cutoff: {low: 0.02, high: 0.5, log: true}
    learner.m2.prefilter_cutoff: {low: 0.05, high: 0.5, log: true}
  objective: {metric: error_norm, batches: [2, 10]}
  trials: 40
  heldout: {seed: {range: [100, 110]}}
