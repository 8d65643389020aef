"""Reactive batch distillation column (the paper case study): thermo, kinetics, column, extents, plant."""
