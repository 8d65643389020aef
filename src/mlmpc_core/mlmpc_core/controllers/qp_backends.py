"""QP solvers behind MlMpc (`mpc.solver`): OSQP (the default) and DAQP.

Both solve  min 0.5 z'Hz + q'z  s.t.  l <= A z <= u  with A = [T; I; G] (delta u rows, u rows,
optional state rows), set up once per batch and updated per sample.

OSQP (operator splitting, sparse) takes the upper triangle of H and A as CSC values in a fixed
pattern. DAQP (dual active set, dense) takes H and the general rows [T; G] as dense arrays
and the u rows as simple bounds on z; it finds the active set exactly, so its solution is
the QP's to rounding, where OSQP's is within eps_abs / eps_rel.
"""
from __future__ import annotations

import math

import numpy as np
import osqp

from .input_constraints import SOLVED, accept_status

SOLVERS = ('osqp', 'daqp')


class OsqpBackend:
    dense = False

    def __init__(self, settings: dict, inaccurate_tol: float):
        self.settings = dict(settings, verbose=False)
        self.inaccurate_tol = inaccurate_tol
        self.prob = None

    def setup(self, P, q, A, l, u, **_dense):
        self.prob = osqp.OSQP()
        self.prob.setup(P, q, A, l, u, **self.settings)
        # private: osqp 1.1.3 has no public update/solve without its wrapper's copies
        # (osqp.interface.OSQP.update/.solve, ~35 us a sample); None: the wrapper is used
        self._ext = getattr(self.prob, '_solver', None)

    def solve(self, q, l, u, Px=None, Ax=None, **_dense):
        """(z, status, solved): the horizon inputs, OSQP's status text, whether it counts."""
        ext = self._ext
        if ext is None:
            kw = {'q': q, 'l': l, 'u': u}
            if Px is not None:
                kw['Px'] = Px
            if Ax is not None:
                kw['Ax'] = Ax
            self.prob.update(**kw)
            res = self.prob.solve(raise_error=False)
            x, info = res.x, res.info
        else:
            # the wrapper's order: vectors first, then matrix values (one refactorisation)
            ext.update_data_vec(q, l, u)
            if Px is not None or Ax is not None:
                ext.update_data_mat(P_x=Px, P_i=None, A_x=Ax, A_i=None)
            ext.solve()
            x, info = ext.solution.x, ext.info
        self._info = info
        status = info.status
        # A holds the identity rows, so an accepted status (a finite primal residual) means
        # a finite z; u_k = z_0 is checked all the same, it is what the plant gets
        solved = (status == SOLVED or accept_status(status, info.prim_res, self.inaccurate_tol)
                  ) and math.isfinite(x[0])
        return x, status, solved

    @property
    def iterations(self) -> int:
        """ADMM iterations of the last solve."""
        return int(self._info.iter)


class DaqpBackend:
    """DAQP on the dense QP. Rows whose bounds coincide (the held input past the batch end)
    are passed as equalities, which an active-set method needs to stay non-degenerate."""

    dense = True
    _EQUALITY = 5  # DAQP sense flags: active (1) + immutable (4)

    def __init__(self, settings: dict, inaccurate_tol: float):
        import daqp  # optional dependency: only needed when mpc.solver is daqp
        self._daqp = daqp
        self.settings = dict(settings)
        self.model = None

    def setup(self, P, q, A, l, u, *, H, A_dense):
        n = H.shape[0]  # rows n..2n of A = [T; I; G] are the simple bounds on z
        self._general = np.r_[0:n, 2 * n:A_dense.shape[0]]
        self._order = np.r_[n:2 * n, self._general]
        lo, hi = l[self._order], u[self._order]
        self._eq = lo == hi
        self.model = self._daqp.Model()
        self.model.setup(np.ascontiguousarray(H), q,
                         np.ascontiguousarray(A_dense[self._general]), hi, lo,
                         self._sense_of(self._eq))
        if self.settings:
            self.model.settings = dict(self.model.settings, **self.settings)

    def solve(self, q, l, u, Px=None, Ax=None, H=None, A_dense=None):
        """As OsqpBackend.solve; H (and A_dense) are read only when Px (Ax) says they
        changed."""
        lo, hi = l[self._order], u[self._order]
        kw = {'f': q, 'bupper': hi, 'blower': lo}
        eq = lo == hi
        # sense also sets the working set: passed only when the equality rows change, so each
        # solve starts from the active set of the one before (warm start)
        if (eq != self._eq).any():
            kw['sense'] = self._sense_of(eq)
            self._eq = eq
        if Px is not None:
            kw['H'] = np.ascontiguousarray(H)
        if Ax is not None:
            kw['A'] = np.ascontiguousarray(A_dense[self._general])
        self.model.update(**kw)
        x, _fval, flag, info = self.model.solve()
        self._info = info
        if flag == 1:
            return x, SOLVED, math.isfinite(x[0])
        return x, f'daqp exitflag {flag}', False

    def _sense_of(self, eq):
        return np.where(eq, self._EQUALITY, 0).astype(np.int32)

    @property
    def iterations(self) -> int:
        return int(self._info['iterations'])


def make_backend(name: str, mpc_cfg):
    tol = float(mpc_cfg.inaccurate_tol)
    if name == 'osqp':
        return OsqpBackend(mpc_cfg.osqp.as_kwargs(), tol)
    if name == 'daqp':
        return DaqpBackend({}, tol)  # DAQP's own defaults (primal_tol 1e-6)
    raise ValueError(f"mpc.solver must be one of {SOLVERS}, got {name!r}")
