# Batch reactor (Eq. 15) with the paper's default method (Method 1).
# Only keys that differ from mlmpc_core.config.DEFAULTS.
learner:
  method: m1
