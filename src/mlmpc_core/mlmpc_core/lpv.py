"""Exact zero-order-hold discretisation of the LPV model dx/dt = -theta (x - u) + d.

Over one sample with theta, u, d held constant:
    x+ = a x + (1 - a) u + bd d,   a = exp(-theta dt),  bd = (1 - a) / theta
(bd -> dt as theta -> 0). expm1 keeps 1 - a accurate for small theta dt.
"""
from __future__ import annotations

import numpy as np


def zoh(theta, dt: float):
    """(a, b, bd) for theta (scalar or array): x+ = a x + b u + bd d, b = 1 - a."""
    theta = np.asarray(theta, dtype=float)
    x = theta * dt
    b = -np.expm1(-x)  # 1 - a without cancellation
    a = 1.0 - b
    small = np.abs(x) < 1e-8
    with np.errstate(divide='ignore', invalid='ignore'):
        ratio = np.where(small, 1.0 - 0.5 * x, b / np.where(small, 1.0, x))  # (1-a)/(theta dt)
    bd = dt * ratio
    if a.ndim == 0:
        return float(a), float(b), float(bd)
    return a, b, bd


def step(x, u, theta, d, dt: float):
    """One ZOH sample of the LPV model (element-wise over arrays)."""
    a, b, bd = zoh(theta, dt)
    return a * np.asarray(x, float) + b * np.asarray(u, float) + bd * np.asarray(d, float)


def simulate(x0: float, u, theta_hat, d_hat, dt: float) -> np.ndarray:
    """Open-loop LPV trajectory: x_0 = x0, x_{k+1} = a_k x_k + b_k u_k + bd_k d_k, (K+1,).

    u, theta_hat, d_hat are (K,) (scalars are broadcast).
    """
    u = np.asarray(u, dtype=float).reshape(-1)
    theta_hat = np.asarray(theta_hat, dtype=float).reshape(-1)
    d_hat = np.asarray(d_hat, dtype=float).reshape(-1)
    K = max(u.size, theta_hat.size, d_hat.size)
    u, theta_hat, d_hat = (np.broadcast_to(v, (K,)) for v in (u, theta_hat, d_hat))
    a, b, bd = zoh(theta_hat, dt)
    a, b, bd = np.atleast_1d(a), np.atleast_1d(b), np.atleast_1d(bd)
    x = np.empty(K + 1)
    x[0] = float(x0)
    forcing = b * u + bd * d_hat
    for k in range(K):
        x[k + 1] = a[k] * x[k] + forcing[k]
    return x
