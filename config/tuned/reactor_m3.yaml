# Batch reactor (Eq. 15), Method 3 (Eq. 21) with the best trial of
#   mlmpc-study tune studies/tune_m3_wide.yaml --out runs/tune_m3_wide --trials 12
# (trial 6 of 12; objective: mean error_norm of batches 2-6 over training seeds 0-2;
# held-out check and figures: docs/STUDIES.md "Tuning").
# Only keys that differ from mlmpc_core.config.DEFAULTS.
learner:
  method: m3
  m3:
    gamma_theta: 0.021027036109989305
    lambda_d: 1.172638849679614
    smooth_cutoff: 0.05956425742609299
    eps: 0.013704648392849027
mpc:
  R: 11889.379831773018
