# Batch reactor (Eq. 15), no learning: ML-MPC with the initial model in every batch.
# Only keys that differ from mlmpc_core.config.DEFAULTS.
learner:
  method: none
