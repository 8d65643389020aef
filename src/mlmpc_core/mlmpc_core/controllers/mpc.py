"""ML-MPC quadratic program of Eq. 7, condensed, solved by OSQP (set up once, updated per sample;
`mpc.solver: daqp` selects DAQP instead, qp_backends.py).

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

Within a batch only x_k (the measurement) and u_{k-1} change from sample to sample; the rest
of every sample's QP (G, H, the free response to d_hat, the bounds) is computed once in
start_batch for the whole batch (_tables), so compute() is a few vector operations and the
solver call. qp_data builds one sample's QP from scratch, densely: the reference the tables
are tested against, bit for bit.

Over 400 lines by choice: the build of the condensed QP, its per-sample update and the
tables precomputed per batch share one index layout; split, each part would reach into
the others' arrays.
"""
from __future__ import annotations

import math
import time

import numpy as np
import scipy.sparse as sp
from numpy.lib.stride_tricks import sliding_window_view as _windows

from ..case_study import case_of
from ..data import ControlResult, LpvModel
from ..lpv import zoh
from ..reference import reference_trajectory
from ..trajectory_stats import hold_last, median_p99
from .input_constraints import InputBounds
from .qp_backends import make_backend

INF = 1e30  # OSQP_INFTY


def _scalar_measurement(y_k) -> float:
    if type(y_k) is float:
        return y_k
    if type(y_k) is np.ndarray and y_k.shape == (1,):
        return float(y_k[0])
    arr = np.asarray(y_k, dtype=float).reshape(-1)
    if arr.size != 1:
        raise ValueError(f'y_k must be a scalar or shape (1,), got shape {arr.shape}')
    return float(arr[0])


def _changed(table_id, values, sent_id, last_values):
    """(values to hand the solver or None, the id now sent, the values it holds): a table
    row whose id was sent already, or whose values equal the solver's, sends nothing."""
    if table_id == sent_id:
        return None, sent_id, last_values
    if np.array_equal(values, last_values):
        return None, table_id, last_values
    return values, table_id, values


class MlMpc:
    """ML-MPC controller (Eq. 7) with batch-to-batch memory of u and delta u."""

    def __init__(self, cfg):
        m = cfg.mpc
        self.cfg = cfg
        self.K = cfg.n_samples
        self.dt = float(cfg.plant.dt)
        self.N = m.horizon_for(self.K)
        self.reference = reference_trajectory(cfg)  # (K+1,)
        self.Q, self.R, self.P = float(m.Q), float(m.R), float(m.P)
        # OSQP works best with O(1) data: divide the objective by the largest weight
        self.obj_scale = max(self.Q, self.R, self.P) or 1.0
        self.bounds = InputBounds.from_config(m)
        self.u_min, self.u_max = self.bounds.u_min, self.bounds.u_max
        self.du_min, self.du_max = self.bounds.du_min, self.bounds.du_max
        self.Du_min, self.Du_max = self.bounds.Du_min, self.bounds.Du_max
        self.x_min, self.x_max = m.x_min, m.x_max
        self.xN_min, self.xN_max = m.terminal_x_min, m.terminal_x_max
        self.has_state_rows = any(v is not None for v in
                                  (self.x_min, self.x_max, self.xN_min, self.xN_max))
        self.u_init = float(m.u_init)
        self.inaccurate_tol = float(m.inaccurate_tol)
        self.osqp_settings = m.osqp.as_kwargs()
        self.osqp_settings['verbose'] = False
        self.solver = m.solver
        self._backend = make_backend(self.solver, m)
        # batch-to-batch memory: batch 1 sees u^0 = u_init, delta u^0 = 0
        self.u_prev_batch = np.full(self.K, self.u_init)
        self.du_prev_batch = np.zeros(self.K)
        self.setup_count = 0
        self._prob = None
        self.last_plan = None
        self._build_pattern()
        self.model = None
        # a case study of the input-gain form without a learned b_hat (e.g. a ModelUpdate
        # without the field): its nominal gain, the same as the learner's batch-1 model
        self.b_default = case_of(cfg).nominal_input_gain(cfg)
        self._adapt = None  # within-batch theta correction (adaptation.py); off: None
        if m.online_adaptation:
            from ..adaptation import ThetaFilter
            self._adapt = ThetaFilter(cfg)
            self.adapt_tol = float(m.adaptation.apply_tol)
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
        self._u_prev_list = self.u_prev_batch.tolist()  # per-sample reads as Python floats
        self._tables(0)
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
        self._tables(k)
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
        """Dense QP of sample k in z = u_{k..k+N-1} (objective divided by obj_scale), built from
        scratch (compute() gets the same numbers from the batch tables):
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
        # the solver fixes its data scaling at setup, so set up with the first real model (k = 0)
        qp = self.qp_data(0, self.reference[0], self.u_init)
        Px = qp['H'][self._P_rows, self._P_cols]
        P = sp.csc_matrix((Px, self._P_rows.copy(), self._P_indptr.copy()),
                          shape=(self.N, self.N))
        A_data = self._ax_values(qp['G']) if self.has_state_rows else self._A_data.copy()
        A = sp.csc_matrix((A_data, self._A_indices.copy(), self._A_indptr.copy()),
                          shape=(self.n_rows, self.N))
        self._backend.setup(P, qp['g'], A, qp['lo'], qp['hi'], H=qp['H'],
                            A_dense=self.dense_A(qp['G']))
        self._prob = getattr(self._backend, 'prob', None)
        self._last_Px = Px
        self._last_Ax = A_data
        self._sent_P = self._sent_A = None
        self.setup_count += 1
        self.P_nnz, self.A_nnz = P.nnz, A.nnz

    # ---- per-batch tables -------------------------------------------------------------
    def _tables(self, k0: int) -> None:
        """What qp_data computes at samples k0..K-1 that does not depend on the measurement or
        the last input: everything but x_k and u_last is fixed once the batch's model and
        memory are. Computed with the same element-wise operations and the same BLAS calls
        per sample as qp_data, so compute() hands the solver the identical numbers (OSQP's
        termination test at its check interval makes even rounding-level differences show up
        as 1e-7 changes in the applied inputs)."""
        N, K = self.N, self.K
        n = K - k0
        sk = _windows(self._s, N + 1)[k0:K]
        Phi = np.subtract(sk[:, 1:, None], sk[:, None, :])  # (n, N, N+1), in place from here
        np.maximum(Phi, 0.0, out=Phi)
        np.negative(Phi, out=Phi)
        np.exp(Phi, out=Phi)
        if self._b_in is None:
            G = np.where(self._lower, Phi[:, :, 1:] - Phi[:, :, :N], 0.0)
        else:
            G = np.where(self._lower, Phi[:, :, 1:] * _windows(self._b_in, N)[k0:K][:, None, :],
                         0.0)
        M = np.where(self._lower, Phi[:, :, 1:], 0.0)
        bd_d = _windows(self._bd_d, N)[k0:K]
        Fd = np.empty((n, N))
        for i in range(n):  # one gemv each, as in qp_data (a batched product sums differently)
            Fd[i] = M[i] @ bd_d[i]
        Nk = np.minimum(N, K - np.arange(k0, K))[:, None]
        col = np.arange(N)[None, :]
        W = np.where(col < Nk - 1, self.Q, np.where(col == Nk - 1, self.P, 0.0))
        W /= self.obj_scale
        rR = self.R / self.obj_scale
        H = np.matmul(G.transpose(0, 2, 1), G * W[:, :, None]) + rR * self._TtT
        # C order: the solver's extension reads a row's memory as it is
        Px = np.ascontiguousarray(H[:, self._P_rows, self._P_cols])
        dup = _windows(self._duprev_pad, N)[k0:K]
        TtD = dup.copy()  # T' target without u_last: target_l - target_{l+1}
        TtD[:, :-1] -= dup[:, 1:]
        rTtD = rR * TtD  # its row 0 is redone per sample with u_last
        lo = np.empty((n, self.n_rows))
        hi = np.empty((n, self.n_rows))
        lo[:, :N], hi[:, :N] = self.du_min, self.du_max
        past = col >= Nk  # steps past the batch end
        lo[:, :N][past] = hi[:, :N][past] = 0.0
        up = _windows(self._uprev_pad, N)[k0:K]
        lo[:, N:2 * N] = np.where(past, -INF, np.maximum(self.u_min, up + self.Du_min))
        hi[:, N:2 * N] = np.where(past, INF, np.minimum(self.u_max, up + self.Du_max))
        self._k0 = k0
        self._t_H, self._t_Px = H, Px
        self._rR = rR
        phi0 = np.ascontiguousarray(Phi[:, :, 0])
        ref = _windows(self._ref_pad, N)[k0 + 1:K + 1]
        dup1 = dup[:, 1] if N > 1 else np.zeros(n)  # t_0 - 0.0 is t_0 exactly
        # samples in a row with the same P values share an id: the solver gets P when it
        # changes (a KKT refactorisation), ids unique across recomputations
        base = getattr(self, '_gid_next', 0)
        newP = np.ones(n, dtype=bool)
        newP[1:] = np.any(Px[1:] != Px[:-1], axis=1)
        self._t_Pid = base + np.cumsum(newP)
        self._gid_next = base + n + 1
        self._sent_P = None
        if self.has_state_rows:
            xl = np.full((n, N), -INF if self.x_min is None else float(self.x_min))
            xh = np.full((n, N), INF if self.x_max is None else float(self.x_max))
            last = np.arange(n), Nk[:, 0] - 1
            if self.xN_min is not None:
                xl[last] = np.maximum(xl[last], float(self.xN_min))
            if self.xN_max is not None:
                xh[last] = np.minimum(xh[last], float(self.xN_max))
            xl[past], xh[past] = -INF, INF
            self._t_xl, self._t_xh = xl, xh
            self._t_xl_fin, self._t_xh_fin = xl > -INF, xh < INF
            Ax = np.broadcast_to(self._A_data, (n, self._A_data.size)).copy()
            Ax[:, self._G_pos] = G[:, self._G_rows, self._G_cols]
            self._t_Ax = np.ascontiguousarray(Ax)
            newA = np.ones(n, dtype=bool)
            newA[1:] = np.any(Ax[1:] != Ax[:-1], axis=1)
            self._t_Aid = base + np.cumsum(newA)
            self._sent_A = None
        # -(G' e) as (-G)' e: negation is exact, so the numbers are the same, one step less
        self._t_Gneg_T = np.negative(G, out=G).transpose(0, 2, 1)
        # one sample's rows as ready-made views: compute() indexes one list
        self._t_rows = list(zip(phi0, Fd, W, ref, self._t_Gneg_T, rTtD, lo, hi,
                                dup[:, 0].tolist(), dup1.tolist()))

    def _sample_qp(self, k: int, x_k: float, u_last: float):
        """q, l, u of sample k (qp_data's g, lo, hi, the same numbers) from the batch tables,
        and the row i of the tables. l and u are the tables' own rows, completed in place
        (each row serves one sample)."""
        if k < self._k0:
            self._tables(k)
        i = k - self._k0
        phi0, Fd, W, ref, Gneg_T, rTtD, lo, hi, dup0, dup1 = self._t_rows[i]
        f = phi0 * x_k + Fd
        gte = Gneg_T @ (W * (ref - f))
        q = gte - rTtD
        # row 0 of T' target holds u_last: target_0 = delta u^{i-1}_k + u_last
        q[0] = gte[0] - self._rR * ((dup0 + u_last) - dup1)
        lo[0] = self.du_min + u_last
        hi[0] = self.du_max + u_last
        if self.has_state_rows:
            N = self.N
            lo[2 * N:] = np.where(self._t_xl_fin[i], self._t_xl[i] - f, -INF)
            hi[2 * N:] = np.where(self._t_xh_fin[i], self._t_xh[i] - f, INF)
        return q, lo, hi, i

    def _matrix_updates(self, i: int):
        """The P (and A) values to hand the solver at table row i: None when unchanged since
        the last ones it got (qp_data's values compared exactly, as the solver would see)."""
        Px, self._sent_P, self._last_Px = _changed(self._t_Pid[i], self._t_Px[i],
                                                   self._sent_P, self._last_Px)
        Ax = None
        if self.has_state_rows:
            Ax, self._sent_A, self._last_Ax = _changed(self._t_Aid[i], self._t_Ax[i],
                                                       self._sent_A, self._last_Ax)
        return Px, Ax

    # ---- one sample -------------------------------------------------------------------
    def feasible_box(self, k: int, u_last: float):
        """Interval of u_k allowed by the u, delta u and Delta u bounds."""
        return self.bounds.box(u_last, float(self.u_prev_batch[k]))

    def _fallback_input(self, k: int, u_last: float, candidate: float) -> float:
        return self.bounds.clip(candidate, u_last, float(self.u_prev_batch[k]))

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
        if not math.isfinite(x_k):
            # no state to predict from: hold the last input (inside all bounds)
            u = self._fallback_input(k, u_last, u_last)
            return self._commit(k, u, 'fallback:nonfinite_measurement', 0.0, True)

        q, lo, hi, i = self._sample_qp(k, x_k, u_last)
        self.last_qp = (q, lo, hi)
        # P (and A) only change with theta_hat along the horizon and with the shrinking
        # horizon; skipping an unchanged matrix saves the solver a refactorisation
        Px, Ax = self._matrix_updates(i)
        dense = {}
        if self._backend.dense:
            dense['H'] = self._t_H[i]
            if Ax is not None:
                dense['A_dense'] = self.dense_A(-self._t_Gneg_T[i].T)
        t0 = time.perf_counter_ns()
        x, status, ok = self._backend.solve(q, lo, hi, Px=Px, Ax=Ax, **dense)
        solve_us = (time.perf_counter_ns() - t0) / 1e3
        self.solve_us.append(solve_us)
        self.last_plan = x  # the solver's horizon inputs u_{k..k+N-1}, for tests / plots
        up = self._u_prev_list[k]
        if ok:
            # clip the O(eps) constraint violation of ADMM so the bounds hold exactly
            u = self.bounds.clip(float(x[0]), u_last, up)
            return self._commit(k, u, status, solve_us, False)
        # previous batch's input, pushed into the feasible box around the last input
        u = self.bounds.fallback(u_last, up)
        return self._commit(k, u, f'fallback:{status}', solve_us, True)

    def _commit(self, k, u, status, solve_us, fallback) -> ControlResult:
        self.u_applied[k] = u
        self._u_last = u
        self._next_k = k + 1
        self.statuses.append(status)
        if fallback:
            self.fallback_count += 1
        return ControlResult(u=np.array([u]), status=status, solve_us=solve_us,
                             fallback=fallback)
