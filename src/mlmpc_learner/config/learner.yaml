# Parameters of the learner node (the campaign config itself comes in as config_file).
/**/learner:
  ros__parameters:
    use_sim_time: true      # follows the plant's /clock
    end_timeout_s: 10.0     # wait for a batch's last messages after its END event
    service_timeout_s: 30.0 # wait for the plant's and the MPC's services at start-up
