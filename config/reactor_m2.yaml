# Batch reactor (Eq. 15), Method 2 (Eq. 18-20): L1-regularised identification of theta and d, low-pass filtered.
# Only keys that differ from mlmpc_core.config.DEFAULTS.
learner:
  method: m2
