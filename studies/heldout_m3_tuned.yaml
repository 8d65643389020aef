# The tuned Method 3 (config/tuned/reactor_m3.yaml, searched on 6-batch campaigns) over
# the full 10 x 400 campaign with the fouling step, on the held-out seeds 100-109:
#   mlmpc-study run studies/heldout_m3_tuned.yaml --out runs/heldout_m3_tuned
base: config/tuned/reactor_m3.yaml
set: {output.figures: false, output.trajectories: false}
axes:
  seed: {range: [100, 110]}
