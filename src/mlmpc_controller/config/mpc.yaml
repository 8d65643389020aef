# Parameters of the MPC node (the campaign config itself comes in as config_file).
/**/mpc:
  ros__parameters:
    use_sim_time: true      # follows the plant's /clock
