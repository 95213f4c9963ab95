# Written by tools/tune_gains.py (do not edit by hand: re-run it); read by `auvms benchmark`.
procedure: 'tools/tune_gains.py: per variant its own law gains as scalar multipliers on the config/auvms.yaml values;
  stage 1: the config values + 15 log-uniform draws in [1/4, 4] (rng 14); stage 2: 8 draws in [1/1.5, 1.5] around
  the stage-1 best (rng 15); objective: mean RMS task error after 10 s on the paper scenario, seeds [101, 102],
  full s'
evaluations_per_variant: 24
runs_per_evaluation: 2
wall_time_s: 265.0
cpu_count: 2
commit: 4df7c55
date: '2026-12-15'
variants:
  pid:
    gains:
      pid_kp:
      - 1862.0
      - 1862.0
      pid_ki:
      - 1034.0
      - 1034.0
      pid_kd:
      - 288.6
      - 288.6
    objective_rms_mm: 6.2186
    config_values_rms_mm: 29.3473
    evaluations: 24
  pid_nullspace:
    gains:
      pid_kp:
      - 652.2
      - 652.2
      pid_ki:
      - 2327.0
      - 2327.0
      pid_kd:
      - 326.9
      - 326.9
    objective_rms_mm: 1.0502
    config_values_rms_mm: 1.4673
    evaluations: 24
  paper_no_estimator_nullspace:
    gains:
      gamma:
      - 9.311
      - 9.311
      kc:
      - 7.756
      - 7.756
    objective_rms_mm: 1.1484
    config_values_rms_mm: 8.613
    evaluations: 24
  paper:
    gains:
      gamma:
      - 3.579
      - 3.579
      kc:
      - 8.91
      - 8.91
      ko:
      - 124.3
      - 124.3
    objective_rms_mm: 1.2352
    config_values_rms_mm: 6.656
    evaluations: 24
  paper_nullspace:
    gains:
      gamma:
      - 4.356
      - 4.356
      kc:
      - 1.999
      - 1.999
      ko:
      - 174.3
      - 174.3
    objective_rms_mm: 0.9906
    config_values_rms_mm: 1.1275
    evaluations: 24
  smc:
    gains:
      smc_lambda:
      - 7.964
      - 7.964
      smc_k:
      - 4.627
      - 4.627
      smc_eta: 1.929
      smc_phi: 0.01146
    objective_rms_mm: 1.3241
    config_values_rms_mm: 16.6099
    evaluations: 24
