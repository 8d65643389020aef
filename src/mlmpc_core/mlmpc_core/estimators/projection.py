"""Projection operator of Hovakimyan & Cao (L1 Adaptive Control, 2010, App. B), Eq. 14.

For a scalar parameter kept in [theta_min, theta_max] the convex function is centred on
the interval: c = (theta_min + theta_max)/2, r = (theta_max - theta_min)/2,

    f(theta) = ((eps + 1) (theta - c)^2 - r^2) / (eps r^2),

so f <= 0 on the inner set |theta - c| <= r / sqrt(1 + eps) and f = 1 exactly on the
bounds (with c = 0 this is the paper's f = ((eps+1) theta^2 - theta_max^2)/(eps theta_max^2)).

    Proj(theta, y) = y - grad f grad f^T y f(theta) / ||grad f||^2   if f > 0 and y grad f > 0
                   = y                                               otherwise.

It never lets the update point outwards at f = 1 and satisfies
(theta* - theta)(Proj(theta, y) - y) <= 0 for every theta* with f(theta*) <= 0.
All functions work element-wise on arrays (one scalar parameter per sample).
"""
from __future__ import annotations

import numpy as np


def _centre_radius(theta_min: float, theta_max: float):
    if not theta_max > theta_min:
        raise ValueError(f'projection needs theta_max > theta_min, got [{theta_min}, {theta_max}]')
    return 0.5 * (theta_min + theta_max), 0.5 * (theta_max - theta_min)


def f_bound(theta, theta_min: float, theta_max: float, eps: float):
    """f(theta) of Eq. 14 (convex, <= 0 inside, = 1 on the bounds)."""
    c, r = _centre_radius(theta_min, theta_max)
    theta = np.asarray(theta, dtype=float)
    return ((eps + 1.0) * (theta - c) ** 2 - r ** 2) / (eps * r ** 2)


def grad_f(theta, theta_min: float, theta_max: float, eps: float):
    c, r = _centre_radius(theta_min, theta_max)
    return 2.0 * (eps + 1.0) * (np.asarray(theta, dtype=float) - c) / (eps * r ** 2)


def proj(theta, y, theta_min: float, theta_max: float, eps: float):
    """Proj(theta, y) element-wise for scalar parameters."""
    if not eps > 0:
        raise ValueError(f'projection needs eps > 0, got {eps}')
    theta = np.asarray(theta, dtype=float)
    y = np.asarray(y, dtype=float)
    f = f_bound(theta, theta_min, theta_max, eps)
    g = grad_f(theta, theta_min, theta_max, eps)
    outward = (f > 0) & (y * g > 0)
    # scalar case: grad f grad f^T y / ||grad f||^2 = y, so the outward part is scaled by 1 - f
    return np.where(outward, y - y * f, y)
