"""Benchmark of the ML-MPC controller per sample: MlMpc.compute with OSQP and with DAQP, and
the dense per-sample rebuild it replaced, all on the same QPs of one closed-loop run.

Closed-loop batches of MlMpc (OSQP) on the reactor: batch 1 with the paper's initial model
(theta_hat = 3, d_hat = 0), later batches with the true theta and reaction heat of the batch
before. At every sample, in an order that rotates with k (so each gets the caches the plant
integration left as often as the others):
  dense   the per-sample path before the batch tables: qp_data builds the dense QP, P values
          compared, OSQP through osqp.OSQP.update / solve (own solver, set up identically);
  osqp    MlMpc.compute (mpc.solver osqp), which drives the plant;
  daqp    MlMpc.compute with mpc.solver daqp, aligned to the inputs osqp applied.
`dense` and `osqp` hand OSQP the same numbers, so their inputs must be identical (checked).
With --fresh, also osqp.OSQP() + setup + solve of the same QP at every sample.

    mlmpc-benchmark-qp [--batches 3] [--time-varying] [--fresh] [--set k=v ...]
"""
import argparse
import sys
import time

import numpy as np
import osqp
import scipy.sparse as sp

from mlmpc_core.config import load_config
from mlmpc_core.controllers.mpc import MlMpc
from mlmpc_core.data import ControlResult, LpvModel
from mlmpc_core.plants import make_plant


def _matrices(mpc: MlMpc, qp: dict):
    Px = qp['H'][mpc._P_rows, mpc._P_cols]
    P = sp.csc_matrix((Px, mpc._P_rows, mpc._P_indptr), shape=(mpc.N, mpc.N))
    Ax = mpc._ax_values(qp['G']) if mpc.has_state_rows else mpc._A_data.copy()
    A = sp.csc_matrix((Ax, mpc._A_indices, mpc._A_indptr), shape=(mpc.n_rows, mpc.N))
    return P, A, Px, Ax


class DenseRebuild:
    """MlMpc.compute as it was before the per-batch tables, on its own OSQP instance."""

    def __init__(self, mpc: MlMpc):
        self.mpc = mpc
        self.solve_us = []

    def start_batch(self):
        mpc = self.mpc
        qp = mpc.qp_data(0, mpc.reference[0], mpc.u_init)
        P, A, self.last_Px, self.last_Ax = _matrices(mpc, qp)
        self.prob = osqp.OSQP()
        self.prob.setup(P, qp['g'], A, qp['lo'], qp['hi'], **mpc.osqp_settings)

    def compute(self, k, y_k, u_last) -> float:
        mpc = self.mpc
        arr = np.asarray(y_k, dtype=float).reshape(-1)
        x_k = float(arr[0])
        if not np.isfinite(x_k):
            raise ValueError('the benchmark has no measurement faults')
        qp = mpc.qp_data(k, x_k, u_last)
        kwargs = dict(q=qp['g'], l=qp['lo'], u=qp['hi'])
        Px = qp['H'][mpc._P_rows, mpc._P_cols]
        if not np.array_equal(Px, self.last_Px):
            kwargs['Px'] = self.last_Px = Px
        if mpc.has_state_rows:
            Ax = mpc._ax_values(qp['G'])
            if not np.array_equal(Ax, self.last_Ax):
                kwargs['Ax'] = self.last_Ax = Ax
        t0 = time.perf_counter_ns()
        self.prob.update(**kwargs)
        res = self.prob.solve(raise_error=False)
        self.solve_us.append((time.perf_counter_ns() - t0) / 1e3)
        info = res.info
        ok = info.status_val == osqp.SolverStatus.OSQP_SOLVED or (
            info.status_val == osqp.SolverStatus.OSQP_SOLVED_INACCURATE
            and np.isfinite(info.prim_res) and info.prim_res <= mpc.inaccurate_tol)
        up = float(mpc.u_prev_batch[k])
        cand = float(res.x[0]) if ok and np.all(np.isfinite(res.x)) else up
        u = mpc.bounds.clip(cand, u_last, up)
        ControlResult(u=np.array([u]), status=str(info.status), solve_us=0.0)
        return u


def fresh_solve_us(mpc: MlMpc, qp: dict) -> float:
    """Wall time of new OSQP + setup + solve of the same QP (matrices built outside)."""
    P, A, _, _ = _matrices(mpc, qp)
    t0 = time.perf_counter_ns()
    prob = osqp.OSQP()
    prob.setup(P, qp['g'], A, qp['lo'], qp['hi'], **mpc.osqp_settings)
    prob.solve(raise_error=False)
    return (time.perf_counter_ns() - t0) / 1e3


def _stats(values):
    v = np.asarray(values, dtype=float)
    return float(np.median(v)), float(np.percentile(v, 99))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--batches', type=int, default=3)
    ap.add_argument('--set', action='append', default=[], metavar='key=value')
    ap.add_argument('--time-varying', action='store_true',
                    help='theta_hat varying +-20%% along the batch (as Method 3 produces): '
                         'P changes every sample, so OSQP refactorises every sample')
    ap.add_argument('--fresh', action='store_true',
                    help='also time a fresh OSQP setup + solve of each QP')
    args = ap.parse_args(argv)
    cfg = load_config(None, args.set + ['mpc.solver=osqp'])
    cfg_daqp = load_config(None, args.set + ['mpc.solver=daqp'])
    K = cfg.n_samples
    plant = make_plant(cfg)
    mpc, mpc_daqp = MlMpc(cfg), MlMpc(cfg_daqp)
    dense = DenseRebuild(mpc)
    model = LpvModel(1, np.full(K, cfg.learner.theta_hat0),
                     np.full(K, cfg.learner.d_hat0))
    t = {name: [] for name in ('dense', 'osqp', 'daqp', 'fresh')}
    start = {'dense': [], 'osqp': [], 'daqp': []}
    iters, c_solve = [], []
    solve = {'osqp': [], 'daqp': []}
    fallbacks = {'osqp': 0, 'daqp': 0}
    n_differ, du_daqp = 0, 0.0
    pc = time.perf_counter_ns
    for batch in range(1, args.batches + 1):
        t0 = pc()
        mpc.start_batch(model)
        start['osqp'].append((pc() - t0) / 1e3)
        t0 = pc()
        dense.start_batch()
        start['dense'].append((pc() - t0) / 1e3)
        t0 = pc()
        mpc_daqp.start_batch(model)
        start['daqp'].append((pc() - t0) / 1e3)
        m = plant.start_batch(batch)
        for k in range(K):
            u_last = mpc.u_applied[k - 1] if k else mpc.u_init
            if k:
                mpc_daqp.align(k, u_last)
            out = {}
            for j in range(3):
                which = ('dense', 'osqp', 'daqp')[(k + j) % 3]
                t0 = pc()
                if which == 'dense':
                    out[which] = dense.compute(k, m.y, u_last)
                elif which == 'osqp':
                    out[which] = mpc.compute(k, m.y)
                else:
                    out[which] = mpc_daqp.compute(k, m.y)
                t[which].append((pc() - t0) / 1e3)
            res = out['osqp']
            info = mpc._backend._info
            iters.append(info.iter)
            c_solve.append(info.solve_time * 1e6)
            n_differ += out['dense'] != res.u[0]
            du_daqp = max(du_daqp, abs(out['daqp'].u[0] - res.u[0]))
            if args.fresh:
                t['fresh'].append(fresh_solve_us(mpc, mpc.qp_data(k, float(m.y[0]), u_last)))
            m = plant.step(res.u)
        for name, c in (('osqp', mpc), ('daqp', mpc_daqp)):
            solve[name] += c.solve_us
            fallbacks[name] += c.stats()['fallback_count']
        mpc.end_batch()
        mpc_daqp.set_memory(mpc.u_prev_batch)
        truth = plant.truth(batch)
        theta_hat = np.full(K, truth['theta'])
        if args.time_varying:
            theta_hat *= 1.0 + 0.2 * np.sin(2 * np.pi * np.arange(K) / 100.0)
        model = LpvModel(batch + 1, theta_hat, truth['d'])
    from importlib.metadata import version
    n = len(t['osqp'])
    print(f'samples: {n} ({args.batches} batches x {K}), horizon N = {mpc.N}, time-varying '
          f'theta_hat from batch 2: {args.time_varying}; OSQP {osqp.__version__} '
          f'{mpc.osqp_settings}; DAQP {version("daqp")} (defaults)')
    rows = [('dense rebuild + OSQP (before)', t['dense'], dense.solve_us),
            ('MlMpc.compute, OSQP', t['osqp'], solve['osqp']),
            ('MlMpc.compute, DAQP', t['daqp'], solve['daqp'])]
    print(f'{"per sample, us":32s} {"compute median":>15s} {"p99":>8s} '
          f'{"solver median":>14s} {"p99":>8s}')
    for name, comp, solve in rows:
        cm, c99 = _stats(comp)
        sm, s99 = _stats(solve)
        print(f'{name:32s} {cm:15.1f} {c99:8.1f} {sm:14.1f} {s99:8.1f}')
    cm = {name: _stats(t[name]) for name in ('dense', 'osqp', 'daqp')}
    print(f'ratio before / OSQP: median {cm["dense"][0] / cm["osqp"][0]:.2f}, '
          f'p99 {cm["dense"][1] / cm["osqp"][1]:.2f};  OSQP / DAQP: median '
          f'{cm["osqp"][0] / cm["daqp"][0]:.2f}, p99 {cm["osqp"][1] / cm["daqp"][1]:.2f}')
    cs = _stats(c_solve)
    print(f'OSQP C solve time (info.solve_time): median {cs[0]:.1f} us, p99 {cs[1]:.1f} us; '
          f'ADMM iterations median {np.median(iters):.0f} '
          f'(share at 25: {np.mean(np.asarray(iters) == 25):.2f})')
    for name in ('dense', 'osqp', 'daqp'):
        sm = _stats(start[name])[0]
        amort = (np.sum(start[name]) + np.sum(t[name])) / n
        print(f'start_batch {name:5s}: median {sm / 1e3:6.2f} ms;  per sample with it: '
              f'{amort:6.1f} us')
    if args.fresh:
        fm, f99 = _stats(t['fresh'])
        print(f'fresh setup + solve: median {fm:.1f} us, p99 {f99:.1f} us')
    print(f'inputs dense vs OSQP compute: {"identical" if n_differ == 0 else f"{n_differ} differ"}'
          f';  max |u_k(DAQP) - u_k(OSQP)| = {du_daqp:.2e} degC;  fallbacks OSQP '
          f'{fallbacks["osqp"]}, DAQP {fallbacks["daqp"]}')
    return 0 if n_differ == 0 else 1


if __name__ == '__main__':
    sys.exit(main())
