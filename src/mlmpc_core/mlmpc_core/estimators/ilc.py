"""Classic ILC (Algorithm 1): Arimoto P-type update with a robustness filter Q (Eq. 4).

    u_ff^i_k = Q( u^{i-1}_k + L e^{i-1}_{k+1} ),   e = r - y,

u^{i-1} the input applied in batch i-1 (Algorithm 1, step 4), e shifted by one sample
because u_k first shows in y_{k+1}; L = learner.ilc.gain (degC/degC); Q a zero-phase
Butterworth low-pass (filtfilt; learner.ilc.q_order, q_cutoff as a fraction of Nyquist)
so that no phase lag is fed back over batches; the result is clipped to [u_min, u_max].
Batch 1 uses the constant mpc.u_init. The learned input is carried in LpvModel.u_ff;
theta_hat / d_hat are passed through unchanged (ILC has no model).
The matching open-loop controller, which applies u_ff, is controllers.ilc.IlcFeedforward.
"""
from __future__ import annotations

import numpy as np

from ..data import BatchData, LpvModel
from ._common import Estimator, zero_phase_lowpass


class Ilc(Estimator):
    method = 'ilc'

    def __init__(self, cfg):
        super().__init__(cfg)
        self.opts = cfg.learner.ilc  # the method's section
        self.mpc = cfg.mpc  # the input bounds

    def initial_model(self) -> LpvModel:
        model = super().initial_model()
        model.u_ff = np.full(self.K, float(np.clip(self.mpc.u_init, self.mpc.u_min,
                                                   self.mpc.u_max)))
        return model

    def q_filter(self, v: np.ndarray) -> np.ndarray:
        return zero_phase_lowpass(v, self.opts.q_order, self.opts.q_cutoff)

    def update(self, data: BatchData, model: LpvModel) -> LpvModel:
        y, _, u = self._arrays(data, model)
        e = np.asarray(data.reference, dtype=float)[:, 0] - y
        u_ff = np.clip(self.q_filter(u + self.opts.gain * e[1:]), self.mpc.u_min,
                       self.mpc.u_max)
        return model.copy(batch=int(data.batch) + 1, u_ff=u_ff)
