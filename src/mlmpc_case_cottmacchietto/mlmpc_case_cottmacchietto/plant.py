"""The Cott-Macchietto batch reactor as a batch plant (same interface as the reactor's).

x = [T degC, MA, MB, MC, MD kmol], y = [T], u = Tj degC held over each sample (ZOH).
Each sample is integrated by a stiff implicit method with the analytic Jacobian.
The measurement carries T and the four holdups, each with its own Gaussian noise: the
holdups are what Method 1 of this case reads (the paper's Method 1 on the batch reactor
reads the measured concentration the same way).
"""
from __future__ import annotations

import numpy as np

from mlmpc_core.data import Measurement
from mlmpc_core.plants.guards import check_next_sample, check_start, check_truth_batch, \
    one_finite_input
from mlmpc_core.plants.zoh import zoh_step

from . import model as M
from .settings import params, ua_for_batch


class CottMacchiettoPlant:
    """start_batch(batch) -> Measurement at k=0, step(Tj) -> k+1, truth(batch) for figures."""

    nx, ny, nu = 5, 1, 1
    SCENARIO_KEYS = ('T0', 'MA0', 'MB0', 'UA')

    def __init__(self, cfg, method: str | None = None):
        self.cfg = cfg
        self.s = cfg.case
        self.p = params(cfg)
        self.n_samples = cfg.n_samples
        self.dt = float(cfg.plant.dt)
        self.seed = int(cfg.seed)
        self.method = method or self.s.ode_method
        self.noise = np.array([self.s.T_noise_std] + [self.s.M_noise_std] * 4)
        self.batch = None
        self.k = 0
        self.theta = float('nan')
        self.UA = None
        self._x = None
        self._noise = None
        self._u = None

    def _measure(self) -> Measurement:
        xm = self._x[self.k] + self.noise * self._noise[self.k]
        return Measurement(batch=self.batch, k=self.k, t=self.k * self.dt,
                           y=np.array([xm[0]]), x=xm)

    def start_batch(self, batch: int, **scenario) -> Measurement:
        """Charge the reactor and start `batch`. The scenario may override the charge
        (T0, MA0, MB0) and the heat-transfer UA of this batch only."""
        batch = check_start(batch, scenario, self.SCENARIO_KEYS)
        K, p = self.n_samples, self.p
        self.batch = batch
        self.k = 0
        self.UA = float(scenario.get('UA', ua_for_batch(self.cfg, batch)))
        # the whole batch's noise up front in a fixed order (row k: T, MA, MB, MC, MD), so
        # another process with the same seed and batch sees the same numbers
        rng = np.random.default_rng(self.cfg.plant.noise_stream(self.seed, batch))
        self._noise = rng.standard_normal((K + 1, 5))
        self._x = np.full((K + 1, 5), np.nan)
        self._x[0] = [scenario.get('T0', p['T0']), scenario.get('MA0', p['MA0']),
                      scenario.get('MB0', p['MB0']), p['MC0'], p['MD0']]
        self.theta = float(M.theta_of(self._x[0, 1:], self.UA, p))
        self._u = np.full(K, np.nan)
        return self._measure()

    def step(self, u) -> Measurement:
        check_next_sample(self)
        tj = one_finite_input(u, 'jacket temperature')
        x_next = zoh_step(M.rhs, M.jacobian, self._x[self.k], self.dt, (tj, self.UA, self.p),
                          method=self.method, rtol=self.s.rtol, atol=self.s.atol,
                          where=f'batch {self.batch} sample {self.k}')
        self._u[self.k] = tj
        self.k += 1
        self._x[self.k] = x_next
        return self._measure()

    def truth(self, batch: int) -> dict:
        """True states, theta_k = UA / MCp_k and d_k = Qr_k / MCp_k at each sample start
        of the last simulated batch (NaN where not simulated yet). Figures only."""
        check_truth_batch(self, batch)
        x = self._x.copy()
        theta_k = M.theta_of(x[:-1, 1:], self.UA, self.p)
        return {'theta': float(self.theta),
                'd': M.d_of(x[:-1, 0], x[:-1, 1:], self.p),
                'x': x,
                'u': self._u.copy(),
                'y': x[:, :1].copy(),
                'arrays': {'theta': theta_k, 'UA': np.array([self.UA])}}
