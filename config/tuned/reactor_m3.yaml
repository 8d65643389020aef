# Batch reactor (Eq. 15), Method 3 (Eq. 21) with the best trial of
#   mlmpc-study tune studies/tune_m3_b6.yaml --out runs/tune_m3_b6
# (trial 15 of 20; objective: error_norm of batch 6 over training seeds 0-2;
# held-out check and figures: docs/STUDIES.md "Tuning").
# Only keys that differ from mlmpc_core.config.DEFAULTS.
learner:
  method: m3
  m3:
    gamma_theta: 0.0025643223581851182
    lambda_d: 1.3982716207786596
    smooth_cutoff: 0.10730819484869432
    eps: 0.040051474464997176
mpc:
  R: 17213.754328062536
