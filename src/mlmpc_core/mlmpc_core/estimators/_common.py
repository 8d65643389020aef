"""Shared pieces of the estimators: input checks, the ZOH LPV model, zero-phase filters.

The LPV model of the reactor (Eq. 16) is dx/dt = -theta (x - u) + d with u and d held
over each sample interval, so one step is exactly (ZOH)

    x_{k+1} = a_k x_k + (1 - a_k) u_k + bd_k d_k,   a_k = exp(-theta_k dt),
    bd_k = (1 - a_k) / theta_k  (= dt at theta = 0).

The trapezoidal (bilinear) difference equation used by m1_ls and m2,

    (x_{k+1} - x_k) / dt = g (u_k - (x_k + x_{k+1}) / 2) + q_k ,

is the same ZOH model re-parametrised, not an approximation of it:
theta = (2/dt) artanh(g dt/2) and d_k = q_k * h coth(h), h = theta dt / 2.
It is linear in (g, q) and its regressor (u - mean of the two samples) is
uncorrelated with the white-noise part of the left-hand side, which removes the
errors-in-variables bias an Euler regressor (u - x_k) has on noisy temperature data.
"""
from __future__ import annotations

import math

import numpy as np

from .. import lpv as _lpv
from ..case_study import case_of
from ..data import BatchData, LpvModel


def zoh_coefficients(theta, dt: float):
    """(a, bd) of the exact ZOH step for theta (array), the MPC's own lpv.zoh."""
    a, _, bd = _lpv.zoh(np.atleast_1d(np.asarray(theta, dtype=float)), dt)
    return a, bd


def simulate_lpv(x0: float, u, theta, d, dt: float) -> np.ndarray:
    """Output of the ZOH LPV model over a batch (lpv.simulate): (K+1,) from x0."""
    return _lpv.simulate(x0, u, theta, d, dt)


def theta_from_bilinear(g: float, dt: float) -> float:
    """ZOH theta of the trapezoidal gain g: theta = (2/dt) artanh(g dt/2)."""
    h = min(max(g * dt / 2.0, 0.0), 1.0 - 1e-15)
    return 2.0 / dt * math.atanh(h)


def bilinear_d_factor(theta: float, dt: float) -> float:
    """d = q * factor: h coth(h) with h = theta dt/2 (1 at theta = 0)."""
    h = theta * dt / 2.0
    return 1.0 + h * h / 3.0 if h < 1e-6 else h / math.tanh(h)


def zero_phase_lowpass(x, order: int, cutoff: float) -> np.ndarray:
    """Butterworth low-pass run forwards and backwards (filtfilt): no phase lag.

    cutoff is a fraction of the Nyquist frequency; the edges use odd padding
    (scipy default), which keeps the end values and slopes of the signal.
    """
    x = np.asarray(x, dtype=float)
    if cutoff >= 1.0:
        return x.copy()
    from scipy import signal  # imported here: a campaign that never filters skips its import
    b, a = signal.butter(int(order), float(cutoff))
    padlen = min(3 * max(len(a), len(b)), x.size - 1)
    return signal.filtfilt(b, a, x, padlen=padlen)


def check_batch(data: BatchData, K: int, need_x_cols: int = 1) -> None:
    """Refuse a BatchData whose shapes or values a learner cannot use (ValueError)."""
    if not isinstance(data, BatchData):
        raise ValueError(f'expected BatchData, got {type(data).__name__}')
    if isinstance(data.batch, bool) or not isinstance(data.batch, (int, np.integer)) \
            or data.batch < 1:
        raise ValueError(f'BatchData.batch must be an integer >= 1, got {data.batch!r}')
    if not (isinstance(data.dt, (int, float, np.floating)) and math.isfinite(data.dt)
            and data.dt > 0):
        raise ValueError(f'BatchData.dt must be a finite number > 0, got {data.dt!r}')
    shapes = {'t': (K + 1,), 'y': (K + 1, 1), 'u': (K, 1), 'reference': (K + 1, 1)}
    for name, shape in shapes.items():
        arr = np.asarray(getattr(data, name))
        if arr.shape != shape:
            raise ValueError(f'BatchData.{name} must have shape {shape}, got {arr.shape}')
    x = np.asarray(data.x)
    if x.ndim != 2 or x.shape[0] != K + 1 or x.shape[1] < need_x_cols:
        raise ValueError(f'BatchData.x must have shape ({K + 1}, >={need_x_cols}), got {x.shape}')
    for name in ('t', 'y', 'x', 'u', 'reference'):
        arr = np.asarray(getattr(data, name), dtype=float)
        if not np.all(np.isfinite(arr)):
            raise ValueError(f'BatchData.{name} holds non-finite values')


def check_model(model: LpvModel, K: int, batch: int | None = None) -> None:
    if not isinstance(model, LpvModel):
        raise ValueError(f'expected LpvModel, got {type(model).__name__}')
    for name in ('theta_hat', 'd_hat'):
        arr = getattr(model, name)
        if arr.shape != (K,):
            raise ValueError(f'LpvModel.{name} must have shape ({K},), got {arr.shape}')
        if not np.all(np.isfinite(arr)):
            raise ValueError(f'LpvModel.{name} holds non-finite values')
    if batch is not None and model.batch != batch:
        raise ValueError(f'model is for batch {model.batch}, data are from batch {batch}')


class Estimator:
    """Base: initial model and the checks every update does first."""

    method = 'base'

    def __init__(self, cfg):
        self.cfg = cfg
        self.K = cfg.n_samples
        self.dt = float(cfg.plant.dt)
        ln = cfg.learner
        self.theta_min = float(ln.theta_min)
        self.theta_max = float(ln.theta_max)

    def initial_model(self) -> LpvModel:
        """Batch 1: the constant learner.theta_hat0 / d_hat0 and, for a case study of the
        input-gain form (Eq. 26), its nominal input gain."""
        ln = self.cfg.learner
        b = case_of(self.cfg).nominal_input_gain(self.cfg)
        return LpvModel(batch=1, theta_hat=np.full(self.K, float(ln.theta_hat0)),
                        d_hat=np.full(self.K, float(ln.d_hat0)),
                        b_hat=None if b is None else np.full(self.K, float(b)))

    def _arrays(self, data: BatchData, model: LpvModel, need_x_cols: int = 1):
        """Checked (y, x, u) as float arrays: y (K+1,), x (K+1, nx), u (K,)."""
        check_batch(data, self.K, need_x_cols)
        check_model(model, self.K, data.batch)
        if abs(float(data.dt) - self.dt) > 1e-12 * self.dt:
            raise ValueError(f'BatchData.dt = {data.dt} differs from plant.dt = {self.dt}')
        y = np.asarray(data.y, dtype=float)[:, 0].copy()
        x = np.asarray(data.x, dtype=float).copy()
        u = np.asarray(data.u, dtype=float)[:, 0].copy()
        return y, x, u

    def update(self, data: BatchData, model: LpvModel) -> LpvModel:  # pragma: no cover
        raise NotImplementedError
