# Batch reactor (Eq. 15), exact-model bound: nonlinear MPC on Eq. 15 with the true theta.
# Only keys that differ from mlmpc_core.config.DEFAULTS.
learner:
  method: nmpc
