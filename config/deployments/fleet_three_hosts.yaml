# A fleet of 16 batch units on three hosts: the plants' I/O in the field, the MPCs on a
# control server, the learners (and the historian) on a third. Each role's nodes are
# hosted 8 to a process (docs/DEPLOYMENT.md).
hosts:
  field: [plant]
  control: [mpc]
  historian: [learner]
discovery: multicast
fleet:
  units: 16
  seed: 0
  nodes_per_process: 8
