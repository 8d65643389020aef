"""IL-MPC baseline (Remark 1; Lee & Lee, Oh & Lee): theta never re-estimated, d learned.

theta_hat = theta_hat0 for every batch (the "constant theta" special case of Eq. 7).
The disturbance is learned from the previous batch's model mismatch: the one-step
prediction residual of the LPV model with the current (theta_hat, d_hat) on the
measured data,

    r_k = y_{k+1} - (a y_k + (1 - a) u_k + bd d_hat_k),

converted to a disturbance rate by 1/bd (the d change that cancels it), smoothed by a
zero-phase low-pass (learner.ilmpc.smooth_cutoff; r/bd differentiates the measurement
noise) and added with gain lambda_d (learner.ilmpc.lambda_d, default 1: the whole
mismatch, the usual IL-MPC disturbance update). With theta wrong the learned d is only
right for last batch's inputs, so it has to be re-learned as the inputs change: that is
why IL-MPC needs more batches than ML-MPC (paper: 5-6 against ~2).
"""
from __future__ import annotations

import numpy as np

from ..data import BatchData, LpvModel
from ._common import Estimator, zero_phase_lowpass, zoh_coefficients


class IlMpc(Estimator):
    method = 'ilmpc'

    def __init__(self, cfg):
        super().__init__(cfg)
        self.theta0 = float(cfg.learner.theta_hat0)
        self.lambda_d = float(cfg.learner.ilmpc.lambda_d)
        self.smooth_cutoff = float(cfg.learner.ilmpc.smooth_cutoff)

    def one_step_residual(self, y, u, theta, d):
        a, bd = zoh_coefficients(theta, self.dt)
        return y[1:] - (a * y[:-1] + (1.0 - a) * u + bd * d), bd

    def update(self, data: BatchData, model: LpvModel) -> LpvModel:
        y, _, u = self._arrays(data, model)
        theta = np.full(self.K, self.theta0)
        r, bd = self.one_step_residual(y, u, theta, model.d_hat)
        increment = zero_phase_lowpass(r / bd, 2, self.smooth_cutoff)
        return LpvModel(batch=int(data.batch) + 1, theta_hat=theta,
                        d_hat=model.d_hat + self.lambda_d * increment, theta_known=False)
