# The adaptation at 0.3 degC of sensor noise (docs/LEARNING.md): off, on, and off with
# only batch 7's noise drawn from another stream (plant.noise_redraw_batches), the spread
# that any other batch 7 gives batches 8-10; m1, m1_ls, m2; seeds 0-4.
#   mlmpc-study run studies/learning/noise03.yaml --out runs/learning/noise03
base: ../../config/reactor_default.yaml
set: {output.figures: false, reactor.noise_std: 0.3}
axes:
  learner.method: [m1, m1_ls, m2]
  seed: {range: [0, 5]}
zip:
  - label: ['off', 'on', redraw]
    mpc.online_adaptation: [false, true, false]
    plant.noise_redraw_batches: [[], [], [7]]
