"""Method 1 (constitutive relations, Eq. 8) for the Cott-Macchietto reactor.

From the previous batch's measured temperature and holdups:
    theta_hat_k = UA / MCp_k,              MCp = sum_i M_i Cp_i   (heat-transfer term)
    d_hat_k     = (-dH1 R1 - dH2 R2)_k / MCp_k                    (reaction heat)
both per sample interval: the mean of the values at k and k+1 ('mean', the
trapezoid of the interval average that the ZOH model holds over [t_k, t_k+1)) or the
value at k ('point'). UA is the design value of the batch the data come from (taken as
known, as the paper takes theta on its batch reactor), so a fouling of the wall shows
in the next batch only; theta_known=True says so in the summary.

Unlike the paper's batch reactor, theta_hat is a trajectory: MCp falls by about 5 %
as A + B -> C removes moles.
"""
from __future__ import annotations

import numpy as np

from mlmpc_core.data import BatchData, LpvModel
from mlmpc_core.estimators import Estimator

from . import model as M
from .settings import params, ua_for_batch


class Method1CottMacchietto(Estimator):
    method = 'm1'

    def __init__(self, cfg):
        super().__init__(cfg)
        self.p = params(cfg)
        self.interval = cfg.case.m1_interval

    def _per_interval(self, f: np.ndarray) -> np.ndarray:
        if self.interval == 'mean':
            return 0.5 * (f[:-1] + f[1:])
        return f[:-1].copy()

    def theta_d_from(self, x: np.ndarray, UA: float) -> tuple[np.ndarray, np.ndarray]:
        """(theta_hat, d_hat), (K,) each, from measured [T, MA, MB, MC, MD] (K+1, 5)."""
        holdups = np.clip(x[:, 1:5], 0.0, None)  # noise can push a small holdup below 0
        theta = M.theta_of(holdups, UA, self.p)
        d = M.d_of(x[:, 0], holdups, self.p)
        return self._per_interval(theta), self._per_interval(d)

    def update(self, data: BatchData, model: LpvModel) -> LpvModel:
        _, x, _ = self._arrays(data, model, need_x_cols=5)
        theta, d = self.theta_d_from(x, ua_for_batch(self.cfg, int(data.batch)))
        theta = np.clip(theta, self.theta_min, self.theta_max)
        return LpvModel(batch=int(data.batch) + 1, theta_hat=theta, d_hat=d,
                        theta_known=True)
