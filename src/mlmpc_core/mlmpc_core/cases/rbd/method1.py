"""Method 1 for the reactive batch distillation column (Eq. 26).

    dT/dt = -theta_T T + alpha_Q Q + alpha_L L + beta r + kappa V

from the constitutive relations of the reactor's energy balance (column.py),
evaluated on the previous batch's measurements (Measurement.x, plant.MEAS_NAMES):
    C       = sum_j n_j cp_j + C_vessel             (measured holdup n)
    theta_T = L_in cp_in / C                        (liquid from the tray above, its composition)
    alpha_Q = 1 / C                                 -> LpvModel.b_hat
    d'      = [L_in cp_in T_in + sum(-dH) r(n, T) - V sum_j y_j(n, T) lambda_j(T)] / C
with y, lambda from the plant's thermodynamics at the measured composition and T, and
r from its kinetics. Units of the MPC: 1/min, K/(kW min), K/min. Interval values are the
trapezoid of the two sample values (as the reactor's 'mean').
Batch 1: theta_hat = learner.theta_hat0 (poorly chosen constant), alpha from the nominal
charge (rbd.alpha_hat0 or computed), d_hat = learner.d_hat0.
"""
from __future__ import annotations

import numpy as np

from ...data import BatchData, LpvModel
from ...estimators._common import Estimator


def nominal_alpha(cfg) -> float:
    """alpha_Q = 60 / C of the nominal charge, K/(kW min)."""
    v = cfg.rbd.alpha_hat0
    if v is not None:
        return float(v)
    r = cfg.rbd
    C = (r.n_acid0 * r.cp['RCOOH1D'] + r.n_glycol0 * r.cp['ROH']
         + r.n_water0 * r.cp['H2O'] + r.C_vessel)
    return 60.0 / C


class Method1Rbd(Estimator):
    method = 'm1'

    def __init__(self, cfg):
        super().__init__(cfg)
        from .column import RbdColumn
        from .plant import IX
        self.col = RbdColumn(cfg.rbd)  # its constitutive relations only, no states
        self.ix = IX

    def terms(self, x: np.ndarray) -> dict:
        """theta [1/min], alpha [K/(kW min)], d [K/min] per sample from measured x (K+1, nx)."""
        ix, col = self.ix, self.col
        T = x[:, ix['T']]
        n = np.maximum(x[:, ix['n_RCOOH1D']:ix['n_H2O'] + 1], 0.0)
        x_in = x[:, ix['x_in_RCOOH1D']:ix['x_in_H2O'] + 1]
        L_in, T_in, V = x[:, ix['L_in']], x[:, ix['T_in']], x[:, ix['V']]
        C = n @ col.cp + col.C_vessel
        cp_in = x_in @ col.cp_v
        _, y = col.th_R.bubble_point(n / n.sum(axis=1, keepdims=True), T)
        lam = col.th_R.latent_heat(T)[:, col.vol]
        q_rxn = col.kin.heat(col.kin.rates(n, T))
        d = (L_in * cp_in * T_in + q_rxn - V * np.sum(y[:, col.vol] * lam, axis=1)) / C
        return {'theta': 60.0 * L_in * cp_in / C, 'alpha': 60.0 / C, 'd': 60.0 * d}

    def update(self, data: BatchData, model: LpvModel) -> LpvModel:
        _, x, _ = self._arrays(data, model, need_x_cols=len(self.ix))
        f = self.terms(x)
        mid = {k: 0.5 * (v[:-1] + v[1:]) for k, v in f.items()}
        theta = np.clip(mid['theta'], self.theta_min, self.theta_max)
        return LpvModel(batch=int(data.batch) + 1, theta_hat=theta, d_hat=mid['d'],
                        b_hat=mid['alpha'], theta_known=False)
