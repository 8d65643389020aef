"""Records that cross module (and process) boundaries: model, measurement, control, batch."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class LpvModel:
    """theta_hat / d_hat trajectories the MPC uses during one batch.

    The model is dx/dt = -theta_hat (x - u) + d_hat (the reactor, Eq. 16) when b_hat is
    None, and dx/dt = -theta_hat x + b_hat u + d_hat (the RBD, Eq. 26, b_hat = alpha_Q)
    when an input-gain trajectory b_hat is given."""

    batch: int
    theta_hat: np.ndarray  # (K,) one value per sample interval
    d_hat: np.ndarray  # (K,)
    theta_known: bool = False  # theta_hat taken from plant truth (Method 1 as in the paper)
    u_ff: np.ndarray | None = None  # (K,) feed-forward input, ILC only
    b_hat: np.ndarray | None = None  # (K,) input gain; None: b = theta (reactor form)

    def __post_init__(self):
        self.theta_hat = np.asarray(self.theta_hat, dtype=float).reshape(-1)
        self.d_hat = np.asarray(self.d_hat, dtype=float).reshape(-1)
        if self.u_ff is not None:
            self.u_ff = np.asarray(self.u_ff, dtype=float).reshape(-1)
        if self.b_hat is not None:
            self.b_hat = np.asarray(self.b_hat, dtype=float).reshape(-1)

    def copy(self, **changes) -> 'LpvModel':
        fields = dict(batch=self.batch, theta_hat=self.theta_hat.copy(),
                      d_hat=self.d_hat.copy(), theta_known=self.theta_known,
                      u_ff=None if self.u_ff is None else self.u_ff.copy(),
                      b_hat=None if self.b_hat is None else self.b_hat.copy())
        fields.update(changes)
        return LpvModel(**fields)


@dataclass
class Measurement:
    batch: int
    k: int
    t: float  # minutes from batch start
    y: np.ndarray  # measured outputs (reactor: [T])
    x: np.ndarray  # measured states (reactor: [T, CA])


@dataclass
class ControlResult:
    u: np.ndarray  # input held over [t_k, t_k+1)
    status: str  # OSQP status, or "fallback:<reason>"
    solve_us: float  # OSQP update + solve wall time
    fallback: bool = False


@dataclass
class BatchData:
    """One finished batch as the learner sees it (measured data only, no plant truth)."""

    batch: int
    dt: float
    t: np.ndarray  # (K+1,)
    y: np.ndarray  # (K+1, ny)
    x: np.ndarray  # (K+1, nx)
    u: np.ndarray  # (K, nu)
    reference: np.ndarray  # (K+1, ny)

    @property
    def n_samples(self) -> int:
        return int(self.u.shape[0])

    def error(self) -> np.ndarray:
        """e = r - y over the batch, (K+1, ny)."""
        return self.reference - self.y

    def error_norm(self) -> float:
        return float(np.linalg.norm(self.error()))
