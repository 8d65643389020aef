"""The one table of learning methods (`learner.method`): per method, the controller that
runs the batches, the estimator that learns between them, whether the controller is the
ML-MPC on a theta_hat (so within-batch adaptation applies), and what a model for it must
carry. A new method is one entry in METHODS.

A case study may bring its own estimator for a method (CaseStudy.estimator, e.g. a
Method 1 of another form); the table's is the generic one.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

from .case_study import case_of


def _mlmpc(cfg):
    from .controllers.mpc import MlMpc
    return MlMpc(cfg)


def _ilc_feedforward(cfg):
    from .controllers.ilc import IlcFeedforward
    return IlcFeedforward(cfg)


def _nmpc(cfg):
    from .controllers.nmpc import NmpcController
    return NmpcController(cfg)


def _estimator(class_name: str):
    def make(cfg):
        from . import estimators
        return getattr(estimators, class_name)(cfg)
    return make


def _exact_model_learner(cfg):
    from .controllers.nmpc import ExactModelLearner
    return ExactModelLearner(cfg)


@dataclass(frozen=True)
class Method:
    name: str
    controller: Callable  # (settings) -> controller: start_batch, compute, end_batch, stats
    estimator: Callable  # (settings) -> initial_model(), update(data, model)
    adapts: bool = True  # the ML-MPC on theta_hat: mpc.online_adaptation may correct it
    needs_u_ff: bool = False  # a model for it must carry the feed-forward u_ff
    needs_exact_model: bool = False  # the case study must offer CaseStudy.exact_model
    needs: tuple = ()  # config keys in the process's units it reads (no generic value)


METHODS: dict[str, Method] = {m.name: m for m in (
    Method('m1', _mlmpc, _estimator('Method1')),
    Method('m1_ls', _mlmpc, _estimator('Method1LeastSquares')),
    Method('m2', _mlmpc, _estimator('Method2'), needs=('learner.m2.noise_floor',)),
    Method('m3', _mlmpc, _estimator('Method3'),
           needs=('learner.m3.gamma_theta', 'learner.m3.eps')),
    Method('ilmpc', _mlmpc, _estimator('IlMpc')),
    Method('none', _mlmpc, _estimator('NoLearning')),
    # applies the learned feed-forward: no theta_hat to correct
    Method('ilc', _ilc_feedforward, _estimator('Ilc'), adapts=False, needs_u_ff=True),
    # the plant's own model and true theta: nothing to learn or correct
    Method('nmpc', _nmpc, _exact_model_learner, adapts=False, needs_exact_model=True,
           needs=('nmpc.tol',)),
)}


def method_of(cfg) -> Method:
    return METHODS[cfg.learner.method]


def make_controller(cfg):
    """The controller of cfg's learner.method."""
    return method_of(cfg).controller(cfg)


def make_learner(cfg):
    """The estimator of cfg's learner.method: the case study's own if it has one."""
    method = method_of(cfg)
    own = case_of(cfg).estimator(cfg, method.name)
    return own if own is not None else method.estimator(cfg)


__all__ = ['Method', 'METHODS', 'method_of', 'make_controller', 'make_learner']
