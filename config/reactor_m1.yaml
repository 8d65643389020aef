# Batch reactor (Eq. 15), Method 1 (Eq. 8, 17): theta known as in the paper, d_hat from measured T and CA.
# Only keys that differ from mlmpc_core.config.DEFAULTS.
learner:
  method: m1
