"""Phase equilibrium of the RBD plant: NRTL liquid activity, DIPPR-101 vapour pressures,
vectorised bubble points. Constants from data/rbd_thermo.json (scripts/rbd_fit_nrtl.py).

All functions work on arrays of stages at once: x is (..., NC) mole fractions, T (...,) K.
Vapour is ideal at P = 1 atm (modified Raoult: y_j P = x_j gamma_j Psat_j).
"""
from __future__ import annotations

import json
from functools import lru_cache
from pathlib import Path

import numpy as np

DATA = Path(__file__).resolve().parent / 'data' / 'rbd_thermo.json'
R_GAS = 8.314462618  # kJ/(kmol K)
P_ATM = 101325.0
T_MAX = 800.0  # K, bubble points are capped here (a liquid without volatile species)


@lru_cache(maxsize=1)
def load() -> dict:
    doc = json.loads(DATA.read_text())
    species = doc['species']
    vol = [species.index(s) for s in doc['volatile']]
    C = np.zeros((len(species), 5))
    C[:, 4] = 1.0
    for name, c in doc['psat_dippr101'].items():
        C[species.index(name)] = c
    return {'species': species, 'volatile': np.array(vol), 'psat': C,
            'is_volatile': np.isin(np.arange(len(species)), vol),
            'alpha': float(doc['nrtl']['alpha']),
            'a': np.array(doc['nrtl']['a']), 'b': np.array(doc['nrtl']['b_K'])}


class Thermo:
    """NRTL + vapour pressure for the species subset `idx` (default: all 8)."""

    def __init__(self, idx=None, pressure: float = P_ATM):
        d = load()
        self.species = d['species']
        n = len(self.species)
        idx = np.arange(n) if idx is None else np.asarray(idx)
        self.idx = idx
        self.a = d['a'][np.ix_(idx, idx)]
        self.b = d['b'][np.ix_(idx, idx)]
        self.alpha = d['alpha']
        self.C = d['psat'][idx]
        self.volatile = d['is_volatile'][idx]  # non-volatile species: Psat = 0
        self.P = float(pressure)
        # constants of the correlations, hoisted out of the Newton's inner calls
        C = self.C
        self._c0, self._c1, self._c2, self._c3, self._c4 = (C[:, i].copy() for i in range(5))
        self._neg_c1 = -C[:, 1]
        self._c3c4 = C[:, 3] * C[:, 4]
        self._c4m1 = C[:, 4] - 1.0
        self._neg_alpha = -self.alpha
        self._all_volatile = bool(np.all(self.volatile))

    def ln_psat(self, T):
        """ln Psat [Pa], (..., nc); non-volatile species get -inf-like -700."""
        return self._ln_psat(np.asarray(T, dtype=float)[..., None])

    def _ln_psat(self, T):
        # T (..., 1)
        lnp = self._c0 + self._c1 / T + self._c2 * np.log(T) + self._c3 * T ** self._c4
        return lnp if self._all_volatile else np.where(self.volatile, lnp, -700.0)

    def dln_psat_dT(self, T):
        return self._dln_psat_dT(np.asarray(T, dtype=float)[..., None])

    def _dln_psat_dT(self, T):
        d = self._neg_c1 / T ** 2 + self._c2 / T + self._c3c4 * T ** self._c4m1
        return d if self._all_volatile else np.where(self.volatile, d, 0.0)

    def latent_heat(self, T):
        """Heat of vaporisation [kJ/kmol] from Clausius-Clapeyron on the Psat correlation
        (ideal vapour, liquid volume neglected): lambda = R T^2 dlnPsat/dT."""
        T = np.asarray(T, dtype=float)
        return R_GAS * T[..., None] ** 2 * self.dln_psat_dT(T)

    def ln_gamma(self, x, T):
        """NRTL ln gamma, x (..., nc), T (...,)."""
        return self._ln_gamma(np.asarray(x, dtype=float),
                              np.asarray(T, dtype=float)[..., None, None])

    def _ln_gamma(self, x, T):
        # x (..., nc) float, T (..., 1, 1)
        tau = self.a + self.b / T  # (..., nc, nc), tau[i, j]
        G = np.exp(self._neg_alpha * tau)
        xG = np.einsum('...i,...ij->...j', x, G)  # sum_k x_k G_kj
        xtG = np.einsum('...i,...ij->...j', x, tau * G)  # sum_k x_k tau_kj G_kj
        eps = xtG / xG
        term = G / xG[..., None, :] * (tau - eps[..., None, :])  # (..., i, j)
        return eps + np.einsum('...j,...ij->...i', x, term)

    def k_values(self, x, T):
        return np.exp(self.ln_gamma(x, T) + self.ln_psat(T)) / self.P

    def bubble_point(self, x, T0, tol=1e-10, max_iter=30):
        """T with sum_j x_j K_j(x, T) = 1 for every row of x, Newton from T0 (warm start).

        Returns (T, y). The Newton slope neglects d ln gamma/dT (small next to
        d ln Psat/dT), so convergence is fast but not exactly quadratic."""
        x = np.asarray(x, dtype=float)
        T = np.empty(x.shape[:-1])
        T[...] = T0
        P = self.P
        for _ in range(max_iter):
            Tc = T[..., None]
            lg = self._ln_gamma(x, Tc[..., None])
            lp = self._ln_psat(Tc)
            w = x * np.exp(lg + lp) / P
            # np.add.reduce: what ndarray.sum calls, without its Python layer
            s = np.maximum(np.add.reduce(w, axis=-1), 1e-300)  # no volatile: T runs to T_MAX
            f = np.log(s)
            slope = np.maximum(np.add.reduce(w * self._dln_psat_dT(Tc), axis=-1) / s, 1e-3)
            # maximum/minimum: the values of np.clip without its Python wrapper
            step = np.minimum(np.maximum(f / slope, -25.0), 25.0)
            T = np.minimum(np.maximum(T - step, 250.0), T_MAX)
            if ((np.abs(step) < tol) | (T >= T_MAX)).all():
                break
        Tc = T[..., None]
        w = x * np.exp(self._ln_gamma(x, Tc[..., None]) + self._ln_psat(Tc)) / P
        if not self._all_volatile:
            w = np.where(self.volatile, w, 0.0)
        y = w / np.maximum(w.sum(axis=-1, keepdims=True), 1e-300)
        return T, y
