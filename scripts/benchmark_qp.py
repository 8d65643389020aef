#!/usr/bin/env python3
"""Benchmark of the ML-MPC QP: OSQP update + solve per sample vs a fresh setup per sample.

Runs closed-loop batches of MlMpc on the reactor (batch 1 with the paper's initial model
theta_hat = 3, d_hat = 0; later batches with the true theta and reaction heat of the previous
batch) and, at every sample of the same run, also builds a new osqp.OSQP for the identical QP
(setup + solve). Prints median / p99 of both and their ratio.

    .venv/bin/python scripts/benchmark_qp.py [--batches 2] [--set key=value ...]
"""
import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'src' / 'mlmpc_core'))

import numpy as np  # noqa: E402
import osqp  # noqa: E402
import scipy.sparse as sp  # noqa: E402

from mlmpc_core.config import load_config, n_samples  # noqa: E402
from mlmpc_core.data import LpvModel  # noqa: E402
from mlmpc_core.mpc import MlMpc  # noqa: E402
from mlmpc_core.plants import make_plant  # noqa: E402


def fresh_solve_us(mpc: MlMpc, qp: dict):
    """Wall time of new OSQP + setup + solve of the same QP, and its first input."""
    P = sp.csc_matrix((qp['H'][mpc._P_rows, mpc._P_cols], mpc._P_rows, mpc._P_indptr),
                      shape=(mpc.N, mpc.N))
    Ax = mpc._ax_values(qp['G']) if mpc.has_state_rows else mpc._A_data
    A = sp.csc_matrix((Ax, mpc._A_indices, mpc._A_indptr), shape=(mpc.n_rows, mpc.N))
    t0 = time.perf_counter_ns()
    prob = osqp.OSQP()
    prob.setup(P, qp['g'], A, qp['lo'], qp['hi'], **mpc.osqp_settings)
    res = prob.solve(raise_error=False)
    return (time.perf_counter_ns() - t0) / 1e3, float(res.x[0]), res.info.status


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--batches', type=int, default=2)
    ap.add_argument('--set', action='append', default=[], metavar='key=value')
    ap.add_argument('--time-varying', action='store_true',
                    help='theta_hat varying +-20%% along the batch (as Method 3 produces): '
                         'P changes every sample, so OSQP refactorises every sample')
    args = ap.parse_args()
    cfg = load_config(None, args.set)
    K = n_samples(cfg)
    plant = make_plant(cfg)
    mpc = MlMpc(cfg)
    model = LpvModel(1, np.full(K, cfg['learner']['theta_hat0']),
                     np.full(K, cfg['learner']['d_hat0']))
    upd, fresh, du_max, fallbacks = [], [], 0.0, 0
    for batch in range(1, args.batches + 1):
        mpc.start_batch(model)
        m = plant.start_batch(batch)
        for k in range(K):
            u_last = mpc.u_applied[k - 1] if k else mpc.u_init
            qp = mpc.qp_data(k, float(m.y[0]), u_last)
            t_fresh, u_fresh, _ = fresh_solve_us(mpc, qp)
            res = mpc.compute(k, m.y)
            upd.append(res.solve_us)
            fresh.append(t_fresh)
            if not res.fallback:
                du_max = max(du_max, abs(mpc.last_plan[0] - u_fresh))
            m = plant.step(res.u)
        fallbacks += mpc.stats()['fallback_count']
        mpc.end_batch()
        truth = plant.truth(batch)
        theta_hat = np.full(K, truth['theta'])
        if args.time_varying:
            theta_hat *= 1.0 + 0.2 * np.sin(2 * np.pi * np.arange(K) / 100.0)
        model = LpvModel(batch + 1, theta_hat, truth['d'])
    upd, fresh = np.array(upd), np.array(fresh)
    print(f'samples: {upd.size} ({args.batches} batches x {K}), horizon N = {mpc.N}, '
          f'time-varying theta_hat from batch 2: {args.time_varying}, '
          f'OSQP {osqp.__version__}, settings {mpc.osqp_settings}')
    print(f'update + solve (set up once): median {np.median(upd):8.1f} us   '
          f'p99 {np.percentile(upd, 99):8.1f} us')
    print(f'fresh setup + solve         : median {np.median(fresh):8.1f} us   '
          f'p99 {np.percentile(fresh, 99):8.1f} us')
    print(f'ratio fresh / update        : median {np.median(fresh) / np.median(upd):6.2f}     '
          f'p99 {np.percentile(fresh, 99) / np.percentile(upd, 99):6.2f}')
    print(f'max |u_k(update) - u_k(fresh)|: {du_max:.2e} degC, fallbacks: {fallbacks}')


if __name__ == '__main__':
    main()
