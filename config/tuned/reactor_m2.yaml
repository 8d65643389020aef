# Batch reactor (Eq. 15), Method 2 with the best trial of
#   mlmpc-study tune studies/tune_m2.yaml --out runs/tune_m2
# (trial 35 of the file's 40; objective: mean error_norm of batches 2-10 over training
# seeds 0-4; held-out check: docs/STUDIES.md "Tuning").
# Only keys that differ from mlmpc_core.config.DEFAULTS.
learner:
  method: m2
  m2:
    lambda: 1.739282236736521
    filter_cutoff: 0.22791160230459898
    prefilter_cutoff: 0.17072252509233377
