"""Adaptation within the batch (`mpc.online_adaptation`): a correction delta of theta_hat,
estimated sample by sample from the batch's own measurements, applied by the MPC over the
rest of the batch and its horizon.

The learner's model for the batch gives theta_hat_k, d_hat_k (and b_hat_k for the RBD).
The plant is taken to follow the same ZOH LPV step with theta_k = theta_hat_k + delta:

    x_{k+1} = a_k x_k + bd_k (b_k u_k + d_hat_k) + w_k,   a_k = exp(-theta_k dt),
    bd_k = (1 - a_k) / theta_k,  b_k = theta_k (reactor, Eq. 16) or b_hat_k (RBD, Eq. 26),
    delta_{k+1} = delta_k + v_k,   y_k = x_k + n_k,

and an extended Kalman filter on (x, delta) runs once per sample, after the plant has
applied u_{k-1} and y_k has been measured: recursive least squares on the ZOH model with
the state's sensitivity to theta as regressor, so the sensor noise enters on the level
(output error), not on a differenced derivative. w (model_std) stands for what the model
gets wrong besides theta (d_hat from the previous batch), n (meas_std, raised to what the
batch's own second differences show) for the sensor, v (theta_walk) for a slow drift; at
batch start delta = 0 with std theta_std0: the learner's model is the best guess there.

Bounded and checked like a model update. delta stays within max_rel of the model's mean
theta_hat, theta_hat + delta within the learner's [theta_min, theta_max], and the MPC
uses it only while the data show it (`correction`): significant, pinned down by the data,
larger than the dead band, with innovations as large as predicted, and never held at its
bound for a window (then more than theta is wrong: the learner's model is kept). Between
those checks the correction is 0 and the QP is the one of the learner's model. A change
of the correction reaches the QP when it exceeds apply_tol: each one changes the QP's
Hessian (an OSQP refactorisation, docs/LEARNING.md).
"""
from __future__ import annotations

import math

import numpy as np


# delta counts as identified once its posterior std is below this fraction of the prior's
IDENTIFIED = 0.5


class ThetaFilter:
    """EKF on (x, delta) for one batch; `step` returns the current delta."""

    def __init__(self, cfg):
        a = cfg.mpc.adaptation
        self.dt = float(cfg.plant.dt)
        self.r = float(a.meas_std) ** 2
        self.q_x = float(a.model_std) ** 2
        self.q_d = float(a.theta_walk) ** 2
        self.p_d0 = float(a.theta_std0) ** 2
        self.theta_min = float(cfg.learner.theta_min)
        self.theta_max = float(cfg.learner.theta_max)
        self.opts = a  # the apply rule's thresholds, read as the section holds them
        self.nis_gain = 1.0 / a.window
        self.reset(None, None, None)

    def reset(self, theta_hat, d_hat, b_hat) -> None:
        """A new batch on the learner's trajectories (b_hat None: the reactor's b = theta)."""
        self.theta_hat, self.d_hat, self.b_hat = theta_hat, d_hat, b_hat
        if theta_hat is not None:
            ref = float(np.mean(theta_hat))
            self.delta_lo, self.delta_hi = -self.opts.max_rel * ref, self.opts.max_rel * ref
            self.dead = self.opts.dead_rel * ref
        self.delta = 0.0
        self.x = None  # no state yet: the first measurement sets it
        # covariance of (x, delta), scalars: numpy on 2x2 costs more than the rest
        self.p00, self.p01, self.p11 = 0.0, 0.0, self.p_d0
        self.k = -1
        self.updates = 0
        self.y_prev = []  # the last two measurements, for the noise estimate
        self.dd = []  # second differences of this batch's measurements
        self.nis = 1.0  # running mean of innovation^2 / its predicted variance
        self.saturated = False  # the correction was held at its bound in this batch
        self.at_bound = 0  # samples in a row at the bound
        self.shown = 0  # samples in a row the data have shown the correction
        self.r_k = self.r

    def theta(self, k: int) -> float:
        return min(max(float(self.theta_hat[k]) + self.delta, self.theta_min), self.theta_max)

    def step(self, k: int, y_k: float, u_last: float) -> float:
        """Measurement y_k after the plant held u_last over [t_{k-1}, t_k)."""
        if not math.isfinite(y_k):
            self.x, self.y_prev = None, []  # no state to go on from; delta is kept
            return self.delta
        if self.x is None or k != self.k + 1:
            # start, or a gap (samples this controller missed): the state restarts there
            self.x, self.k, self.y_prev = y_k, k, [y_k]
            self.p00, self.p01 = self.r_k, 0.0
            return self.delta
        self._noise(y_k)
        j, dt = k - 1, self.dt
        th = self.theta(j)
        a = math.exp(-th * dt)
        small = th * dt < 1e-8
        bd = dt if small else -math.expm1(-th * dt) / th
        dbd = -0.5 * dt * dt if small else (dt * a - bd) / th  # d bd / d theta
        d = float(self.d_hat[j])
        if self.b_hat is None:  # reactor: x+ = a x + (1 - a) u + bd d, 1 - a = theta bd
            x_pred = a * self.x + (1.0 - a) * u_last + bd * d
            sens = -dt * a * (self.x - u_last) + dbd * d
        else:
            bu = float(self.b_hat[j]) * u_last
            x_pred = a * self.x + bd * (bu + d)
            sens = -dt * a * self.x + dbd * (bu + d)
        # predict: F = [[a, sens], [0, 1]], P = F P F' + diag(q_x, q_d)
        p00 = a * a * self.p00 + 2.0 * a * sens * self.p01 + sens * sens * self.p11 + self.q_x
        p01 = a * self.p01 + sens * self.p11
        p11 = self.p11 + self.q_d
        # update with y_k = x_k + n_k
        s = p00 + self.r_k
        g0, g1 = p00 / s, p01 / s
        innov = y_k - x_pred
        self.nis += self.nis_gain * (innov * innov / s - self.nis)
        self.x = x_pred + g0 * innov
        self.delta = min(max(self.delta + g1 * innov, self.delta_lo), self.delta_hi)
        self.p00, self.p01, self.p11 = p00 - g0 * p00, p01 - g0 * p01, p11 - g1 * p01
        # held at its bound for as long as the nis window, not touched in a transient
        at_bound = not self.delta_lo < self.delta < self.delta_hi
        self.at_bound = self.at_bound + 1 if at_bound else 0
        self.saturated |= self.at_bound >= self.opts.window
        self.k = k
        self.updates += 1
        self.shown = self.shown + 1 if self._shown() else 0
        return self.delta

    def _noise(self, y_k: float) -> None:
        """Sensor variance: meas_std^2, or more if the batch's own data say so (robust
        std from second differences, as Method 2 does), so the test in correction() does
        not trust a noisier sensor than the config states."""
        yp = self.y_prev
        if len(yp) == 2:
            self.dd.append(y_k - 2.0 * yp[1] + yp[0])
            if len(self.dd) >= 10 and len(self.dd) % 10 == 0:
                dd = np.asarray(self.dd)
                mad = float(np.median(np.abs(dd - np.median(dd))))
                self.r_k = max(self.r, (1.4826 * mad) ** 2 / 6.0)
        self.y_prev = [yp[-1], y_k] if yp else [y_k]

    def correction(self) -> float:
        """delta once the data have shown it for `persist` samples in a row, else 0.

        Shown at a sample: beyond z_apply posterior std and the dead band, pinned down by
        the data (posterior std below IDENTIFIED of the prior's), with the model explaining
        the data (nis below nis_max) after a window of this batch's samples (the noise
        estimate), and delta never held at its bound in this batch (then more than theta
        is wrong: the model is kept). Once passed on, it follows delta while shown."""
        return self.delta if self.shown >= self.opts.persist else 0.0

    def _shown(self) -> bool:
        if self.saturated or self.nis > self.opts.nis_max or len(self.dd) < self.opts.window:
            return False
        if self.p11 > IDENTIFIED ** 2 * self.p_d0:
            return False
        return abs(self.delta) > max(self.opts.z_apply * math.sqrt(max(self.p11, 0.0)), self.dead)

    def trajectory(self, delta: float) -> np.ndarray:
        """theta_hat + delta over the batch, inside the learner's bounds."""
        return np.clip(np.asarray(self.theta_hat, float) + delta,
                       self.theta_min, self.theta_max)
