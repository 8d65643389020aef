# Every method and baseline on the default reactor campaign (10 batches, the fouling
# step theta 0.09 -> 0.05 at batch 7), over 5 seeds of the plant noise:
#   mlmpc-study run studies/compare_methods.yaml --out runs/compare
#   mlmpc-study report runs/compare      # error_norm per batch per method, median + IQR
base: config/reactor_default.yaml
set: {output.figures: false}
axes:
  learner.method: [m1, m1_ls, m2, m3, ilmpc, ilc, none, nmpc]
  seed: {range: [0, 5]}
