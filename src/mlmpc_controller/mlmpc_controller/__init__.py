"""ROS 2 adapter package mlmpc_controller (the numerics live in mlmpc_core)."""
