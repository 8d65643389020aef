"""Acceptance check of a model update before it may replace the controller's model."""
from __future__ import annotations

import numpy as np

from .data import LpvModel
from .methods import method_of


def model_rejection(model: LpvModel, cfg, expected_batch: int | None = None) -> str:
    """Why `model` must be refused for the next batch, or '' if it is acceptable.

    Checks the batch index, the trajectories' length against the batch's sample count,
    finite values, theta_hat inside [theta_min, theta_max], the optional u_ff / b_hat, and
    u_ff where ILC needs it."""
    K = cfg.n_samples
    ln = cfg.learner
    if expected_batch is not None and model.batch != expected_batch:
        return f'model is for batch {model.batch}, expected batch {expected_batch}'
    for name in ('theta_hat', 'd_hat'):
        values = getattr(model, name)
        if values.shape != (K,):
            return f'{name} has {values.size} values, the batch has {K} samples'
        if not np.all(np.isfinite(values)):
            bad = int(np.flatnonzero(~np.isfinite(values))[0])
            return f'{name} is not finite at sample {bad}'
    lo, hi = ln.theta_min, ln.theta_max
    outside = np.flatnonzero((model.theta_hat < lo) | (model.theta_hat > hi))
    if outside.size:
        k = int(outside[0])
        return (f'theta_hat[{k}] = {model.theta_hat[k]:.6g} outside the bounds '
                f'[{lo:g}, {hi:g}]')
    for name in ('u_ff', 'b_hat'):  # optional trajectories
        values = getattr(model, name)
        if values is None:
            continue
        if values.shape != (K,):
            return f'{name} has {values.size} values, the batch has {K} samples'
        if not np.all(np.isfinite(values)):
            return f'{name} is not finite'
    if model.u_ff is None and method_of(cfg).needs_u_ff:
        return f'learner.method {ln.method} needs a feed-forward trajectory u_ff'
    return ''


def memory_rejection(u_prev, cfg) -> str:
    """Why a batch-to-batch memory (the previous batch's applied input) must be refused,
    or '' (None: no memory sent, the controller keeps its own)."""
    if u_prev is None:
        return ''
    K = cfg.n_samples
    u = np.asarray(u_prev, dtype=float).reshape(-1)
    if u.shape != (K,):
        return f'u_prev has {u.size} values, the batch has {K} samples'
    if not np.all(np.isfinite(u)):
        return 'u_prev is not finite'
    lo, hi = float(cfg.mpc.u_min), float(cfg.mpc.u_max)
    if np.any(u < lo) or np.any(u > hi):
        return f'u_prev outside the input bounds [{lo:g}, {hi:g}]'
    return ''
