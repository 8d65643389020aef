"""ML-MPC quadratic program of Eq. 7, condensed, solved by OSQP (set up once, updated per sample).

At sample k of batch i, with the measured temperature y_k as initial state, the LPV model
    x_{k+j+1} = a_{k+j} x_{k+j} + (1 - a_{k+j}) u_{k+j} + bd_{k+j} d_hat_{k+j}
(a = exp(-theta_hat dt), exact ZOH, theta_hat and d_hat time-varying along the horizon),
u_{k+j} = u_{k+j-1} + delta u_{k+j} and the batch-to-batch increment
Delta delta u_{k+j} = delta u^i_{k+j} - delta u^{i-1}_{k+j} give the cost
    J = sum_{j=1}^{N-1} Q e_{k+j}^2 + P e_{k+N}^2 + sum_{j=0}^{N-1} R (Delta delta u_{k+j})^2
with e = r - y (Eq. 7 sums from j = 0, but e_k does not depend on the inputs).
With an input-gain trajectory b_hat in the model (the RBD, Eq. 26:
dx/dt = -theta_hat x + b_hat u + d_hat) the input enters as bd_k b_hat_k u_k instead of
(1 - a_k) u_k; without one (the reactor) the formulas below are unchanged.
Bounds: u in [u_min, u_max], delta u in [du_min, du_max], u^i - u^{i-1} in [Du_min, Du_max],
optional x in [x_min, x_max] and x_{k+N} in [terminal_x_min, terminal_x_max].

Decision variables: the horizon inputs z_j = u_{k+j}; the increments are delta u = T z - u_{k-1} e_1
with T the first-difference matrix. This is the same QP as the one over delta u (an invertible
change of variables), but A = [T; I] stays sparse and constant, which roughly halves OSQP's
time per sample compared with the cumulative-sum rows of the delta-u form.

Condensing: with s the cumulative sum of theta_hat dt, the transition from step l to j is
Phi(j, l) = exp(-(s_j - s_l)); because B = 1 - a, the input gain of u_l on x_j is
Phi(j, l+1) - Phi(j, l), so the prediction matrix G is dense lower triangular and needs no loop.

The QP is set up once, sized for the full horizon N. Near the batch end (N_k = K - k < N) the
steps past the end get zero error weight, their increments are fixed to 0 by their bounds and
their u / x rows are relaxed to +-inf, so the sparsity pattern never changes and each sample
only updates q, l, u and the values of P (and of A when state rows exist).
"""
from __future__ import annotations

import time

import numpy as np
import osqp
import scipy.sparse as sp

from .config import n_samples
from .data import ControlResult, LpvModel
from .lpv import zoh
from .reference import reference_trajectory
from .trajectory_stats import hold_last, median_p99

INF = 1e30  # OSQP_INFTY
_SOLVED = osqp.SolverStatus.OSQP_SOLVED
_SOLVED_INACCURATE = osqp.SolverStatus.OSQP_SOLVED_INACCURATE


def _scalar_measurement(y_k) -> float:
    arr = np.asarray(y_k, dtype=float).reshape(-1)
    if arr.size != 1:
        raise ValueError(f'y_k must be a scalar or shape (1,), got shape {arr.shape}')
    return float(arr[0])


class MlMpc:
    """ML-MPC controller (Eq. 7) with batch-to-batch memory of u and delta u."""

    def __init__(self, cfg: dict):
        m = cfg['mpc']
        self.cfg = cfg
        self.K = n_samples(cfg)
        self.dt = float(cfg['plant']['dt'])
        self.N = int(min(m['horizon'], self.K))
        self.reference = reference_trajectory(cfg)  # (K+1,)
        self.Q, self.R, self.P = float(m['Q']), float(m['R']), float(m['P'])
        # OSQP works best with O(1) data: divide the objective by the largest weight
        self.obj_scale = max(self.Q, self.R, self.P) or 1.0
        self.u_min, self.u_max = float(m['u_min']), float(m['u_max'])
        self.du_min, self.du_max = float(m['du_min']), float(m['du_max'])
        self.Du_min, self.Du_max = float(m['Du_min']), float(m['Du_max'])
        self.x_min, self.x_max = m['x_min'], m['x_max']
        self.xN_min, self.xN_max = m['terminal_x_min'], m['terminal_x_max']
        self.has_state_rows = any(v is not None for v in
                                  (self.x_min, self.x_max, self.xN_min, self.xN_max))
        self.u_init = float(m['u_init'])
        self.inaccurate_tol = float(m.get('inaccurate_tol', 1e-4))
        self.osqp_settings = dict(m['osqp'])
        self.osqp_settings['verbose'] = False
        # batch-to-batch memory: batch 1 sees u^0 = u_init, delta u^0 = 0
        self.u_prev_batch = np.full(self.K, self.u_init)
        self.du_prev_batch = np.zeros(self.K)
        self.setup_count = 0
        self._prob = None
        self.last_plan = None
        self._build_pattern()
        self.model = None
        # RBD without a learned b_hat (e.g. a ModelUpdate without the field): the nominal
        # alpha_Q of the charge, the same as the learner's batch-1 model
        self.b_default = None
        if cfg['plant']['kind'] == 'rbd':
            from .estimators.m1_rbd import nominal_alpha
            self.b_default = nominal_alpha(cfg)
        self._adapt = None  # within-batch theta correction (adaptation.py); off: None
        if m.get('online_adaptation'):
            from .adaptation import ThetaFilter
            self._adapt = ThetaFilter(cfg)
            self.adapt_tol = float(m['adaptation']['apply_tol'])
        self._reset_batch_records()

    # ---- fixed sparsity pattern -------------------------------------------------------
    def _build_pattern(self):
        N = self.N
        # P: dense upper triangle, column-major (CSC) order
        pr, pc = [], []
        for c in range(N):
            for r in range(c + 1):
                pr.append(r)
                pc.append(c)
        self._P_rows, self._P_cols = np.array(pr), np.array(pc)
        self._P_indptr = np.concatenate([[0], np.cumsum(np.arange(1, N + 1))])
        # A = [T; I; G]: delta u rows (T = first difference), u rows, optional state rows
        n_blocks = 3 if self.has_state_rows else 2
        self.n_rows = n_blocks * N
        indices, data, indptr = [], [], [0]
        g_pos, g_rows, g_cols = [], [], []
        for c in range(N):
            indices.append(c)
            data.append(1.0)
            if c + 1 < N:
                indices.append(c + 1)
                data.append(-1.0)
            indices.append(N + c)
            data.append(1.0)
            if self.has_state_rows:
                for r in range(c, N):
                    g_pos.append(len(data))
                    g_rows.append(r)
                    g_cols.append(c)
                    indices.append(2 * N + r)
                    data.append(1.0)  # placeholder, non-zero so nothing gets pruned
            indptr.append(len(indices))
        self._A_indices = np.array(indices)
        self._A_indptr = np.array(indptr)
        self._A_data = np.array(data)
        self._G_pos = np.array(g_pos, dtype=int)
        self._G_rows = np.array(g_rows, dtype=int)
        self._G_cols = np.array(g_cols, dtype=int)
        self._lower = np.tril(np.ones((N, N), dtype=bool))
        self._T = np.eye(N) - np.eye(N, k=-1)
        self._TtT = self._T.T @ self._T

    def _reset_batch_records(self):
        self.u_applied = np.full(self.K, np.nan)
        self.solve_us = []
        self.fallback_count = 0
        self.samples = 0
        self.statuses = []
        self._next_k = 0
        self._u_last = self.u_init  # u_{k-1}; the input before the first sample is u_init

    # ---- batch interface --------------------------------------------------------------
    def start_batch(self, model: LpvModel) -> None:
        K = self.K
        for name in ('theta_hat', 'd_hat'):
            v = np.asarray(getattr(model, name), dtype=float)
            if v.shape != (K,):
                raise ValueError(f'model.{name} must have shape ({K},), got {v.shape}')
            if not np.all(np.isfinite(v)):
                raise ValueError(f'model.{name} has non-finite entries '
                                 f'(first at sample {int(np.argmin(np.isfinite(v)))})')
        theta = np.asarray(model.theta_hat, dtype=float)
        if np.any(theta < 0):
            raise ValueError('model.theta_hat must be >= 0 (UA/MCp is a heat-transfer rate), '
                             f'min is {theta.min()!r}')
        self.model = model
        d_hat = np.asarray(model.d_hat, dtype=float)
        N = self.N
        # pad by N past the batch end so every horizon slice is full-length (the padded
        # steps carry zero weight and fixed increments)
        th_pad = np.concatenate([theta, np.full(N, theta[-1])])
        self._s = np.concatenate([[0.0], np.cumsum(th_pad * self.dt)])  # (K+N+1,)
        _, _, bd = zoh(th_pad, self.dt)
        self._bd_d = bd * np.concatenate([d_hat, np.full(N, d_hat[-1])])
        b_hat = model.b_hat
        if b_hat is None and self.b_default is not None:
            b_hat = np.full(K, self.b_default)
        if b_hat is not None:
            b_hat = np.asarray(b_hat, dtype=float)
            if b_hat.shape != (K,) or not np.all(np.isfinite(b_hat)):
                raise ValueError(f'model.b_hat must be finite with shape ({K},), '
                                 f'got {b_hat.shape}')
            self._b_in = bd * np.concatenate([b_hat, np.full(N, b_hat[-1])])
        else:
            self._b_in = None
        self._ref_pad = np.concatenate([self.reference, np.full(N, self.reference[-1])])
        self._uprev_pad = np.concatenate([self.u_prev_batch, np.full(N, self.u_prev_batch[-1])])
        self._duprev_pad = np.concatenate([self.du_prev_batch, np.zeros(N)])
        self._reset_batch_records()
        if self._adapt is not None:
            self._adapt.reset(theta, d_hat, b_hat)
            self._adapt_applied, self.adapt_count = 0.0, 0
        # A fresh solver each batch (one setup, ~0.5 ms): a batch's inputs then depend only
        # on its model and memory, never on OSQP's warm start and adapted rho from the
        # batch before, so a resumed campaign or a replaced MPC gives the same numbers.
        self._setup(model)

    def end_batch(self) -> None:
        """Commit this batch's applied u and delta u as the previous batch's.

        Samples never computed (a batch stopped early) hold the last applied input."""
        self.set_memory(hold_last(self.u_applied, self.u_init))

    def set_memory(self, u_prev) -> None:
        """The batch-to-batch memory: the previous batch's applied u (delta u is its first
        difference from u_init). Takes effect at the next start_batch."""
        u = np.asarray(u_prev, dtype=float).reshape(-1)
        if u.shape != (self.K,) or not np.all(np.isfinite(u)):
            raise ValueError(f'u_prev must be {self.K} finite values, got shape {u.shape}')
        self.u_prev_batch = u.copy()
        self.du_prev_batch = np.diff(np.concatenate([[self.u_init], u]))

    def align(self, k: int, u_last: float) -> None:
        """Continue at sample k after the plant applied u_last over sample k-1: the plant
        may have held its own input, or this controller may have been away."""
        if not 0 < k <= self.K:
            raise ValueError(f'sample {k} outside 1..{self.K}')
        self.u_applied[k - 1] = u_last
        self._u_last = float(u_last)
        self._next_k = int(k)

    def stats(self) -> dict:
        out = {'qp_solve_us': median_p99(self.solve_us),
               'fallback_count': int(self.fallback_count),
               'samples': int(self.samples)}
        if self._adapt is not None:
            out['adaptation'] = {'applied': int(self.adapt_count),
                                 'delta': float(self._adapt_applied)}
        return out

    # ---- within-batch adaptation (mpc.online_adaptation) ------------------------------
    def _adapt_sample(self, k: int, x_k: float, u_last: float) -> None:
        self._adapt.step(k, x_k, u_last)
        delta = self._adapt.correction()
        if abs(delta - self._adapt_applied) <= self.adapt_tol:
            return
        theta = self._adapt.trajectory(delta)
        lo, hi = self._adapt.theta_min, self._adapt.theta_max
        if not (np.all(np.isfinite(theta)) and theta.min() >= lo and theta.max() <= hi):
            return  # checked like a model update: an unusable trajectory is not applied
        self._set_theta(theta)
        self._adapt_applied = delta
        self.adapt_count += 1

    def _set_theta(self, theta: np.ndarray) -> None:
        """The prediction arrays of start_batch for a new theta_hat (same d_hat, b_hat)."""
        N = self.N
        th_pad = np.concatenate([theta, np.full(N, theta[-1])])
        self._s = np.concatenate([[0.0], np.cumsum(th_pad * self.dt)])
        _, _, bd = zoh(th_pad, self.dt)
        d_hat = self._adapt.d_hat
        self._bd_d = bd * np.concatenate([d_hat, np.full(N, d_hat[-1])])
        b_hat = self._adapt.b_hat
        if b_hat is not None:
            self._b_in = bd * np.concatenate([b_hat, np.full(N, b_hat[-1])])

    # ---- QP data at sample k ----------------------------------------------------------
    def qp_data(self, k: int, x_k: float, u_last: float) -> dict:
        """Dense QP of sample k in z = u_{k..k+N-1} (objective divided by obj_scale):
        min 0.5 z'Hz + g'z  s.t.  lo <= A z <= hi, with x_{k+1..k+N} = f + G z.
        Returns dict H, g, lo, hi, G, f, Nk (Nk = steps inside the batch)."""
        N, K = self.N, self.K
        Nk = min(N, K - k)
        sk = self._s[k:k + N + 1]
        # Phi[r, l] = exp(-(s_{k+r+1} - s_{k+l})): transition from step l to step r+1, l <= r+1
        Phi = np.exp(-np.maximum(sk[1:, None] - sk[None, :], 0.0))
        if self._b_in is None:
            G = np.where(self._lower, Phi[:, 1:] - Phi[:, :N], 0.0)  # B = 1 - a telescopes
        else:
            G = np.where(self._lower, Phi[:, 1:] * self._b_in[k:k + N][None, :], 0.0)
        f = Phi[:, 0] * x_k + np.where(self._lower, Phi[:, 1:], 0.0) @ self._bd_d[k:k + N]
        w = np.zeros(N)
        w[:Nk - 1] = self.Q
        w[Nk - 1] = self.P
        w /= self.obj_scale
        rR = self.R / self.obj_scale
        # delta u target: previous batch's delta u (batch-to-batch integrator); T z - u_last e1
        target = self._duprev_pad[k:k + N].copy()
        target[0] += u_last
        H = G.T @ (G * w[:, None]) + rR * self._TtT
        g = -(G.T @ (w * (self._ref_pad[k + 1:k + N + 1] - f))) - rR * (self._T.T @ target)
        lo = np.empty(self.n_rows)
        hi = np.empty(self.n_rows)
        lo[:N], hi[:N] = self.du_min, self.du_max
        lo[0] += u_last
        hi[0] += u_last
        lo[Nk:N] = hi[Nk:N] = 0.0  # past the batch end the input is held
        up = self._uprev_pad[k:k + N]
        lo[N:2 * N] = np.maximum(self.u_min, up + self.Du_min)
        hi[N:2 * N] = np.minimum(self.u_max, up + self.Du_max)
        lo[N + Nk:2 * N], hi[N + Nk:2 * N] = -INF, INF
        if self.has_state_rows:
            xl = np.full(N, -INF) if self.x_min is None else np.full(N, float(self.x_min))
            xh = np.full(N, INF) if self.x_max is None else np.full(N, float(self.x_max))
            if self.xN_min is not None:
                xl[Nk - 1] = max(xl[Nk - 1], float(self.xN_min))
            if self.xN_max is not None:
                xh[Nk - 1] = min(xh[Nk - 1], float(self.xN_max))
            xl[Nk:], xh[Nk:] = -INF, INF
            lo[2 * N:] = np.where(xl > -INF, xl - f, -INF)
            hi[2 * N:] = np.where(xh < INF, xh - f, INF)
        return {'H': H, 'g': g, 'lo': lo, 'hi': hi, 'G': G, 'f': f, 'Nk': Nk}

    def dense_A(self, G: np.ndarray) -> np.ndarray:
        blocks = [self._T, np.eye(self.N)]
        if self.has_state_rows:
            blocks.append(G)
        return np.vstack(blocks)

    def _ax_values(self, G):
        Ax = self._A_data.copy()
        Ax[self._G_pos] = G[self._G_rows, self._G_cols]
        return Ax

    def _setup(self, model: LpvModel):
        # OSQP fixes its data scaling at setup, so set up with the first real model (k = 0)
        qp = self.qp_data(0, self.reference[0], self.u_init)
        Px = qp['H'][self._P_rows, self._P_cols]
        P = sp.csc_matrix((Px, self._P_rows.copy(), self._P_indptr.copy()),
                          shape=(self.N, self.N))
        A_data = self._ax_values(qp['G']) if self.has_state_rows else self._A_data.copy()
        A = sp.csc_matrix((A_data, self._A_indices.copy(), self._A_indptr.copy()),
                          shape=(self.n_rows, self.N))
        self._prob = osqp.OSQP()
        self._prob.setup(P, qp['g'], A, qp['lo'], qp['hi'], **self.osqp_settings)
        self._last_Px = Px
        self._last_Ax = A_data
        self.setup_count += 1
        self.P_nnz, self.A_nnz = P.nnz, A.nnz

    # ---- one sample -------------------------------------------------------------------
    def feasible_box(self, k: int, u_last: float):
        """Interval of u_k allowed by the u, delta u and Delta u bounds."""
        up = self.u_prev_batch[k]
        lo = max(self.u_min, u_last + self.du_min, up + self.Du_min)
        hi = min(self.u_max, u_last + self.du_max, up + self.Du_max)
        return lo, hi

    def _fallback_input(self, k: int, u_last: float, candidate: float) -> float:
        lo, hi = self.feasible_box(k, u_last)
        if lo > hi:  # bounds conflict (cannot happen from a feasible history): keep u, du
            lo = max(self.u_min, u_last + self.du_min)
            hi = min(self.u_max, u_last + self.du_max)
        return float(min(max(candidate, lo), hi))

    def compute(self, k: int, y_k) -> ControlResult:
        if self.model is None:
            raise RuntimeError('compute() before start_batch()')
        if not 0 <= k < self.K:
            raise ValueError(f'sample {k} outside the batch (0..{self.K - 1})')
        if k != self._next_k:
            raise ValueError(f'sample {k} out of order: expected sample {self._next_k}')
        x_k = _scalar_measurement(y_k)
        u_last = self._u_last
        self.samples += 1
        if self._adapt is not None:
            self._adapt_sample(k, x_k, u_last)
        if not np.isfinite(x_k):
            # no state to predict from: hold the last input (inside all bounds)
            u = self._fallback_input(k, u_last, u_last)
            return self._commit(k, u, 'fallback:nonfinite_measurement', 0.0, True)

        qp = self.qp_data(k, x_k, u_last)
        kwargs = dict(q=qp['g'], l=qp['lo'], u=qp['hi'])
        # P (and A) only change with theta_hat along the horizon and with the shrinking
        # horizon; skipping an unchanged matrix saves OSQP a KKT refactorisation
        Px = qp['H'][self._P_rows, self._P_cols]
        if not np.array_equal(Px, self._last_Px):
            kwargs['Px'] = self._last_Px = Px
        if self.has_state_rows:
            Ax = self._ax_values(qp['G'])
            if not np.array_equal(Ax, self._last_Ax):
                kwargs['Ax'] = self._last_Ax = Ax
        prob = self._prob
        t0 = time.perf_counter_ns()
        prob.update(**kwargs)
        res = prob.solve(raise_error=False)
        solve_us = (time.perf_counter_ns() - t0) / 1e3
        self.solve_us.append(solve_us)
        info = res.info
        self.last_plan = res.x.copy()  # OSQP's horizon inputs u_{k..k+N-1}, for tests / plots
        ok = info.status_val == _SOLVED or (
            info.status_val == _SOLVED_INACCURATE and np.isfinite(info.prim_res)
            and info.prim_res <= self.inaccurate_tol)
        if ok and np.all(np.isfinite(res.x)):
            # clip the O(eps) constraint violation of ADMM so the bounds hold exactly
            u = self._fallback_input(k, u_last, float(res.x[0]))
            return self._commit(k, u, str(info.status), solve_us, False)
        # previous batch's input, pushed into the feasible box around the last input
        u = self._fallback_input(k, u_last, float(self.u_prev_batch[k]))
        return self._commit(k, u, f'fallback:{info.status}', solve_us, True)

    def _commit(self, k, u, status, solve_us, fallback) -> ControlResult:
        self.u_applied[k] = u
        self._u_last = u
        self._next_k = k + 1
        self.statuses.append(status)
        if fallback:
            self.fallback_count += 1
        return ControlResult(u=np.array([u]), status=status, solve_us=solve_us,
                             fallback=fallback)
