"""The ILC controller (Algorithm 1): open loop, it applies the feed-forward u_ff that the
ilc learner (estimators.ilc.Ilc) computed from the batch before, limited to the input
bounds and to the in-batch rate bounds relative to the last applied input. Delta u is
not imposed: u_ff is itself the batch-to-batch update.
"""
from __future__ import annotations

import numpy as np

from ..data import ControlResult, LpvModel
from .input_constraints import InputBounds


class IlcFeedforward:
    """Open-loop controller applying model.u_ff (controller interface of DESIGN.md)."""

    def __init__(self, cfg):
        self.bounds = InputBounds.from_config(cfg.mpc)
        self.u_init = float(cfg.mpc.u_init)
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
        u = self.bounds.clip_rate(float(self.u_ff[int(k)]), self.u_last)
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
