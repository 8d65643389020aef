# docs/learning.png: unit B (seed 5, theta 0.07, fouling to 0.05 at batch 7), m1_ls,
# cold or warm-started from unit A (the default plant, 6 batches, seed 0), with the
# adaptation within the batch off or on.
#   mlmpc-study run studies/learning/figure.yaml --out runs/learning/figure
base: ../../config/reactor_default.yaml
set: {output.figures: false, learner.method: m1_ls, seed: 5,
      reactor.theta_schedule: {1: 0.07, 7: 0.05}}
sources:
  unit_a: {batches: 6, seed: 0, reactor.theta_schedule: {1: 0.09, 7: 0.05},
           mpc.online_adaptation: false}
axes:
  learner.warm_start: [null, {source: unit_a}]
  mpc.online_adaptation: [false, true]
