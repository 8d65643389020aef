"""One sample of a plant's ODE with its input held (zero-order hold), as every case's
simulator steps."""
from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp


def zoh_step(rhs, jac, x0, dt: float, args: tuple, *, method: str, rtol: float,
             atol: float, where: str) -> np.ndarray:
    """The state after dt from x0 with rhs(t, x, *args) (jacobian jac); RuntimeError
    naming `where` (e.g. 'batch 3 sample 17') if the integrator fails."""
    sol = solve_ivp(rhs, (0.0, dt), x0, method=method, jac=jac, args=args, rtol=rtol,
                    atol=atol)
    if not sol.success:
        raise RuntimeError(f'reactor integration failed at {where}: {sol.message}')
    return sol.y[:, -1]
