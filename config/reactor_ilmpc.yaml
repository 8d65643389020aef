# Batch reactor (Eq. 15), IL-MPC baseline (Remark 1): theta never re-estimated, disturbance learned from the error.
# Only keys that differ from mlmpc_core.config.DEFAULTS.
learner:
  method: ilmpc
