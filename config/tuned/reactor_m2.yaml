# Batch reactor (Eq. 15), Method 2 with the best trial of
#   mlmpc-study tune studies/tune_m2.yaml --out runs/tune_m2 --trials 6
# (trial 3 of 6; objective: mean error_norm of batches 2-10 over training seeds 0-4;
# held-out check: docs/STUDIES.md "Tuning").
# Only keys that differ from mlmpc_core.config.DEFAULTS.
learner:
  method: m2
  m2:
    lambda: 8.909044664452649
    filter_cutoff: 0.25574909304801713
    prefilter_cutoff: 0.16899152460706698
