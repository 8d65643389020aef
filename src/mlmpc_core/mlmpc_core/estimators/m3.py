"""Method 3: adaptive learning with the projection operator (Eq. 13-14, 21).

Prediction error. The current model (theta_hat^{i-1}, d_hat^{i-1}) is simulated with the
exact ZOH LPV step over the previous batch's inputs from the measured initial
temperature: xhat_0 = y_0, xhat_{k+1} = a_k xhat_k + (1 - a_k) u_k + bd_k d_k.
ebar_k = y_k - xhat_k (measured minus predicted, degC), J = 1/2 sum_k ebar_k^2.

Sign of the theta update (derived, not read off the garbled text). A change of theta_j
moves every later prediction: d xhat_{j+1}/d theta_j = s_j = -dt a_j (xhat_j - u_j)
+ (d bd/d theta)_j d_j, carried forward by the factors a. So
-dJ/d theta_j = s_j p_j with the adjoint p_j = ebar_{j+1} + a_{j+1} p_{j+1} (p_{K-1} =
ebar_K), the error accumulated over the samples theta_j influences. The update is the
descent direction

    theta^i_j = clip(theta^{i-1}_j + Gamma_theta Proj(theta^{i-1}_j, s_j p_j)),

which to first order is the paper's Gamma Proj(theta, -x ebar): s_j ~ -dt (x - u)_j,
i.e. "minus regressor times error" (x - u is the regressor of -theta (x - u)); the
adjoint replaces the single error sample by the error theta_j actually causes later.
Gamma_theta (learner.m3.gamma_theta, default 0.1, units 1/(degC^2 min^2)) was chosen on
a fixed plant (true reactor, fixed input, theta_hat0 = 3): the prediction error falls
every batch at 0.05, 0.1 and 0.3 and oscillates / diverges at 1.
The projection keeps theta_hat in [theta_min, theta_max] in continuous time; the
discrete step is also clipped there.

Disturbance update (Eq. 21, d^i_k = d^{i-1}_k + lambda e^{i-1}_k). ebar is in degC and
d in K/min, so the error is converted into the disturbance change that removes it:
the one-step model inverse (ebar_{k+1} - a_k ebar_k) / bd_k. With lambda = 0.25 the
prediction error on the same data falls by exactly (1 - lambda) per update (smoothing
off, theta held; a monotone
contraction, unlike a plain P-type update whose transient grows when a ~ 1). The
inverse differentiates the measurement noise (~ sqrt(2) sigma / dt per sample), so the
increment is smoothed by a zero-phase Butterworth low-pass (learner.m3.smooth_cutoff,
fraction of Nyquist; >= 1 turns it off) before it is added.
"""
from __future__ import annotations

import numpy as np

from ..data import BatchData, LpvModel
from ._common import Estimator, simulate_lpv, zero_phase_lowpass, zoh_coefficients
from .projection import proj


def dbd_dtheta(theta, dt: float):
    """Derivative of bd = (1 - e^{-theta dt}) / theta with respect to theta."""
    theta = np.asarray(theta, dtype=float)
    a, bd = zoh_coefficients(theta, dt)
    small = theta * dt < 1e-6
    safe = np.where(small, 1.0, theta)
    return np.where(small, -dt * dt / 2.0 + theta * dt ** 3 / 3.0, (dt * a - bd) / safe)


def prediction_error(y, u, theta, d, dt):
    """(ebar, xhat): measured minus simulated output of the model over the batch."""
    xhat = simulate_lpv(y[0], u, theta, d, dt)
    return y - xhat, xhat


def theta_direction(y, u, theta, d, dt):
    """-dJ/dtheta_j for J = 1/2 ||ebar||^2 (adjoint of the ZOH simulation), (K,)."""
    ebar, xhat = prediction_error(y, u, theta, d, dt)
    a, _ = zoh_coefficients(theta, dt)
    K = u.size
    s = -dt * a * (xhat[:-1] - u) + dbd_dtheta(theta, dt) * d
    p = np.empty(K)
    p[K - 1] = ebar[K]
    for j in range(K - 2, -1, -1):
        p[j] = ebar[j + 1] + a[j + 1] * p[j + 1]
    return s * p


class Method3(Estimator):
    method = 'm3'

    def __init__(self, cfg):
        super().__init__(cfg)
        self.opts = cfg.learner.m3  # the method's section
        self.smooth_order = 2

    def d_increment(self, ebar, theta):
        a, bd = zoh_coefficients(theta, self.dt)
        raw = (ebar[1:] - a * ebar[:-1]) / bd
        return zero_phase_lowpass(raw, self.smooth_order, self.opts.smooth_cutoff)

    def update(self, data: BatchData, model: LpvModel) -> LpvModel:
        y, _, u = self._arrays(data, model)
        theta, d = model.theta_hat, model.d_hat
        ebar, _ = prediction_error(y, u, theta, d, self.dt)
        direction = theta_direction(y, u, theta, d, self.dt)
        theta_new = theta + self.opts.gamma_theta * proj(theta, direction, self.theta_min,
                                                     self.theta_max, self.opts.eps)
        theta_new = np.clip(theta_new, self.theta_min, self.theta_max)
        d_new = d + self.opts.lambda_d * self.d_increment(ebar, theta)
        return LpvModel(batch=int(data.batch) + 1, theta_hat=theta_new, d_hat=d_new,
                        theta_known=False)
