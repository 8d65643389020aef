"""One zero-order-hold sample of scipy's Radau (5th order, dense Jacobian), without solve_ivp.

`solve_ivp(fun, (0, dt), y0, method='Radau', jac=jac, rtol=rtol, atol=atol).y[:, -1]` and
`radau_zoh(fun, jac, y0, dt, rtol, atol)` give the same state, bit for bit: this is scipy
1.17's Radau step by step (initial step, simplified Newton on the collocation system, error
estimate, step-size control, Jacobian reuse), with the same numpy / BLAS / LAPACK calls on
arrays of the same shapes; scalar arithmetic is on Python floats (IEEE, the same results).
What it leaves out is the Python around those numbers: solve_ivp's set-up and result, the
solver object, three layers of wrapped right-hand sides, the dense output object, and
scipy.linalg's lu_factor / lu_solve wrappers around getrf / getrs. For a plant of a few
states, integrated sample by sample, that Python was most of a campaign's time.
tests/test_lapack_radau.py holds it to solve_ivp (a newer scipy's Radau included).
"""
from __future__ import annotations

import math

import numpy as np
from scipy.linalg import get_lapack_funcs

# scipy.integrate._ivp.radau's constants, as it computes them
_S6 = 6 ** 0.5
C = np.array([(4 - _S6) / 10, (4 + _S6) / 10, 1])
E = np.array([-13 - 7 * _S6, -13 + 7 * _S6, -1]) / 3
MU_REAL = 3 + 3 ** (2 / 3) - 3 ** (1 / 3)
MU_COMPLEX = (3 + 0.5 * (3 ** (1 / 3) - 3 ** (2 / 3))
              - 0.5j * (3 ** (5 / 6) + 3 ** (7 / 6)))
T = np.array([
    [0.09443876248897524, -0.14125529502095421, 0.03002919410514742],
    [0.25021312296533332, 0.20412935229379994, -0.38294211275726192],
    [1, 1, 0]])
TI = np.array([
    [4.17871859155190428, 0.32768282076106237, 0.52337644549944951],
    [-4.17871859155190428, -0.32768282076106237, 0.47662355450055044],
    [0.50287263494578682, -2.57192694985560522, 0.59603920482822492]])
TI_REAL = TI[0]
TI_COMPLEX = TI[1] + 1j * TI[2]
P = np.array([
    [13/3 + 7*_S6/3, -23/3 - 22*_S6/3, 10/3 + 5 * _S6],
    [13/3 - 7*_S6/3, -23/3 + 22*_S6/3, 10/3 - 5 * _S6],
    [1/3, -8/3, 10/3]])
NEWTON_MAXITER = 6
MIN_FACTOR = 0.2
MAX_FACTOR = 10
EPS = np.finfo(float).eps

_all = np.logical_and.reduce  # ndarray.all without its Python wrapper
_IDENTITY = {}  # n -> np.identity(n), read only
_real = np.zeros((1, 1))
_getrf_r, _getrs_r = get_lapack_funcs(('getrf', 'getrs'), (_real,))
_getrf_c, _getrs_c = get_lapack_funcs(('getrf', 'getrs'), (_real.astype(complex),))


def _lu(A):
    factors, piv, info = (_getrf_c if A.dtype.kind == 'c' else _getrf_r)(A, overwrite_a=True)
    if info < 0:
        raise ValueError(f'illegal value in argument {-info} of getrf')
    return factors, piv


def _solve_lu(LU, b):
    factors, piv = LU
    getrs = _getrs_c if factors.dtype.kind == 'c' or b.dtype.kind == 'c' else _getrs_r
    x, info = getrs(factors, piv, b, overwrite_b=True)
    if info != 0:
        raise ValueError(f'illegal value in argument {-info} of getrs')
    return x


def _norm(x):
    """scipy's RMS norm: np.linalg.norm of the flattened array (one ddot, a correctly
    rounded sqrt) / sqrt(size)."""
    flat = x.ravel()
    return math.sqrt(flat.dot(flat)) / x.size ** 0.5


def _predict_factor(h_abs, h_abs_old, error_norm, error_norm_old):
    if error_norm_old is None or h_abs_old is None or error_norm == 0:
        multiplier = 1
    else:
        multiplier = h_abs / h_abs_old * (error_norm_old / error_norm) ** 0.25
    if error_norm == 0:  # numpy's 0.0 ** -0.25, without its errstate
        return math.inf
    return min(1, multiplier) * error_norm ** -0.25


class RadauFailed(RuntimeError):
    """The step size fell below the spacing of floats at t (scipy's TOO_SMALL_STEP)."""


def _collocation(fun, stages, t, y, h, Z0, scale, tol, LU_real, LU_complex):
    n = y.shape[0]
    M_real = MU_REAL / h
    M_complex = MU_COMPLEX / h
    W = TI.dot(Z0)
    Z = Z0
    F = np.empty((3, n))
    ts = t + h * C  # t + ch[i] as scipy adds them, once
    root_size = (3 * n) ** 0.5
    lu_r, piv_r = LU_real
    lu_c, piv_c = LU_complex
    dW_norm_old = None
    dW = np.empty_like(W)
    converged = False
    rate = None
    for k in range(NEWTON_MAXITER):
        if stages is None:
            for i in range(3):
                F[i] = fun(ts[i], y + Z[i])
        else:  # row i of ts and y + Z: the same numbers as fun's arguments
            F = stages(ts, y + Z)
        if not _all(np.isfinite(F), axis=None):
            break
        f_real = F.T.dot(TI_REAL) - M_real * W[0]
        f_complex = F.T.dot(TI_COMPLEX) - M_complex * (W[1] + 1j * W[2])
        dW_real, info_r = _getrs_r(lu_r, piv_r, f_real, overwrite_b=True)
        dW_complex, info_c = _getrs_c(lu_c, piv_c, f_complex, overwrite_b=True)
        if info_r != 0 or info_c != 0:
            raise ValueError('illegal value in an argument of getrs')
        dW[0] = dW_real
        dW[1] = dW_complex.real
        dW[2] = dW_complex.imag
        scaled = (dW / scale).ravel()
        dW_norm = math.sqrt(scaled.dot(scaled)) / root_size  # _norm, inlined
        if dW_norm_old is not None:
            rate = dW_norm / dW_norm_old
        if (rate is not None and (rate >= 1 or
                rate ** (NEWTON_MAXITER - k) / (1 - rate) * dW_norm > tol)):
            break
        W += dW
        Z = T.dot(W)
        if (dW_norm == 0 or
                rate is not None and rate / (1 - rate) * dW_norm < tol):
            converged = True
            break
        dW_norm_old = dW_norm
    return converged, k + 1, Z, rate


def _initial_step(fun, t0, y0, t_bound, f0, rtol, atol):
    """scipy's select_initial_step for order 3, direction +1, no max_step."""
    interval_length = abs(t_bound - t0)
    if interval_length == 0.0:
        return 0.0
    scale = atol + np.abs(y0) * rtol
    d0 = _norm(y0 / scale)
    d1 = _norm(f0 / scale)
    if d0 < 1e-5 or d1 < 1e-5:
        h0 = 1e-6
    else:
        h0 = 0.01 * d0 / d1
    h0 = min(h0, interval_length)
    y1 = y0 + h0 * 1 * f0
    f1 = fun(t0 + h0 * 1, y1)
    d2 = _norm((f1 - f0) / scale) / h0
    if d1 <= 1e-15 and d2 <= 1e-15:
        h1 = max(1e-6, h0 * 1e-3)
    else:
        h1 = (0.01 / max(d1, d2)) ** (1 / (3 + 1))
    return min(100 * h0, h1, interval_length, np.inf)


def radau_zoh(fun, jac, y0, dt: float, rtol: float, atol: float,
              stages=None) -> np.ndarray:
    """The state at t = dt from y0 at 0 of dy/dt = fun(t, y) (an ndarray of floats), with
    jac(t, y) its Jacobian; RadauFailed if the step size collapses. stages(ts, Y), if
    given, returns the (3, n) array of fun(ts[i], Y[i]) in one call."""
    t = 0.0
    t_bound = float(dt)
    if not t_bound >= 0.0:  # forwards only: a sample's dt
        raise ValueError(f'dt must be >= 0, got {dt!r}')
    y = np.asarray(y0).astype(float, copy=False)
    if y.ndim != 1:
        raise ValueError('`y0` must be 1-dimensional.')
    if not _all(np.isfinite(y)):
        raise ValueError('All components of the initial state `y0` must be finite.')
    if rtol < 100 * EPS:
        rtol = max(rtol, 100 * EPS)
    if not isinstance(atol, float):  # a float adds as numpy's 0-d array does
        atol = np.asarray(atol)
    if np.any(atol < 0):
        raise ValueError('`atol` must be positive.')
    n = y.size
    if n == 0 or t == t_bound:
        return y
    if stages is not None:  # one row: the same numbers as fun, in fewer calls
        fun = lambda t, x: stages(None, x[None])[0]  # noqa: E731
    f = fun(t, y)
    # the solver's state between steps: the proposed step, the last one, its error
    next_h = _initial_step(fun, t, y, t_bound, f, rtol, atol)
    last_h = last_error = None
    newton_tol = max(10 * EPS / rtol, min(0.03, rtol ** 0.5))
    J = np.asarray(jac(t, y), dtype=float)
    if J.shape != (n, n):
        raise ValueError(f'`jac` is expected to have shape {(n, n)}, but has {J.shape}.')
    I = _IDENTITY.get(n)
    if I is None:
        I = _IDENTITY[n] = np.identity(n)
    current_jac = True
    LU_real = LU_complex = None
    Q = y_old = t_old = dense_h = None  # the dense output of the last step
    while True:
        min_step = 10 * abs(math.nextafter(t, math.inf) - t)
        if next_h < min_step:
            h_abs = min_step
            h_abs_old = error_norm_old = None
        else:
            h_abs, h_abs_old, error_norm_old = next_h, last_h, last_error
        rejected = False
        while True:
            if h_abs < min_step:
                raise RadauFailed('Required step size is less than spacing between numbers.')
            h = h_abs
            t_new = t + h
            if t_new - t_bound > 0:
                t_new = t_bound
            h = t_new - t
            h_abs = abs(h)
            if Q is None:
                Z0 = np.zeros((3, n))
            else:
                x = (t + h * C - t_old) / dense_h
                x2 = x * x  # the running product of the dense output's powers
                yd = np.dot(Q, np.array([x, x2, x2 * x]))
                yd += y_old[:, None]
                Z0 = yd.T - y
            abs_y = np.abs(y)
            scale = atol + abs_y * rtol
            converged = False
            while not converged:
                if LU_real is None or LU_complex is None:
                    LU_real = _lu(MU_REAL / h * I - J)
                    LU_complex = _lu(MU_COMPLEX / h * I - J)
                converged, n_iter, Z, rate = _collocation(fun, stages, t, y, h, Z0, scale,
                                                          newton_tol, LU_real, LU_complex)
                if not converged:
                    if current_jac:
                        break
                    J = np.asarray(jac(t, y), dtype=float)
                    current_jac = True
                    LU_real = LU_complex = None
            if not converged:
                h_abs *= 0.5
                LU_real = LU_complex = None
                continue
            y_new = y + Z[-1]
            ZE = Z.T.dot(E) / h
            error = _solve_lu(LU_real, f + ZE)
            scale = atol + np.maximum(abs_y, np.abs(y_new)) * rtol
            error_norm = _norm(error / scale)
            safety = 0.9 * (2 * NEWTON_MAXITER + 1) / (2 * NEWTON_MAXITER + n_iter)
            if rejected and error_norm > 1:
                error = _solve_lu(LU_real, fun(t, y + error) + ZE)
                error_norm = _norm(error / scale)
            if error_norm > 1:
                factor = _predict_factor(h_abs, h_abs_old, error_norm, error_norm_old)
                h_abs *= max(MIN_FACTOR, safety * factor)
                LU_real = LU_complex = None
                rejected = True
            else:
                break
        if t_new - t_bound >= 0:
            return y_new
        recompute_jac = n_iter > 2 and rate > 1e-3
        factor = _predict_factor(h_abs, h_abs_old, error_norm, error_norm_old)
        factor = min(MAX_FACTOR, safety * factor)
        if not recompute_jac and factor < 1.2:
            factor = 1
        else:
            LU_real = LU_complex = None
        f_new = fun(t_new, y_new)
        if recompute_jac:
            J = np.asarray(jac(t_new, y_new), dtype=float)
            current_jac = True
        else:
            current_jac = False
        last_h, last_error = next_h, error_norm
        next_h = h_abs * factor
        Q = np.dot(Z.T, P)
        t_old, y_old, dense_h = t, y, t_new - t
        t, y, f = t_new, y_new, f_new

__all__ = ['radau_zoh', 'RadauFailed']
