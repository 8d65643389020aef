"""RBD plant with the campaign interface: start_batch(batch) -> Measurement, step(u) -> Measurement.

u = [Q] reactor heat flow in kW, held over the sample; the reflux follows its profile
(rbd.reflux: 'data' = the optimal profile of data/rbd_reference.npz, or a constant in
kmol/s). y = [T_reactor K] (+ noise). Measurement.x (MEAS_NAMES): reactor T, liquid flow
into the reactor from the tray above and its temperature and composition, vapour flow,
reflux flow, reactor mole numbers - what Method 1 for the RBD may use.
Time: cfg plant.dt and Measurement.t in minutes (as the core), seconds inside.
"""
from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp

from ...data import Measurement
from ...plants.guards import check_next_sample, check_start, check_truth_batch, \
    one_finite_input
from .column import I_NR, I_TR, NY, RbdColumn
from .kinetics import SPECIES

MEAS_NAMES = (['T', 'L_in', 'T_in', 'V', 'L_reflux']
              + [f'n_{s}' for s in SPECIES] + ['x_in_RCOOH1D', 'x_in_RCOOH2D', 'x_in_ROH',
                                                'x_in_H2O'])
IX = {name: i for i, name in enumerate(MEAS_NAMES)}
IC_KEYS = ('n_acid0', 'n_glycol0', 'n_water0', 'T0')


def reflux_profile(cfg) -> np.ndarray:
    """Reflux set value per sample interval (K,) in kmol/s."""
    K = cfg.n_samples
    spec = cfg.rbd.reflux
    if spec == 'data':
        from .reference import load_reference
        ref = load_reference()
        t = (np.arange(K) + 0.5) * float(cfg.plant.dt) * 60.0
        return np.interp(t, ref['t_s'][:-1], ref['reflux'])
    return np.full(K, float(spec))


def initial_conditions(cfg, batch: int) -> dict:
    """The batch's initial charge: rbd.* defaults, overridden by rbd.ic_schedule entries
    whose batch is <= batch (the last one counts, like the reactor's theta schedule)."""
    r = cfg.rbd
    ic = {k: float(getattr(r, k)) for k in IC_KEYS}
    for first, change in sorted(r.ic_schedule.items()):
        if int(first) <= batch:
            ic = {k: float(getattr(r, k)) for k in IC_KEYS}
            ic.update({k: float(v) for k, v in change.items()})
    return ic


class RbdPlant:
    ny, nu = 1, 1
    nx = len(MEAS_NAMES)
    SCENARIO_KEYS = IC_KEYS

    def __init__(self, cfg):
        self.cfg = cfg
        self.p = cfg.rbd
        self.col = RbdColumn(self.p)
        self.n_samples = cfg.n_samples
        self.dt = float(cfg.plant.dt)
        self.dt_s = self.dt * 60.0
        self.seed = int(cfg.seed)
        self.reflux = reflux_profile(cfg)
        self.batch = None
        self.theta = float('nan')  # batch mean of the true theta (the ROS node logs it)
        self.k = 0
        self.nfev = 0

    def _measure(self) -> Measurement:
        Y = self._Y[self.k]
        a = self.col.algebraic(Y)
        T = Y[I_TR] + self.p.noise_std * self._noise[self.k]
        L_ref = self.reflux[min(self.k, self.n_samples - 1)]
        x = np.concatenate([[T, a['L_out'][0, -1], a['TT'][0, -1], a['V'][0],
                             a['L_ref'][0] if self.k < self.n_samples else L_ref],
                            Y[I_NR], a['xT'][0, -1]])
        return Measurement(batch=self.batch, k=self.k, t=self.k * self.dt, y=np.array([T]),
                           x=x)

    def start_batch(self, batch: int, **scenario) -> Measurement:
        batch = check_start(batch, scenario, IC_KEYS, nonneg=True)
        ic = initial_conditions(self.cfg, batch)
        ic.update({k: float(v) for k, v in scenario.items()})
        self.ic = ic
        K = self.n_samples
        self.batch, self.k = batch, 0
        rng = np.random.default_rng(self.cfg.plant.noise_stream(self.seed, batch))
        self._noise = rng.standard_normal(K + 1)
        self._Y = np.full((K + 1, NY), np.nan)
        self._Y[0] = self.col.initial_state(ic['n_acid0'], ic['n_glycol0'], ic['T0'],
                                            float(self.p.tray_weir),
                                            float(self.p.drum0), ic['n_water0'])
        self._u = np.full(K, np.nan)
        self._h = None
        self.theta = float('nan')
        return self._measure()

    def step(self, u) -> Measurement:
        check_next_sample(self)
        self.col.Q = one_finite_input(u, 'RBD input (heat flow, kW)')
        self.col.L_set = float(self.reflux[self.k])
        sol = solve_ivp(self.col.rhs, (0.0, self.dt_s), self._Y[self.k], method='BDF',
                        vectorized=True, rtol=self.p.rtol, atol=self.p.atol,
                        first_step=self._h)
        if not sol.success:
            raise RuntimeError(f'RBD integration failed at batch {self.batch} sample {self.k}: '
                               f'{sol.message}')
        self.nfev += sol.nfev
        # restart the next sample with the last accepted step (capped): BDF's own initial
        # step guess is tiny and costs ~10 steps per sample
        self._h = float(min(np.diff(sol.t)[-1], self.dt_s / 4)) if sol.t.size > 1 else None
        self._u[self.k] = self.col.Q
        self.k += 1
        self._Y[self.k] = sol.y[:, -1]
        m = self._measure()
        if self.k == self.n_samples:
            self.theta = float(np.mean(self.truth(self.batch)['theta_traj']))
        return m

    def truth(self, batch: int) -> dict:
        """The plant's own terms of Eq. 26 at the sample starts, in the MPC's units
        (theta 1/min, alpha K/(kW min), d K/min), the true states and output. Figures and
        summaries only."""
        check_truth_batch(self, batch)
        K = self.n_samples
        done = np.isfinite(self._Y[:K, 0])
        terms = {k: np.full(K, np.nan) for k in ('theta', 'alpha', 'd', 'd_L', 'd_r', 'd_V')}
        if done.any():
            lt = self.col.lpv_terms(self._Y[:K][done].T)
            for k in terms:
                terms[k][done] = 60.0 * lt[k]
        theta_mean = float(np.nanmean(terms['theta'])) if done.any() else float('nan')
        return {'theta': theta_mean, 'theta_traj': terms['theta'], 'd': terms['d'],
                'x': self._Y.copy(), 'u': self._u.copy(),
                'y': self._Y[:, I_TR:I_TR + 1].copy(),  # the true (noise-free) reactor T
                'arrays': {'alpha': terms['alpha'], 'd_L': terms['d_L'], 'd_r': terms['d_r'],
                           'd_V': terms['d_V'], 'theta_traj': terms['theta'],
                           'water': self._Y[:, 7].copy(), 'reflux': self.reflux.copy()}}
