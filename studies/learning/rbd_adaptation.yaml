# The 15-batch RBD campaign (config/rbd_m1.yaml) with the adaptation within the batch
# off and on (docs/LEARNING.md).
#   mlmpc-study run studies/learning/rbd_adaptation.yaml --out runs/learning/rbd_adaptation
base: ../../config/rbd_m1.yaml
set: {output.figures: false}
axes:
  mpc.online_adaptation: [false, true]
