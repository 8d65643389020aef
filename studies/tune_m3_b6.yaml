# Method 3 over the space of studies/tune_m3_wide.yaml with the target's own objective:
# the error_norm of batch 6 (the last batch before the fouling step), on training seeds
# 0-2; checked on held-out seeds 100-109, which the search never sees:
#   mlmpc-study tune studies/tune_m3_b6.yaml --out runs/tune_m3_b6
# (tune_m3_wide's mean of batches 2-6 ranks a faster start above a lower batch 6.)
base: config/reactor_m3.yaml
set: {batches: 6, output.figures: false, output.trajectories: false}
axes:
  seed: {range: [0, 3]}
tune:
  space:
    learner.m3.gamma_theta: {low: 0.001, high: 100.0, log: true}
    learner.m3.lambda_d: {low: 0.05, high: 1.5}
    learner.m3.smooth_cutoff: {low: 0.01, high: 0.5, log: true}
    learner.m3.eps: {low: 0.001, high: 0.1, log: true}
    mpc.R: {low: 1.0e+4, high: 1.0e+8, log: true}
  objective: {metric: error_norm, batches: [6, 6]}
  trials: 20
  heldout: {seed: {range: [100, 110]}}
