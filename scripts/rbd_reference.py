#!/usr/bin/env python3
"""Offline dynamic optimisation of the RBD batch on the rigorous model ->
src/mlmpc_core/mlmpc_core/cases/rbd/data/rbd_reference.npz (the reference profiles of Fig. 19-20).

Decision variables: the reactor heat flow Q and the reflux L, piecewise constant on
N_INT equal intervals of the batch (nominal charge of rbd defaults, batch of
plant.batch_minutes of config/rbd_m1.yaml). Objective (all terms dimensionless):

    J = free acid ends at the end / n_acid0              (conversion: the acid number)
      + W_GLYCOL * glycol in the distillate / n_glycol0  (raw-material loss)
      + W_ENERGY * integral of Q dt / (n_acid0 * 1e5 kJ/kmol)
      + W_T * sum(max(0, T - T_MAX))^2                    (product quality limit)

T_MAX = 478 K: unsaturated polyester is cooked below about 205 degC to keep
discolouration and gelation low. The stored reference is the temperature trajectory of
the optimum (so it is reachable by the plant), the reflux profile is the optimal L, and
the optimal Q is stored for comparison. Search: Powell (derivative-free), then
L-BFGS-B with forward-difference gradients (step 2e-3 of the box) from Powell's point.

    source scripts/env.sh; python scripts/rbd_reference.py [--maxfev 300] [--lbfgs-iter 15]
"""
import argparse
import sys
import time
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import minimize

from mlmpc_core.cases.rbd.column import I_ND, I_NR, I_TR, RbdColumn
from mlmpc_core.config import load_config

REPO = Path(__file__).resolve().parents[1]

OUT = REPO / 'src' / 'mlmpc_core' / 'mlmpc_core' / 'cases' / 'rbd' / 'data' / 'rbd_reference.npz'
N_INT = 6
Q_MAX, L_MAX = 250.0, 0.006  # kW, kmol/s: the optimisation box (mpc bounds: model card)
W_GLYCOL, W_ENERGY, W_T, T_MAX = 2.0, 0.05, 1.0, 478.0


def simulate(col, cfg, Q, L, n_out=None):
    r = cfg.rbd
    t_end = cfg.plant.batch_minutes * 60.0
    edges = np.linspace(0.0, t_end, len(Q) + 1)
    Y = col.initial_state(r.n_acid0, r.n_glycol0, r.T0, r.tray_weir, r.drum0,
                          r.n_water0)
    ts, Ys = [0.0], [Y]
    for i in range(len(Q)):
        col.Q, col.L_set = float(Q[i]), float(L[i])
        t_eval = None
        if n_out is not None:
            t_eval = n_out[(n_out > edges[i]) & (n_out <= edges[i + 1])]
        sol = solve_ivp(col.rhs, (edges[i], edges[i + 1]), Y, method='BDF', vectorized=True,
                        rtol=1e-5, atol=1e-7, t_eval=t_eval)
        Y = sol.y[:, -1]
        if n_out is not None:
            ts.extend(sol.t)
            Ys.extend(sol.y.T)
    return Y, np.array(ts), np.array(Ys)


def objective_terms(cfg, Yend, Ts, Q):
    r = cfg.rbd
    nR = Yend[I_NR]
    acid = nR[0] + nR[1] + nR[2]
    glycol_lost = Yend[I_ND][2]
    t_end = cfg.plant.batch_minutes * 60.0
    energy = np.sum(Q) * t_end / len(Q)
    over = np.maximum(0.0, np.asarray(Ts) - T_MAX)
    return {'acid': acid / r.n_acid0, 'glycol': W_GLYCOL * glycol_lost / r.n_glycol0,
            'energy': W_ENERGY * energy / (r.n_acid0 * 1e5), 'T': W_T * float(over @ over)}


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument('--maxfev', type=int, default=300)
    ap.add_argument('--lbfgs-iter', type=int, default=15)
    args = ap.parse_args(argv)
    cfg = load_config(REPO / 'config' / 'rbd_m1.yaml')
    col = RbdColumn(cfg.rbd)
    t_end = cfg.plant.batch_minutes * 60.0
    check = np.linspace(0.0, t_end, 61)[1:]

    def unpack(z):
        z = np.clip(z, 0.0, 1.0)
        return z[:N_INT] * Q_MAX, z[N_INT:] * L_MAX

    def J(z):
        Q, L = unpack(z)
        Yend, _, Ys = simulate(col, cfg, Q, L, check)
        terms = objective_terms(cfg, Yend, Ys[1:, I_TR], Q)
        pen = 10.0 * float(np.sum(np.maximum(0, z - 1) ** 2 + np.maximum(0, -z) ** 2))
        value = sum(terms.values()) + pen
        return value if np.isfinite(value) else 1e6  # a run that boiled dry

    z0 = np.concatenate([np.full(N_INT, 150.0 / Q_MAX), np.full(N_INT, 0.002 / L_MAX)])
    t0 = time.time()
    print(f'start J = {J(z0):.5f}', flush=True)
    res = minimize(J, z0, method='Powell', bounds=[(0, 1)] * (2 * N_INT),
                   options={'maxfev': args.maxfev, 'xtol': 1e-3, 'ftol': 1e-5})
    print(f'Powell: J = {res.fun:.5f} after {res.nfev} simulations, {time.time() - t0:.0f} s',
          flush=True)
    nfev = res.nfev
    if args.lbfgs_iter > 0:
        res2 = minimize(J, np.clip(res.x, 0, 1), method='L-BFGS-B', bounds=[(0, 1)] * (2 * N_INT),
                        options={'maxiter': args.lbfgs_iter, 'eps': 2e-3})
        nfev += res2.nfev
        if res2.fun < res.fun:
            res = res2
    Q, L = unpack(res.x)
    print(f'optimum J = {res.fun:.5f} after {nfev} simulations, {time.time() - t0:.0f} s')
    dt_s = cfg.plant.dt * 60.0
    t_s = np.arange(0.0, t_end + 0.5 * dt_s, dt_s)
    Yend, ts, Ys = simulate(col, cfg, Q, L, t_s[1:])
    terms = objective_terms(cfg, Yend, Ys[1:, I_TR], Q)
    print('terms', {k: round(v, 5) for k, v in terms.items()})
    edges = np.linspace(0.0, t_end, N_INT + 1)
    idx = np.minimum(np.searchsorted(edges, t_s[:-1] + 0.5 * dt_s) - 1, N_INT - 1)
    np.savez(OUT, t_s=t_s, T=Ys[:, I_TR], water=Ys[:, I_NR][:, 7], Q=Q[idx], reflux=L[idx],
             Q_intervals=Q, reflux_intervals=L, objective=np.array(res.fun),
             objective_terms=np.array([terms[k] for k in ('acid', 'glycol', 'energy', 'T')]))
    print(f'Q  [kW]     {np.round(Q, 1)}\nL  [kmol/s] {np.round(L, 5)}\nwrote {OUT}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
