"""Piecewise-linear reference trajectory r_k sampled at the batch's sample times."""
from __future__ import annotations

import numpy as np

from .config import n_samples


def sample_times(cfg: dict) -> np.ndarray:
    """t_k = k * dt in minutes, k = 0..K, (K+1,)."""
    return np.arange(n_samples(cfg) + 1) * float(cfg['plant']['dt'])


def reference_trajectory(cfg: dict) -> np.ndarray:
    """r_k at t_k = k dt, k = 0..K, (K+1,); held at the end values outside the points.
    The RBD with rbd.reference = 'data' uses its stored optimal temperature profile."""
    if cfg['plant']['kind'] == 'rbd' and cfg['rbd']['reference'] == 'data':
        from .plants.rbd.reference import reference_temperature
        return reference_temperature(cfg)
    pts = np.asarray(cfg['reference']['points'], dtype=float)
    return np.interp(sample_times(cfg), pts[:, 0], pts[:, 1])
