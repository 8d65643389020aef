"""ROS adapters shared by the ML-MPC nodes (names, QoS, conversions, config parameter)."""
