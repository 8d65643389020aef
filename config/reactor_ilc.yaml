# Batch reactor (Eq. 15), ILC baseline: open-loop feed-forward input updated from the previous batch's error.
# Only keys that differ from mlmpc_core.config.DEFAULTS.
learner:
  method: ilc
