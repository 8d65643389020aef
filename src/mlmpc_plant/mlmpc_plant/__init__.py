"""ROS 2 adapter package mlmpc_plant (the numerics live in mlmpc_core)."""
