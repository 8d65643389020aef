# Method 1 on the tuning runs' held-out seeds 100-109: the reference of the tuned
# methods' held-out checks (same seeds, same 10 x 400 campaign):
#   mlmpc-study run studies/heldout_m1.yaml --out runs/heldout_m1
base: config/reactor_m1.yaml
set: {output.figures: false, output.trajectories: false}
axes:
  seed: {range: [100, 110]}
