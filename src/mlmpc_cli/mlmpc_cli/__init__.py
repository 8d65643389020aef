"""The ML-MPC commands (setup.py COMMANDS): each module's main(argv=None) returns the exit code."""
