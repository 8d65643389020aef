# The ML-MPC methods over three levels of measurement noise and 25 seeds: 300 cells.
base: config/reactor_default.yaml
set: {output.figures: false, output.trajectories: false}
axes:
  learner.method: [m1, m1_ls, m2, m3]
  reactor.noise_std: [0.0, 0.1, 0.3]
  seed: {range: [0, 25]}
