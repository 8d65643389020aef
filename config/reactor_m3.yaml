# Batch reactor (Eq. 15), Method 3 (Eq. 21): adaptive update of theta_hat (projection) and d_hat in the batch direction.
# Only keys that differ from mlmpc_core.config.DEFAULTS.
learner:
  method: m3
