"""Estimators of theta_hat / d_hat between batches; which one learns for each
learner.method is the method table's (mlmpc_core.methods).

Every estimator has initial_model() -> LpvModel (batch 1) and
update(data: BatchData, model: LpvModel) -> LpvModel (for data.batch + 1). They are pure
functions of (cfg, data, model): no state is kept between calls, so the ROS learner
gets identical numbers from data read back from a file.
"""
from __future__ import annotations

from ..data import BatchData, LpvModel
from ._common import Estimator
from .ilc import Ilc
from .ilmpc import IlMpc
from .m1 import Method1, Method1LeastSquares
from .m2 import Method2
from .m3 import Method3


class NoLearning(Estimator):
    """'none' and 'nmpc': the model of batch 1 is kept; only the batch index moves on."""

    method = 'none'

    def update(self, data: BatchData, model: LpvModel) -> LpvModel:
        self._arrays(data, model)
        return model.copy(batch=int(data.batch) + 1)


__all__ = ['Estimator', 'Method1', 'Method1LeastSquares', 'Method2', 'Method3', 'IlMpc', 'Ilc',
           'NoLearning']
