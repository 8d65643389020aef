"""One sample of a plant's ODE with its input held (zero-order hold), as every case's
simulator steps."""
from __future__ import annotations

import numpy as np

from ..lapack_radau import RadauFailed, radau_zoh


def zoh_step(rhs, jac, x0, dt: float, args: tuple, *, method: str, rtol: float,
             atol: float, where: str, stages=None) -> np.ndarray:
    """The state after dt from x0 with rhs(t, x, *args) (jacobian jac); RuntimeError
    naming `where` (e.g. 'batch 3 sample 17') if the integrator fails. Radau is
    radau_zoh: solve_ivp's Radau to the bit, without its Python around the numbers;
    stages(ts, X) -> (3, n), if given, is rhs at the rows of ts and X in one call."""
    if method == 'Radau':
        try:
            return radau_zoh(lambda t, x: np.asarray(rhs(t, x, *args), dtype=float),
                             lambda t, x: jac(t, x, *args), x0, dt, rtol, atol, stages)
        except RadauFailed as exc:
            raise RuntimeError(f'reactor integration failed at {where}: {exc}') from None
    from scipy.integrate import solve_ivp  # only here: scipy.integrate is slow to import
    sol = solve_ivp(rhs, (0.0, dt), x0, method=method, jac=jac, args=args, rtol=rtol,
                    atol=atol)
    if not sol.success:
        raise RuntimeError(f'reactor integration failed at {where}: {sol.message}')
    return sol.y[:, -1]
