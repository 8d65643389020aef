"""Method 1: constitutive relations (Eq. 8, 17).

d_hat^i_k = f_d(x^{i-1}): the case study's constitutive relation for d
(CaseStudy.constitutive_disturbance) on the measured states of the previous batch; for
the reactor the reaction heat -(dHV/MCp) k0 exp(-E/RT) CA^2 of the measured T and CA.

Interval value (learner.m1.d_interval, default 'mean'): the MPC holds d_hat_k over
[t_k, t_k+1), so the value that predicts x_{k+1} best is the interval average of the
reaction heat; the trapezoid (f(k) + f(k+1)) / 2 is second-order accurate for it, the
left-point f(k) is first-order (its one-step error is dt/2 * (d_{k+1} - d_k), which
accumulates over the horizon while the reaction heat rises and falls). 'point' gives
the paper's literal f(T_k, CA_k). The averaging also halves the variance of the
measurement-noise part; no further smoothing is applied, because with 0.1 degC on T
and 0.002 mol/l on CA the relative noise of d_hat is only ~1.5 % (dlnd/dT =
E/R / T^2 ~ 0.15 per K), far below what the MPC's horizon notices.

theta: the paper has no f_theta for the reactor and takes theta_hat = theta ("perfect"):
`m1` uses the schedule value of the batch whose data it processes and marks
theta_known=True. `m1_ls` instead estimates a constant theta_hat over the batch by least
squares on the measured T / Tj data given that d_hat (no plant truth), using the
trapezoidal form of the exact ZOH relation (see _common), solved in closed form,
clipped to [theta_min, theta_max], after the same zero-phase low-pass on T, Tj and d
(learner.m1_ls.prefilter_cutoff, fraction of Nyquist, >= 1 = off) against the
closed-loop noise bias (see m2). A ridge term (learner.m1_ls.ridge, relative to the
regressor energy) pulls towards the previous theta_hat only when the data carry no
information (u = T throughout).
"""
from __future__ import annotations

import numpy as np

from ..case_study import case_of
from ..data import BatchData, LpvModel
from ._common import Estimator, bilinear_d_factor, theta_from_bilinear, zero_phase_lowpass


class Method1(Estimator):
    method = 'm1'

    def __init__(self, cfg):
        super().__init__(cfg)
        self.d_interval = cfg.learner.m1.d_interval
        self.case = case_of(cfg)
        self.nx = int(self.case.plant_class.nx)  # f_d needs every measured state

    def d_hat_from(self, x: np.ndarray) -> np.ndarray:
        """f_d per sample interval from the measured states (K+1, nx) -> (K,)."""
        f = self.case.constitutive_disturbance(self.cfg, x)
        if self.d_interval == 'mean':
            return 0.5 * (f[:-1] + f[1:])
        return f[:-1].copy()

    def update(self, data: BatchData, model: LpvModel) -> LpvModel:
        _, x, _ = self._arrays(data, model, need_x_cols=self.nx)
        d_hat = self.d_hat_from(x)
        theta = self.cfg.theta_for_batch(int(data.batch))
        return LpvModel(batch=int(data.batch) + 1, theta_hat=np.full(self.K, theta),
                        d_hat=d_hat, theta_known=True)


class Method1LeastSquares(Method1):
    method = 'm1_ls'

    def __init__(self, cfg):
        super().__init__(cfg)
        self.ridge = float(cfg.learner.m1_ls.ridge)
        self.prefilter = float(cfg.learner.m1_ls.prefilter_cutoff)

    def estimate_theta(self, y: np.ndarray, u: np.ndarray, d: np.ndarray,
                       theta_prior: float) -> float:
        """Constant theta from (T_{k+1}-T_k)/dt = g (u_k - Tbar_k) + q_k, q = d / (h coth h)."""
        dt = self.dt
        beta = np.diff(y) / dt
        alpha = u - 0.5 * (y[:-1] + y[1:])
        energy = float(alpha @ alpha)
        weight = self.ridge * max(energy, 1.0)
        g_prior = 2.0 / dt * np.tanh(theta_prior * dt / 2.0)
        theta = theta_prior
        # q depends on theta only through h coth(h) = 1 + O((theta dt)^2): a fixed point
        # converges to machine precision in a few passes
        for _ in range(20):
            q = d / bilinear_d_factor(theta, dt)
            g = (alpha @ (beta - q) + weight * g_prior) / (energy + weight)
            new = theta_from_bilinear(g, dt)
            if abs(new - theta) <= 1e-15 * max(1.0, abs(theta)):
                theta = new
                break
            theta = new
        return float(np.clip(theta, self.theta_min, self.theta_max))

    def update(self, data: BatchData, model: LpvModel) -> LpvModel:
        y, x, u = self._arrays(data, model, need_x_cols=self.nx)
        d_hat = self.d_hat_from(x)
        if 0.0 < self.prefilter < 1.0:
            # state-variable filter: one zero-phase low-pass on T, Tj and d keeps the
            # (theta-constant, linear) difference equation exact and removes most of the
            # closed-loop correlation between Tj_k (computed from noisy T_k) and the noise
            # of T_{k+1} - T_k, which biases theta upwards (~5 % at 0.1 degC, P gain 2)
            y, u, d_fit = (zero_phase_lowpass(v, 2, self.prefilter) for v in (y, u, d_hat))
        else:
            d_fit = d_hat
        theta = self.estimate_theta(y, u, d_fit, float(np.mean(model.theta_hat)))
        return LpvModel(batch=int(data.batch) + 1, theta_hat=np.full(self.K, theta),
                        d_hat=d_hat, theta_known=False)
