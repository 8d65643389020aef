"""What every controller shares: the input constraints of Eq. 7, the feasible box of u_k,
the fallback input, and which QP status counts as solved.

Bounds: u in [u_min, u_max], the in-batch change delta u_k = u_k - u_{k-1} in
[du_min, du_max], and the batch-to-batch change Delta u_k = u^i_k - u^{i-1}_k in
[Du_min, Du_max]. For u_k alone these give one interval (the feasible box); an applied input
is always clipped into it, so the bounds hold exactly whatever a solver returned.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

# what counts as solved: OSQP's "solved", or "solved inaccurate" with a primal residual below
# mpc.inaccurate_tol (ADMM stopped at max_iter close to the solution)
SOLVED = 'solved'
SOLVED_INACCURATE = 'solved inaccurate'


def accept_status(status: str, prim_res: float, inaccurate_tol: float) -> bool:
    if status == SOLVED:
        return True
    return (status == SOLVED_INACCURATE and math.isfinite(prim_res)
            and prim_res <= inaccurate_tol)


@dataclass(frozen=True)
class InputBounds:
    u_min: float
    u_max: float
    du_min: float
    du_max: float
    Du_min: float
    Du_max: float

    @classmethod
    def from_config(cls, mpc_cfg) -> 'InputBounds':
        return cls(*(float(getattr(mpc_cfg, key)) for key in
                     ('u_min', 'u_max', 'du_min', 'du_max', 'Du_min', 'Du_max')))

    def box(self, u_last: float, u_prev: float) -> tuple[float, float]:
        """Interval of u_k allowed by the u, delta u and Delta u bounds, given the input
        applied over the last sample (u_last) and the previous batch's u_k (u_prev)."""
        lo = max(self.u_min, u_last + self.du_min, u_prev + self.Du_min)
        hi = min(self.u_max, u_last + self.du_max, u_prev + self.Du_max)
        return lo, hi

    def clip(self, candidate: float, u_last: float, u_prev: float) -> float:
        """candidate pushed into the feasible box. If the box is empty (only possible from a
        history that broke the bounds), the u and delta u bounds alone: they keep the
        plant's input rate safe, Delta u only shapes learning."""
        lo, hi = self.box(u_last, u_prev)
        if lo > hi:
            return self.clip_rate(candidate, u_last)
        return float(min(max(candidate, lo), hi))

    def clip_rate(self, candidate: float, u_last: float) -> float:
        """candidate within the u and delta u bounds only (no batch-to-batch memory, as
        for an open-loop feed-forward). Should u_last lie so far outside [u_min, u_max]
        that no allowed step gets back in, the u bounds win: they are the plant's limits."""
        lo = max(self.u_min, u_last + self.du_min)
        hi = min(self.u_max, u_last + self.du_max)
        return float(min(max(min(max(candidate, lo), hi), self.u_min), self.u_max))

    def fallback(self, u_last: float, u_prev: float) -> float:
        """The input when no QP solution is usable: the previous batch's input, pushed into
        the feasible box around the last input."""
        return self.clip(u_prev, u_last, u_prev)
