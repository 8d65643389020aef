"""Classic ILC (Algorithm 1): Arimoto P-type update with a robustness filter Q (Eq. 4).

    u_ff^i_k = Q( u^{i-1}_k + L e^{i-1}_{k+1} ),   e = r - y,

u^{i-1} the input applied in batch i-1 (Algorithm 1, step 4), e shifted by one sample
because u_k first shows in y_{k+1}; L = learner.ilc.gain (degC/degC); Q a zero-phase
Butterworth low-pass (filtfilt; learner.ilc.q_order, q_cutoff as a fraction of Nyquist)
so that no phase lag is fed back over batches; the result is clipped to [u_min, u_max].
Batch 1 uses the constant mpc.u_init. The learned input is carried in LpvModel.u_ff;
theta_hat / d_hat are passed through unchanged (ILC has no model).

`IlcFeedforward` is the matching open-loop controller: it applies u_ff[k], limited to
the input bounds and to the in-batch rate bounds relative to the last applied input.
"""
from __future__ import annotations

import numpy as np

from ..data import BatchData, ControlResult, LpvModel
from ._common import Estimator, zero_phase_lowpass


class Ilc(Estimator):
    method = 'ilc'

    def __init__(self, cfg: dict):
        super().__init__(cfg)
        ilc = cfg['learner']['ilc']
        self.gain = float(ilc['gain'])
        self.q_cutoff = float(ilc['q_cutoff'])
        self.q_order = int(ilc['q_order'])
        self.u_min = float(cfg['mpc']['u_min'])
        self.u_max = float(cfg['mpc']['u_max'])
        self.u_init = float(cfg['mpc']['u_init'])

    def initial_model(self) -> LpvModel:
        model = super().initial_model()
        model.u_ff = np.full(self.K, float(np.clip(self.u_init, self.u_min, self.u_max)))
        return model

    def q_filter(self, v: np.ndarray) -> np.ndarray:
        return zero_phase_lowpass(v, self.q_order, self.q_cutoff)

    def update(self, data: BatchData, model: LpvModel) -> LpvModel:
        y, _, u = self._arrays(data, model)
        e = np.asarray(data.reference, dtype=float)[:, 0] - y
        u_ff = np.clip(self.q_filter(u + self.gain * e[1:]), self.u_min, self.u_max)
        return model.copy(batch=int(data.batch) + 1, u_ff=u_ff)


class IlcFeedforward:
    """Open-loop controller applying model.u_ff (controller interface of DESIGN.md)."""

    def __init__(self, cfg: dict):
        m = cfg['mpc']
        self.u_min, self.u_max = float(m['u_min']), float(m['u_max'])
        self.du_min, self.du_max = float(m['du_min']), float(m['du_max'])
        self.u_init = float(m['u_init'])
        self.u_ff = None
        self.u_last = self.u_init
        self.samples = 0

    def start_batch(self, model: LpvModel) -> None:
        if model.u_ff is None:
            raise ValueError('IlcFeedforward needs a model with u_ff (from the ilc learner)')
        if not np.all(np.isfinite(model.u_ff)):
            raise ValueError('LpvModel.u_ff holds non-finite values')
        self.u_ff = model.u_ff.copy()
        self.u_last = self.u_init  # the input before the first sample of every batch

    def compute(self, k: int, y_k=None) -> ControlResult:
        # open loop: y_k is not used, so a non-finite measurement does not matter
        if self.u_ff is None:
            raise ValueError('IlcFeedforward.compute called before start_batch')
        if not 0 <= int(k) < self.u_ff.size:
            raise ValueError(f'sample index {k} outside 0..{self.u_ff.size - 1}')
        u = float(np.clip(self.u_ff[int(k)], self.u_min, self.u_max))
        u = float(np.clip(u, self.u_last + self.du_min, self.u_last + self.du_max))
        u = float(np.clip(u, self.u_min, self.u_max))
        self.u_last = u
        self.samples += 1
        return ControlResult(u=np.array([u]), status='ilc', solve_us=0.0, fallback=False)

    def end_batch(self) -> None:
        pass

    def set_memory(self, u_prev) -> None:
        pass  # open loop: no batch-to-batch memory beyond u_ff

    def align(self, k: int, u_last: float) -> None:
        self.u_last = float(u_last)

    def stats(self) -> dict:
        return {'qp_solve_us': {'median': 0.0, 'p99': 0.0}, 'fallback_count': 0,
                'samples': self.samples}
