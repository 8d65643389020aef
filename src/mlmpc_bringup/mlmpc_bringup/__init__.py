"""Bring-up of the ML-MPC node graph (process management; no numerics)."""
