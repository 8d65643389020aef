# Parameters of the plant node (the campaign config itself comes in as config_file).
/**/plant:
  ros__parameters:
    timing_mode: lockstep   # lockstep | realtime
    input_timeout_s: 5.0    # lockstep: wall seconds to wait for the input of a sample
    rate_factor: 1.0        # realtime: sim seconds per wall second
    sample_phase: -1.0      # realtime: samples at this fraction of the period (< 0: off)
    min_measurement_subscribers: 2  # MPC + learner must hear sample 0 before a batch starts
