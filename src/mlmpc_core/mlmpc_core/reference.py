"""The reference trajectory r_k sampled at the batch's sample times."""
from __future__ import annotations

import numpy as np

from .case_study import points_reference, sample_times

__all__ = ['reference_trajectory', 'sample_times', 'points_reference']


def reference_trajectory(cfg) -> np.ndarray:
    """r_k at t_k = k dt, k = 0..K, (K+1,), as the case study defines it."""
    return np.asarray(cfg.case_study.reference(cfg), dtype=float)
