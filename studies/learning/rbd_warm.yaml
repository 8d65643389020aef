# Warm start on the reactive batch distillation (docs/LEARNING.md): the source runs 3
# batches of config/rbd_m1.yaml (nominal charge); the new unit has the 10 % larger wet
# charge (22 / 22 kmol, 1 kmol water) and runs 2 batches, cold and warm-started.
#   mlmpc-study run studies/learning/rbd_warm.yaml --out runs/learning/rbd_warm
base: ../../config/rbd_m1.yaml
set: {output.figures: false, batches: 2, seed: 5, rbd.ic_schedule: {},
      rbd.n_acid0: 22.0, rbd.n_glycol0: 22.0, rbd.n_water0: 1.0}
sources:
  nominal:   # config/rbd_m1.yaml's own charge and schedule
    batches: 3
    seed: 0
    rbd.n_acid0: 20.0
    rbd.n_glycol0: 20.0
    rbd.n_water0: 0.0
    rbd.ic_schedule:
      11: {n_acid0: 22.0, n_glycol0: 22.0, n_water0: 1.0}
      14: {n_acid0: 19.0, n_glycol0: 19.0}
axes:
  learner.warm_start: [null, {source: nominal}]
