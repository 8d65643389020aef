"""Exact-model bound: nonlinear MPC on the case study's own model, by successive
linearisation.

Same horizon, weights, bounds and cost terms as the ML-MPC QP (Eq. 7): Q on the
tracking error, P on the terminal error, R on the batch-to-batch difference of the
in-batch input change (Delta delta u), bounds on u, delta u and Delta u = u^i - u^(i-1).
The prediction model is the case's right-hand side with the plant's true parameters of
the batch (`CaseStudy.exact_model`), so the only things it does not know are the
measurement noise and the integration error.

At every sample the previous solution, shifted by one sample, is rolled out through the
model from the measured state; the rollout is linearised (sensitivities integrated with
the variational equations), the condensed QP in the inputs is solved with OSQP, and this
repeats until the input change is below `nmpc.tol` (Gauss-Newton / single shooting SQP).
"""
from __future__ import annotations

import functools
import time
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np
import osqp
import scipy.sparse as sp

from ..case_study import case_of
from ..data import ControlResult, LpvModel
from ..estimators._common import Estimator
from ..trajectory_stats import hold_last, median_p99
from .input_constraints import InputBounds, accept_status


@dataclass(frozen=True)
class ExactModel:
    """A case's dynamics dx/dt = f(x, u) with the plant's true parameters of one batch.

    derivatives(x, u) -> (f, J, f_u): f (nx,), J = df/dx (nx rows of nx), f_u = df/du
    (nx,), as Python sequences of floats: scalar arithmetic is several times faster than
    small numpy arrays in the RK4 below.
    """
    nx: int
    derivatives: Callable
    x0: Sequence[float]  # the batch's initial state: the observer's start without x_k
    output: int = 0  # the tracked output is y = x[output]
    # the model holds only for x >= x_floor (e.g. holdups >= 0): a noisy measured state is
    # clipped to it; None: no floor
    x_floor: Sequence[float] | None = None


@functools.lru_cache(maxsize=None)
def _augmented_rhs(n: int):
    """d/dt of z = [x, Phi row-major, S] for nx = n: f, J Phi and J S + f_u, written out
    term by term (as namedtuple writes its class) because loops over n in Python double
    the bound's run time; each sum runs left to right over l, as a hand-written one would."""
    phi = n  # offset of Phi in z
    s = n + n * n  # offset of S in z
    terms = []
    for i in range(n):
        for j in range(n):
            terms.append(' + '.join(f'J{i}[{l}] * z[{phi + l * n + j}]' for l in range(n)))
    for i in range(n):
        terms.append(' + '.join(f'J{i}[{l}] * z[{s + l}]' for l in range(n)) + f' + fu[{i}]')
    rows = ', '.join(f'J{i}' for i in range(n))
    src = (f'def rhs(z, u, derivatives):\n'
           f'    fx, J, fu = derivatives(z[:{n}], u)\n'
           f'    {rows}, = J\n'
           f'    return [*fx, {", ".join(terms)}]\n')
    namespace: dict = {}
    exec(compile(src, f'<augmented rhs, nx={n}>', 'exec'), namespace)
    return namespace['rhs']


def step_sens(model: ExactModel, x, u: float, dt: float, substeps: int):
    """One ZOH sample of dt, `substeps` RK4 steps of the state and of its sensitivities
    (the variational equations).

    Returns (x+, Phi = d x+/d x (nx rows), S = d x+/d u), lists of floats.
    """
    n = model.nx
    h = dt / substeps
    z = [float(v) for v in x[:n]] + [1.0 if i == j else 0.0 for i in range(n)
                                     for j in range(n)] + [0.0] * n
    rhs, derivatives = _augmented_rhs(n), model.derivatives
    for _ in range(substeps):
        k1 = rhs(z, u, derivatives)
        k2 = rhs([a + 0.5 * h * b for a, b in zip(z, k1)], u, derivatives)
        k3 = rhs([a + 0.5 * h * b for a, b in zip(z, k2)], u, derivatives)
        k4 = rhs([a + h * b for a, b in zip(z, k3)], u, derivatives)
        z = [a + h / 6.0 * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
             for a, b1, b2, b3, b4 in zip(z, k1, k2, k3, k4)]
    phi = z[n:n + n * n]
    return z[:n], [phi[i * n:(i + 1) * n] for i in range(n)], z[n + n * n:]


class NmpcController:
    """Nonlinear MPC with the case's exact model (the bound for ML-MPC).

    Needs the measured state: `compute(k, y_k, x_k)`. Without x_k it uses the measured
    output and its own one-step prediction of the other states (open-loop observer).
    """

    needs_state = True

    def __init__(self, cfg):
        from ..reference import reference_trajectory

        self.cfg = cfg
        self.case = case_of(cfg)
        m, nm = cfg.mpc, cfg.nmpc
        self.K = cfg.n_samples
        self.N = m.horizon_for(self.K)
        self.dt = float(cfg.plant.dt)
        self.nsub = int(nm.substeps)
        self.max_iter = int(nm.max_iter)
        self.tol = float(nm.tol)
        self.r = np.asarray(reference_trajectory(cfg), dtype=float).reshape(-1)  # (K+1,)
        self.u_init = float(m.u_init)
        self.u_prev_batch = np.full(self.K, self.u_init)  # u^(i-1); batch 1: u_init
        # Scale the cost so its largest weight is 1 (argmin unchanged, OSQP tolerances sane).
        scale = max(m.Q, m.R, m.P, 1e-12)
        self.wq, self.wr, self.wp = m.Q / scale, m.R / scale, m.P / scale
        self.bounds = m
        self.input_bounds = InputBounds.from_config(m)
        self.inaccurate_tol = float(m.inaccurate_tol)
        self._build_qp()
        self._solve_us: list[float] = []
        self._compute_us: list[float] = []
        self._iters: list[int] = []
        self._fallbacks = 0
        self.model = None

    # ---- QP skeleton: variables U = u_k..u_{k+N-1}; constraint matrix is constant
    def _build_qp(self):
        N = self.N
        m = self.bounds
        eye = sp.identity(N, format='csc')
        D = sp.diags([np.ones(N), -np.ones(N - 1)], [0, -1], format='csc')  # u_j - u_{j-1}
        self.D = D.toarray()
        rows = [eye, D, eye]  # u bounds, delta u bounds, Delta u bounds
        self.has_xb = m.x_min is not None or m.x_max is not None
        self.has_tb = m.terminal_x_min is not None or m.terminal_x_max is not None
        self._G_pattern = sp.csc_matrix(np.tril(np.ones((N, N))))
        if self.has_xb:
            rows.append(self._G_pattern)
        if self.has_tb:
            rows.append(sp.csc_matrix(np.ones((1, N))))
        self.A = sp.vstack(rows, format='csc')
        self.P_pattern = sp.csc_matrix(np.triu(np.ones((N, N))))
        self._P_rows, self._P_cols = self._csc_index(self.P_pattern)
        self._A_rows, self._A_cols = self._csc_index(self.A)
        self.solver = None

    @staticmethod
    def _csc_index(M):
        cols = np.repeat(np.arange(M.shape[1]), np.diff(M.indptr))
        return M.indices.copy(), cols

    # ---- controller interface
    def start_batch(self, model: LpvModel) -> None:
        self.batch = int(model.batch)
        self.model = self.case.exact_model(self.cfg, self.batch)  # the plant's truth
        if self.model is None:
            raise ValueError(f'case study {self.case.name!r} has no exact model '
                             '(CaseStudy.exact_model) for the nmpc bound')
        self.u_last = self.u_init
        self.u_applied = np.full(self.K, np.nan)
        self.U_guess = None
        self.solver = None  # as MlMpc: no solver state carried from the batch before
        self.x_pred = None
        self._solve_us, self._compute_us, self._iters = [], [], []
        self._fallbacks = 0
        # previous batch's delta u, delta u^(i-1)_k = u^(i-1)_k - u^(i-1)_(k-1)
        up = self.u_prev_batch
        self.du_prev = np.diff(np.concatenate([[self.u_init], up]))

    def _ext(self, arr, k, n):
        """arr[k:k+n], holding the last value beyond the end of the batch."""
        idx = np.minimum(np.arange(k, k + n), len(arr) - 1)
        return arr[idx]

    def _rollout(self, x0, U):
        """Predicted outputs y_{k+1..k+N} along U and G = dy/dU (N x N, lower tri)."""
        N, model, out = self.N, self.model, self.model.output
        x = [float(v) for v in x0]
        Y = np.empty(N)
        M = np.zeros((model.nx, N))  # d x_j / d U
        G = np.zeros((N, N))
        for j in range(N):
            x, Phi, S = step_sens(model, x, float(U[j]), self.dt, self.nsub)
            M = np.array(Phi) @ M
            M[:, j] += S
            Y[j] = x[out]
            G[j] = M[out]
        return Y, G

    def _initial_state(self, y_k, x_k) -> np.ndarray:
        """x_k (clipped to the model's floor), else the measured output with the predicted
        (or, at the first sample, the initial) other states."""
        model = self.model
        if x_k is not None:
            x0 = np.array(np.asarray(x_k, dtype=float).reshape(-1)[:model.nx])
        else:
            x0 = np.array(self.x_pred if self.x_pred is not None else model.x0, dtype=float)
            x0[model.output] = y_k[0]
        if model.x_floor is not None:
            x0 = np.maximum(x0, model.x_floor)
        return x0

    def compute(self, k: int, y_k, x_k=None) -> ControlResult:
        t_start = time.perf_counter()
        N, m = self.N, self.bounds
        y_k = np.asarray(y_k, dtype=float).reshape(-1)
        x0 = self._initial_state(y_k, x_k)

        # as in MlMpc: near the batch end (Nk = K - k < N) the steps past the end get zero
        # weight, their increments are fixed to 0 and their u rows are relaxed
        Nk = min(N, self.K - k)
        r = self._ext(self.r, k + 1, N)  # r_{k+1..k+N}
        u_prev = self._ext(self.u_prev_batch, k, N)
        du_prev = self._ext(self.du_prev, k, N)
        du_prev[Nk:] = 0.0
        if self.U_guess is None:
            U = u_prev.copy()
        else:
            U = np.concatenate([self.U_guess[1:], self.U_guess[-1:]])
        U = np.clip(U, m.u_min, m.u_max)

        # weights on the predicted errors: Q for j=1..Nk-1, P on the terminal one
        w = np.zeros(N)
        w[:Nk - 1] = self.wq
        w[Nk - 1] = self.wp
        # R term: sum (u_j - u_{j-1} - du_prev_j)^2 = ||D U - c||^2, c = du_prev + e0 u_last
        c = du_prev.copy()
        c[0] += self.u_last
        H_r = self.wr * self.D.T @ self.D
        q_r = -self.wr * self.D.T @ c

        inf = 1e30
        lo = [np.full(N, m.u_min), np.full(N, m.du_min), u_prev + m.Du_min]
        hi = [np.full(N, m.u_max), np.full(N, m.du_max), u_prev + m.Du_max]
        lo[1][Nk:] = hi[1][Nk:] = 0.0
        lo[2][Nk:], hi[2][Nk:] = -inf, inf
        lo[1][0] += self.u_last
        hi[1][0] += self.u_last

        status, solve_us, iters, ok_U = 'not_solved', 0.0, 0, None
        for it in range(self.max_iter):
            Y, G = self._rollout(x0, U)
            # linear output model Y(U') = Y + G (U' - U)
            y0 = Y - G @ U
            H = G.T @ (w[:, None] * G) + H_r
            q = G.T @ (w * (y0 - r)) + q_r
            l_all, u_all = list(lo), list(hi)
            if self.has_xb:
                xl = np.full(N, -inf if m.x_min is None else m.x_min) - y0
                xh = np.full(N, inf if m.x_max is None else m.x_max) - y0
                xl[Nk:], xh[Nk:] = -inf, inf
                l_all.append(xl)
                u_all.append(xh)
            if self.has_tb:
                tmin, tmax = m.terminal_x_min, m.terminal_x_max
                l_all.append(np.array([-inf if tmin is None else tmin - y0[Nk - 1]]))
                u_all.append(np.array([inf if tmax is None else tmax - y0[Nk - 1]]))
            l_v, u_v = np.concatenate(l_all), np.concatenate(u_all)
            Px = H[self._P_rows, self._P_cols]
            t0 = time.perf_counter()
            if self.has_xb or self.has_tb:
                Afull = np.vstack([np.eye(N), self.D, np.eye(N)]
                                  + ([G] if self.has_xb else [])
                                  + ([G[Nk - 1:Nk]] if self.has_tb else []))
                Ax = Afull[self._A_rows, self._A_cols]
            else:
                Ax = None
            if self.solver is None:
                self.solver = osqp.OSQP()
                P = sp.csc_matrix((Px, self.P_pattern.indices, self.P_pattern.indptr),
                                  shape=(N, N))
                A = self.A if Ax is None else sp.csc_matrix(
                    (Ax, self.A.indices, self.A.indptr), shape=self.A.shape)
                # osqp 1.1 prints 'Polishing not needed' even with verbose=False: no polish
                settings = dict(m.osqp.as_kwargs(), polishing=False)
                self.solver.setup(P, q, A, l_v, u_v, verbose=False, **settings)
            else:
                kw = dict(q=q, l=l_v, u=u_v, Px=Px)
                if Ax is not None:
                    kw['Ax'] = Ax
                self.solver.update(**kw)
                self.solver.warm_start(x=U)
            res = self.solver.solve(raise_error=False)
            solve_us += (time.perf_counter() - t0) * 1e6
            iters = it + 1
            status = res.info.status
            # the rule MlMpc applies: "solved inaccurate" only with a small primal residual
            if not accept_status(status, res.info.prim_res, self.inaccurate_tol) \
                    or res.x is None or not np.all(np.isfinite(res.x)):
                break
            step = float(np.max(np.abs(res.x - U)))
            U = np.array(res.x)
            ok_U = U.copy()
            if step < self.tol:
                break

        fallback = ok_U is None
        bounds, up0 = self.input_bounds, float(u_prev[0])
        if fallback:
            u_k = bounds.fallback(self.u_last, up0)
            status = f'fallback:{status}'
            self._fallbacks += 1
            self.U_guess = None
            self.x_pred = None
        else:
            # clip the O(eps) constraint violation of ADMM so the bounds hold exactly
            u_k = bounds.clip(float(ok_U[0]), self.u_last, up0)
            self.U_guess = ok_U
            # one-step prediction at the applied input, for the open-loop observer
            self.x_pred = step_sens(self.model, x0, u_k, self.dt, self.nsub)[0]
        if k < self.K:
            self.u_applied[k] = u_k
        self.u_last = u_k
        self._solve_us.append(solve_us)
        self._iters.append(iters)
        self._compute_us.append((time.perf_counter() - t_start) * 1e6)
        return ControlResult(u=np.array([u_k]), status=status, solve_us=solve_us,
                             fallback=fallback)

    def end_batch(self) -> None:
        """Commit this batch's u as the previous batch's (samples never computed hold the
        last applied input, as in MlMpc)."""
        self.u_prev_batch = hold_last(self.u_applied, self.u_init)
        self.U_guess = None

    def set_memory(self, u_prev) -> None:
        """As MlMpc.set_memory: the previous batch's applied u, for the next start_batch."""
        u = np.asarray(u_prev, dtype=float).reshape(-1)
        if u.shape != (self.K,) or not np.all(np.isfinite(u)):
            raise ValueError(f'u_prev must be {self.K} finite values, got shape {u.shape}')
        self.u_prev_batch = u.copy()

    def align(self, k: int, u_last: float) -> None:
        """As MlMpc.align: the plant applied u_last over sample k-1."""
        if 0 < k <= self.K:
            self.u_applied[k - 1] = u_last
        self.u_last = float(u_last)

    def stats(self) -> dict:
        return {'qp_solve_us': median_p99(self._solve_us),
                'fallback_count': int(self._fallbacks),
                'compute_us': median_p99(self._compute_us),
                'sqp_iterations': median_p99(self._iters)}


class ExactModelLearner(Estimator):
    """The 'learner' of the exact-model bound: reports the plant's true theta of the batch
    (theta_known; where theta varies inside the batch, the case's theta_for_batch says
    which value), d_hat = 0 because the exact model itself carries the disturbance. An
    estimator, so a bad batch record is refused as by any other; the NMPC does not read
    its model."""

    method = 'nmpc'

    def _model(self, batch):
        return LpvModel(batch=batch, theta_hat=np.full(self.K, self.cfg.theta_for_batch(batch)),
                        d_hat=np.zeros(self.K), theta_known=True)

    def initial_model(self) -> LpvModel:
        return self._model(1)

    def update(self, data, model: LpvModel) -> LpvModel:
        self._arrays(data, model)
        return self._model(int(data.batch) + 1)
