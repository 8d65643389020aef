# Two units of a fleet on the three hosts, both in one container per role
# (tests/test_host_agents.py).
hosts:
  field: [plant]
  control: [mpc]
  historian: [learner]
discovery: multicast
fleet:
  units: 2
  seed: 0
  nodes_per_process: 2
