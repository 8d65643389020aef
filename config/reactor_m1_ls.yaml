# Batch reactor (Eq. 15), Method 1 with theta_hat estimated by least squares instead of taken from the plant.
# Only keys that differ from mlmpc_core.config.DEFAULTS.
learner:
  method: m1_ls
