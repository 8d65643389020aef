"""The controllers; which one runs for each `learner.method` is the method table's
(mlmpc_core.methods):

    m1, m1_ls, m2, m3, ilmpc, none -> MlMpc (mpc.py: the QP of Eq. 7 on the learned LPV model)
    ilc                            -> IlcFeedforward (ilc.py: applies model.u_ff[k], clipped)
    nmpc                           -> NmpcController (nmpc.py: exact-model bound on Eq. 15)

All share start_batch(model), compute(k, y_k) -> ControlResult, end_batch(), stats(), and
input_constraints.py (the u, delta u and Delta u bounds, the feasible box of u_k, the
fallback input, which solver status counts as solved); the ML-MPC's QP solvers are in
qp_backends.py. The NMPC also needs the measured state; `control(ctrl, measurement)` is
the one call the batch loop (offline and ROS) uses, so every controller gets what it needs.
"""
from __future__ import annotations

from ..data import ControlResult, Measurement


def control(ctrl, m: Measurement) -> ControlResult:
    """ctrl.compute for measurement m: controllers with `needs_state` also get m.x."""
    if getattr(ctrl, 'needs_state', False):
        return ctrl.compute(m.k, m.y, m.x)
    return ctrl.compute(m.k, m.y)
