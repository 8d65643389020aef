# Method 3 over a wider space, aimed at batch 6 (the last batch before the fouling step):
# its gains, the projection's boundary layer eps and the MPC's batch-to-batch weight R,
# the objective the mean error_norm of batches 2-6 (the learning from theta_hat0 = 3;
# batches 7-10 do not enter it, so the training campaigns stop at 6), on training seeds
# 0-2; checked on held-out seeds 100-109, which the search never sees:
#   mlmpc-study tune studies/tune_m3_wide.yaml --out runs/tune_m3_wide
# Why wider: at theta_hat = 3 the model's x follows u, so the gradient of the prediction
# error in theta almost vanishes and the default space's best trials learn mostly d_hat;
# gamma_theta up to 100 lets theta_hat move from there, lambda_d up to 1.5 (the update
# contracts for 0 < lambda_d < 2 on an exact model), and a larger R keeps the inputs
# close to the last batch's, for which the learned d_hat is right.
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
  objective: {metric: error_norm, batches: [2, 6]}
  trials: 30
  heldout: {seed: {range: [100, 110]}}
