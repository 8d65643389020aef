# Warm start from another unit (docs/LEARNING.md, section 1). Unit A (the default plant,
# theta 0.09, 6 batches, seed s) is the source; unit B (theta 0.07, seed s + 5) runs
# 3 batches cold and 3 warm-started from A's folder; m1_ls and m2; default noise for
# seeds 0-4, and noise-free.
#   mlmpc-study run studies/learning/warm.yaml --out runs/learning/warm
base: ../../config/reactor_default.yaml
set: {batches: 3, reactor.theta_schedule: {1: 0.07}, output.figures: false}
sources:
  unit_a: {batches: 6, reactor.theta_schedule: {1: 0.09, 7: 0.05}}
axes:
  learner.method: [m1_ls, m2]
  learner.warm_start: [null, {source: unit_a}]
zip:
  - label: [s0, s1, s2, s3, s4, nf]
    seed: [5, 6, 7, 8, 9, 5]
    sources.unit_a.seed: [0, 1, 2, 3, 4, 0]
    reactor.noise_std: [0.1, 0.1, 0.1, 0.1, 0.1, 0.0]
    reactor.ca_noise_std: [0.002, 0.002, 0.002, 0.002, 0.002, 0.0]
