"""Nonlinear batch reactor of Eq. 15 (Oh & Lee example), the plant of the illustrative example.

    dT/dt  = -theta (T - Tj) + d,   d = -(dHV/MCp) k0 exp(-E/R / (T + 273.15)) CA^2
    dCA/dt = -k0 exp(-E/R / (T + 273.15)) CA^2

x = [T degC, CA mol/l], u = Tj degC, theta = UA/MCp (1/min), p = cfg.reactor.
Each sample is integrated with the input held (ZOH) by a stiff implicit method with the
analytic Jacobian, at the tolerances of the config.
"""
from __future__ import annotations

import math

import numpy as np

from ...data import Measurement
from ...plants.guards import check_next_sample, check_start, check_truth_batch, \
    one_finite_input
from ...plants.zoh import zoh_step

KELVIN = 273.15


def _rate_constant(T, p):
    return p.k0 * np.exp(-p.E_R / (np.asarray(T, dtype=float) + KELVIN))


def reaction_heat(T, CA, p: dict):
    """d = -(dHV/MCp) k0 exp(-E/R/(T+273.15)) CA^2 in K/min, element-wise over arrays."""
    CA = np.asarray(CA, dtype=float)
    return -p.dHV_MCp * _rate_constant(T, p) * CA * CA


def reactor_rhs(t, x, u, theta, p: dict) -> np.ndarray:
    T, CA = x[0], x[1]
    rate = _rate_constant(T, p) * CA * CA  # mol/(l min)
    return np.array([-theta * (T - u) - p.dHV_MCp * rate, -rate])


def reactor_stages(u, theta, p):
    """(ts, X) -> reactor_rhs at each row of X, as one (rows, 2) array: the same operations
    on Python floats (exact as numpy's) with numpy's exp, in fewer calls."""
    k0, E_R, h = p.k0, p.E_R, p.dHV_MCp
    exp = np.exp

    def stages(ts, X):
        rows = []
        for T, CA in X.tolist():
            rate = float(k0 * exp(-E_R / (T + KELVIN))) * CA * CA
            rows.append((-theta * (T - u) - h * rate, -rate))
        return np.array(rows)
    return stages


def reactor_jacobian(t, x, u, theta, p: dict) -> np.ndarray:
    """d(rhs)/dx, 2x2."""
    T, CA = x[0], x[1]
    kT = _rate_constant(T, p)
    tk = T + KELVIN
    dr_dT = kT * CA * CA * p.E_R / (tk * tk)
    dr_dCA = 2.0 * kT * CA
    h = p.dHV_MCp
    return np.array([[-theta - h * dr_dT, -h * dr_dCA],
                     [-dr_dT, -dr_dCA]])


def reactor_derivatives(theta: float, p: dict):
    """(x, u) -> (f, df/dx, df/du) of Eq. 15 in scalar Python (the exact-model bound's
    prediction integrates it several hundred times per sample)."""
    k0, E_R, dHV = p.k0, p.E_R, p.dHV_MCp
    f_u = (theta, 0.0)

    def derivatives(x, u):
        T, CA = x[0], x[1]
        kk = k0 * math.exp(-E_R / (T + KELVIN))
        r = kk * CA * CA
        rT = r * E_R / (T + KELVIN) ** 2
        rC = 2.0 * kk * CA
        return ((-theta * (T - u) - dHV * r, -r),
                ((-theta - dHV * rT, -dHV * rC), (-rT, -rC)),
                f_u)
    return derivatives


class ReactorPlant:
    """Batch reactor simulator: start_batch(batch) -> Measurement at k=0, step(u) -> k+1."""

    nx, ny, nu = 2, 1, 1

    def __init__(self, cfg, method: str | None = None):
        self.cfg = cfg
        self.p = cfg.reactor
        self.n_samples = cfg.n_samples
        self.dt = float(cfg.plant.dt)
        self.seed = int(cfg.seed)
        self.method = method or self.p.ode_method
        self.batch = None
        self.k = 0
        self.theta = None
        self._x_true = None
        self._noise = None
        self._u = None

    def _measure(self) -> Measurement:
        x = self._x_true[self.k]
        n = self._noise[self.k]
        T_meas = x[0] + self.p.noise_std * n[0]
        CA_meas = x[1] + self.p.ca_noise_std * n[1]
        return Measurement(batch=self.batch, k=self.k, t=self.k * self.dt,
                           y=np.array([T_meas]), x=np.array([T_meas, CA_meas]))

    SCENARIO_KEYS = ('theta', 'T0', 'CA0')

    def start_batch(self, batch: int, **scenario) -> Measurement:
        """Reset to the initial state and start `batch`. The scenario may override the
        schedule's theta and the initial conditions T0 / CA0 of this batch only."""
        batch = check_start(batch, scenario, self.SCENARIO_KEYS)
        K = self.n_samples
        self.batch = batch
        self.k = 0
        self.theta = float(scenario.get('theta', self.cfg.theta_for_batch(batch)))
        # all noise of the batch drawn up front in one fixed order (row k: T, CA), so a
        # separate process with the same seed and batch sees exactly the same numbers
        rng = np.random.default_rng(self.cfg.plant.noise_stream(self.seed, batch))
        self._noise = rng.standard_normal((K + 1, 2))
        self._x_true = np.full((K + 1, 2), np.nan)
        self._x_true[0] = [scenario.get('T0', self.p.T0), scenario.get('CA0', self.p.CA0)]
        self._u = np.full(K, np.nan)
        return self._measure()

    def step(self, u) -> Measurement:
        check_next_sample(self)
        tj = one_finite_input(u, 'reactor input')
        x_next = zoh_step(reactor_rhs, reactor_jacobian, self._x_true[self.k], self.dt,
                          (tj, self.theta, self.p),
                          method=self.method, rtol=self.p.rtol,
                          atol=self.p.atol, where=f'batch {self.batch} sample {self.k}',
                          stages=reactor_stages(tj, self.theta, self.p))
        self._u[self.k] = tj
        self.k += 1
        self._x_true[self.k] = x_next
        return self._measure()

    def truth(self, batch: int) -> dict:
        """True theta, true reaction heat d at each sample start, noise-free states and
        output of the last simulated batch (samples not simulated yet are NaN). Figures
        and summaries only."""
        check_truth_batch(self, batch)
        x = self._x_true.copy()
        return {'theta': float(self.theta),
                'd': reaction_heat(x[:-1, 0], x[:-1, 1], self.p),
                'x': x,
                'y': x[:, :1].copy(),  # the true (noise-free) output T
                'u': self._u.copy()}
