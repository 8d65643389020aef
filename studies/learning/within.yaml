# Adaptation within the batch (docs/LEARNING.md, section 2): the default campaign
# (fouling 0.09 -> 0.05 before batch 7), the online adaptation off and on, against the
# exact-model bound (nmpc) of the same seed; m1, m1_ls, m2; seeds 0-4 and noise-free.
#   mlmpc-study run studies/learning/within.yaml --out runs/learning/within
base: ../../config/reactor_default.yaml
set: {output.figures: false}
zip:
  - learner.method: [nmpc, m1, m1, m1_ls, m1_ls, m2, m2]
    mpc.online_adaptation: [false, false, true, false, true, false, true]
  - label: [s0, s1, s2, s3, s4, nf]
    seed: [0, 1, 2, 3, 4, 0]
    reactor.noise_std: [0.1, 0.1, 0.1, 0.1, 0.1, 0.0]
    reactor.ca_noise_std: [0.002, 0.002, 0.002, 0.002, 0.002, 0.0]
