"""ML-MPC numerical core: plants, the ML-MPC QP, estimators and the batch loop (no ROS)."""
