"""ROS 2 adapter package mlmpc_learner (the numerics live in mlmpc_core)."""
