"""scipy's Radau with its LU factorisations and solves called straight on LAPACK.

Radau factorises and solves small dense systems (2x2 for the reactor) tens of times per
sample; scipy.linalg's lu_factor / lu_solve spend most of that in argument checks and
batch dispatch around the same getrf / getrs calls. Calling those directly gives the
same numbers, bit for bit, in a third of the plant's time.
"""
from __future__ import annotations

import numpy as np
from scipy.integrate import Radau
from scipy.linalg import get_lapack_funcs


class LapackRadau(Radau):
    """Radau (dense Jacobian) whose lu / solve_lu are LAPACK getrf / getrs."""

    def __init__(self, fun, t0, y0, t_bound, **options):
        super().__init__(fun, t0, y0, t_bound, **options)
        if not isinstance(self.J, np.ndarray):  # a sparse Jacobian keeps splu
            return
        real = np.zeros((1, 1))
        getrf_r, getrs_r = get_lapack_funcs(('getrf', 'getrs'), (real,))
        getrf_c, getrs_c = get_lapack_funcs(('getrf', 'getrs'), (real.astype(complex),))

        def lu(A):
            self.nlu += 1
            factors, piv, info = (getrf_c if A.dtype.kind == 'c' else getrf_r)(
                A, overwrite_a=True)
            if info < 0:
                raise ValueError(f'illegal value in argument {-info} of getrf')
            return factors, piv

        def solve_lu(LU, b):
            factors, piv = LU
            getrs = getrs_c if factors.dtype.kind == 'c' or b.dtype.kind == 'c' else getrs_r
            x, info = getrs(factors, piv, b, overwrite_b=True)
            if info != 0:
                raise ValueError(f'illegal value in argument {-info} of getrs')
            return x

        self.lu, self.solve_lu = lu, solve_lu


__all__ = ['LapackRadau']
