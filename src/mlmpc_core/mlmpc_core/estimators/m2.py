"""Method 2: identification from input-output data (Eq. 12, 18-20), an L1-regularised QP.

Difference equation (one row per sample interval k = 0..K-1), in temperature units:

    T_{k+1} - T_k = dt g (Tj_k - (T_k + T_{k+1})/2) + dt q_k,

the trapezoidal form of the exact ZOH model (see _common: theta = (2/dt) artanh(g dt/2),
d_k = q_k h coth h, h = theta dt/2). The paper writes it with Euler and the regressor
(Tj - T)_k; on noisy T that regressor shares the sample T_k with the left-hand side, so
least squares is biased by ~ +sigma^2 / (dt var(Tj - T)) (errors in variables; the
variance that counts is what the regularised d does not absorb, so it can be small);
the mean of the two samples makes regressor and left-hand side noise uncorrelated.

Unknowns gamma = [g, q_0 .. q_{K-1}]: K equations, K+1 unknowns, so the plain least
squares problem is ill-posed (any theta fits with q = residual). The regularised problem

    min_gamma  ||A gamma - b||^2 + lambda_eff ||D gamma||_1

is a QP (auxiliary w >= |D gamma|), solved with OSQP; theta is not penalised (that
would only bias it) but bounded to [theta_min, theta_max] inside the QP.
Penalty (learner.m2.penalty):
  'fused' (default): lambda_eff (||Delta q||_1 + rho ||q||_1), the fused lasso. The
        reaction heat is a short burst at the start of the batch (CA is used up within
        minutes at 30 degC) and zero afterwards: the rho term gives the sparsity the paper
        uses lasso for (d = 0 on the tail identifies theta), the difference term keeps the
        burst in one piece instead of shrinking it sample by sample.
  'tv': differences only. Fails in closed loop at small lambda: a slowly varying q can
        absorb theta (Tj - T), so theta is no longer identified.
  'l1': the paper's literal lambda ||gamma||_1 on every q_k (and g): shrinks the burst to
        zero well before it has removed the noise.
On the batch reactor with 0.1 degC noise (open loop and a P feedback of gain 3, three
noise seeds) 'fused' with lambda = 30 gave theta within ~2-3 % and an rms d error of
~0.02 K/min (d rms 0.043); 'l1' at any lambda returned d ~ 0, 'tv' at lambda <= 100
failed in closed loop.
Scaling of lambda: see `Method2.lambda_eff` (noise std estimated from the data, times
dt, over sqrt(K)), which makes the default independent of noise level and batch length.
Before the QP, T and Tj pass through the same zero-phase low-pass (`prefiltered`,
learner.m2.prefilter_cutoff); afterwards d_hat is smoothed by a zero-phase Butterworth
low-pass (filtfilt; learner.m2 filter_order / filter_cutoff, fractions of Nyquist) as in
the paper, which removes the staircase the L1 terms leave.
"""
from __future__ import annotations

import numpy as np
import osqp
from scipy import sparse

from ..data import BatchData, LpvModel
from ._common import (Estimator, bilinear_d_factor, theta_from_bilinear,
                      zero_phase_lowpass)


def noise_scale(y: np.ndarray) -> float:
    """Robust std of white measurement noise on y from its second differences (MAD).

    For white noise n, the second difference has variance 6 sigma^2; the smooth part of
    a batch temperature contributes little to it at the sample time used here.
    """
    dd = np.diff(y, 2)
    mad = float(np.median(np.abs(dd - np.median(dd))))
    return 1.4826 * mad / np.sqrt(6.0)


class Method2(Estimator):
    method = 'm2'

    def __init__(self, cfg):
        super().__init__(cfg)
        self.opts = cfg.learner.m2  # the method's section
        self.osqp_settings = dict(eps_abs=1e-9, eps_rel=1e-9, max_iter=100000,
                                  polishing=True, verbose=False)

    # ---- problem data -------------------------------------------------------------
    def regression(self, y: np.ndarray, u: np.ndarray):
        """(A, b) of the stacked difference equation, rows in degC: A = dt [alpha, I]."""
        dt = self.dt
        alpha = u - 0.5 * (y[:-1] + y[1:])
        K = u.size
        A = sparse.hstack([sparse.csc_matrix(dt * alpha.reshape(-1, 1)),
                           dt * sparse.identity(K, format='csc')], format='csc')
        return A, np.diff(y)

    def penalty_matrix(self, K: int):
        """D of the L1 term over gamma = [g, q_0..q_{K-1}]."""
        if self.opts.penalty == 'l1':
            return sparse.identity(K + 1, format='csc')
        D = sparse.diags([-np.ones(K - 1), np.ones(K - 1)], [0, 1], shape=(K - 1, K))
        if self.opts.penalty == 'fused':
            D = sparse.vstack([D, self.opts.rho * sparse.identity(K)])
        return sparse.hstack([sparse.csc_matrix((D.shape[0], 1)), D], format='csc')

    def lambda_eff(self, y_raw: np.ndarray) -> float:
        """lambda scaled by the data: lambda * dt * sigma_f / sqrt(K).

        The L1 term is in K/min (q and its differences), the squared residual in degC^2.
        sigma_f is the noise std left after the prefilter, sigma_hat * sqrt(cutoff)
        (white noise through a low-pass keeping that fraction of the band), with
        sigma_hat estimated robustly from the raw data, so the weight grows with the
        noise it must suppress; dt converts q to degC per interval, 1/sqrt(K) keeps the
        balance when the number of rows changes; noise_floor (degC) keeps the problem
        well-posed on noise-free data.
        """
        frac = self.opts.prefilter_cutoff if 0.0 < self.opts.prefilter_cutoff < 1.0 else 1.0
        sigma = max(noise_scale(y_raw) * np.sqrt(frac), self.opts.noise_floor)
        return self.opts.lambda_ * self.dt * sigma / np.sqrt(y_raw.size - 1)

    def prefiltered(self, y: np.ndarray, u: np.ndarray):
        """Same zero-phase low-pass on T and Tj (a state-variable filter).

        With theta constant the difference equation is linear time-invariant in (T, Tj, q),
        so filtering every signal with one LTI filter keeps it exact (q becomes the
        filtered reaction heat). It removes most of the noise from the differences and,
        in closed loop, most of the correlation between the input (computed from the
        noisy T_k) and the noise in T_{k+1} - T_k, which otherwise biases theta upwards
        (~10 % with a proportional feedback of gain 3 at 0.1 degC).
        """
        if not 0.0 < self.opts.prefilter_cutoff < 1.0:
            return y, u
        return (zero_phase_lowpass(y, self.opts.filter_order, self.opts.prefilter_cutoff),
                zero_phase_lowpass(u, self.opts.filter_order, self.opts.prefilter_cutoff))

    def solve_qp(self, y: np.ndarray, u: np.ndarray, lam_eff: float):
        """gamma = [g, q] minimising ||A gamma - b||^2 + lam_eff ||D gamma||_1 (OSQP)."""
        A, b = self.regression(y, u)
        K = u.size
        D = self.penalty_matrix(K)
        m = D.shape[0]
        n = K + 1
        # variables z = [gamma (n), w (m)], w >= |D gamma|
        P = sparse.block_diag([2.0 * (A.T @ A), sparse.csc_matrix((m, m))], format='csc')
        qv = np.concatenate([-2.0 * (A.T @ b), np.full(m, lam_eff)])
        Im = sparse.identity(m, format='csc')
        g_lo = 2.0 / self.dt * np.tanh(self.theta_min * self.dt / 2.0)
        g_hi = 2.0 / self.dt * np.tanh(self.theta_max * self.dt / 2.0)
        e0 = sparse.csc_matrix(([1.0], ([0], [0])), shape=(1, n + m))
        Cons = sparse.vstack([sparse.hstack([D, -Im]), sparse.hstack([D, Im]), e0],
                             format='csc')
        lo = np.concatenate([np.full(m, -np.inf), np.zeros(m), [g_lo]])
        hi = np.concatenate([np.zeros(m), np.full(m, np.inf), [g_hi]])
        solver = osqp.OSQP()
        solver.setup(P=sparse.triu(P, format='csc'), q=qv, A=Cons, l=lo, u=hi,
                     **self.osqp_settings)
        res = solver.solve(raise_error=False)
        status = str(res.info.status)
        if res.x is None or not np.all(np.isfinite(res.x[:n])) or 'solved' not in status:
            raise RuntimeError(f'Method 2 QP not solved: {status}')
        return res.x[0], res.x[1:n].copy(), status

    # ---- estimator ------------------------------------------------------------------
    def update(self, data: BatchData, model: LpvModel) -> LpvModel:
        y_raw, _, u_raw = self._arrays(data, model)
        y, u = self.prefiltered(y_raw, u_raw)
        g, q, _ = self.solve_qp(y, u, self.lambda_eff(y_raw))
        theta = float(np.clip(theta_from_bilinear(g, self.dt), self.theta_min, self.theta_max))
        d_raw = q * bilinear_d_factor(theta, self.dt)
        d_hat = zero_phase_lowpass(d_raw, self.opts.filter_order, self.opts.filter_cutoff)
        return LpvModel(batch=int(data.batch) + 1, theta_hat=np.full(self.K, theta),
                        d_hat=d_hat, theta_known=False)
