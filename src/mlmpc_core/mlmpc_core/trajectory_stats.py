"""Small reductions shared by controllers, summaries and nodes."""
from __future__ import annotations

import math

import numpy as np


def median_p99(values) -> dict:
    """{'median', 'p99'} of the finite values; None for both when there are none."""
    a = np.asarray([v for v in values if v is not None and math.isfinite(v)], dtype=float)
    if a.size == 0:
        return {'median': None, 'p99': None}
    return {'median': float(np.median(a)), 'p99': float(np.percentile(a, 99))}


def hold_last(u: np.ndarray, u_before: float) -> np.ndarray:
    """Input trajectory with every never-computed (NaN) sample holding the last input
    applied before it (u_before before the first), as a plant with ZOH would have seen."""
    out = np.asarray(u, dtype=float).copy()
    last = u_before
    for k, value in enumerate(out):
        if np.isfinite(value):
            last = value
        else:
            out[k] = last
    return out
