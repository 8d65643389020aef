# Batch reactor (Eq. 15), Method 3 (Eq. 21) with the best trial of
#   mlmpc-study tune studies/tune_m3_wide.yaml --out runs/tune_m3_wide
# (trial 21 of the file's 30; objective: mean error_norm of batches 2-6 over training
# seeds 0-2; held-out check and figures: docs/STUDIES.md "Tuning").
# Only keys that differ from mlmpc_core.config.DEFAULTS.
learner:
  method: m3
  m3:
    gamma_theta: 0.00681998655842367
    lambda_d: 1.4245025042892507
    smooth_cutoff: 0.05059612097885384
    eps: 0.08861760705675852
mpc:
  R: 14244.611439848453
