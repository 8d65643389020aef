"""Warm start and within-batch adaptation, measured: the tables of docs/LEARNING.md and
the figure error_norm per batch for cold, warm-started, batch-to-batch only and
within-batch.

    mlmpc-compare-learning --out out/learning [--seeds 0 1 2 3 4] [--jobs 2] [--parts ...]

Parts (default all): warm, within, noise03, claims, rbd, qpcost, figure. Every campaign
is an offline run (run_offline) of the default reactor unless said otherwise; results
are cached in OUT/cache.json by campaign, so a second run only prints.

warm     unit A (seed s, default plant, 6 batches) is the source; unit B (seed s + 5,
         theta 0.07) runs 3 batches cold and 3 warm-started from A's folder; m1_ls, m2;
         default noise for every seed, and noise-free.
within   default campaign (fouling 0.09 -> 0.05 before batch 7), online adaptation off
         and on, against the exact-model bound (nmpc) of the same seed; m1, m1_ls, m2.
noise03  reactor.noise_std 0.3, off and on: every batch's ratio on / off; and off with
         batch 7's sensor noise redrawn, the spread any other batch 7 gives batches 8-10.
claims   tests/test_reproduction.py's own assertions on runs with the adaptation on
         (every ML-MPC method; the nmpc bound as it is).
rbd      warm start on the reactive batch distillation: source 3 batches of
         config/rbd_m1.yaml, new unit with the 10 % larger wet charge, batch 1 cold / warm;
         and the 15-batch RBD campaign with the adaptation off and on.
qpcost   median OSQP update + solve time per sample, off and on, and on the samples where
         a correction reached the QP (P changes: a refactorisation), batch 7, seed 0.
figure   OUT/learning.png: unit B (seed 5, theta 0.07, fouling to 0.05 at batch 7), m1_ls.
"""
import argparse
import json
import os
import shutil
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from .common import checkout, test_module

NF = ('reactor.noise_std=0', 'reactor.ca_noise_std=0')
ON = ('mpc.online_adaptation=true',)
B_PLANT = ('reactor.theta_schedule={1: 0.07}',)
RBD_B = ('batches=2', 'seed=5', 'rbd.ic_schedule={}', 'rbd.n_acid0=22.0',
         'rbd.n_glycol0=22.0', 'rbd.n_water0=1.0')
PARTS = ('warm', 'within', 'noise03', 'claims', 'rbd', 'qpcost', 'figure')


# an override of this script, not of the config: batch N's sensor noise drawn from
# another stream (seed + REDRAW_OFFSET), every other batch as the seed gives it
REDRAW = 'redraw_noise_of_batch='
REDRAW_OFFSET = 1000


class RedrawnPlant:
    """The reactor plant with one batch's noise drawn from another stream: how far a
    different batch N alone moves the later batches, with nothing else changed."""

    def __init__(self, plant, batch: int):
        self._plant, self._batch, self._seed = plant, batch, plant.seed

    def start_batch(self, batch: int, **scenario):
        self._plant.seed = self._seed + (REDRAW_OFFSET if batch == self._batch else 0)
        return self._plant.start_batch(batch, **scenario)

    def __getattr__(self, name):
        return getattr(self._plant, name)


def _campaign(task):
    """(name, config file, overrides, keep trajectories) -> error norms, in a worker."""
    name, cfg_file, sets, out = task
    from mlmpc_core.campaign import run_offline
    from mlmpc_core.config import load_config
    from mlmpc_core.plants import make_plant
    redraw = [int(x[len(REDRAW):]) for x in sets if x.startswith(REDRAW)]
    cfg = load_config(cfg_file, ['output.figures=false',
                                 *(x for x in sets if not x.startswith(REDRAW))])
    plant = RedrawnPlant(make_plant(cfg), redraw[0]) if redraw else None
    shutil.rmtree(out, ignore_errors=True)
    t0 = time.perf_counter()
    entries = run_offline(cfg, out, plant=plant)
    return name, {'error_norm': [e['error_norm'] for e in entries],
                  'wall_s': time.perf_counter() - t0,
                  'fallbacks': sum(e['fallback_count'] for e in entries),
                  'applied': [e.get('controller', {}).get('adaptation', {}).get('applied')
                              for e in entries]}


class Runner:
    def __init__(self, out: Path, jobs: int):
        self.out, self.jobs = out, jobs
        self.cache_path = out / 'cache.json'
        self.cache = json.loads(self.cache_path.read_text()) if self.cache_path.is_file() else {}

    def run(self, specs: dict) -> dict:
        """specs: name -> (config file or None, overrides). Sources first (warm start)."""
        todo = [(n, f, list(s), str(self.out / 'runs' / n)) for n, (f, s) in specs.items()
                if self.cache.get(n, {}).get('sets') != [f, list(s)]]
        if todo:
            with ProcessPoolExecutor(self.jobs) as pool:
                for name, res in pool.map(_campaign, todo):
                    f, s = specs[name]
                    self.cache[name] = {**res, 'sets': [f, list(s)]}
                    print(f'  {name}: ' + ' '.join(f'{v:.3f}' for v in res['error_norm'])
                          + f'  ({res["wall_s"]:.0f} s)', flush=True)
                    self.cache_path.write_text(json.dumps(self.cache, indent=1))
        return {n: self.cache[n] for n in specs}

    def folder(self, name: str) -> str:
        return str(self.out / 'runs' / name)


def e(res, name, batch):
    return res[name]['error_norm'][batch - 1]


def noise_tags(seeds):
    return [(f's{s}', s, ()) for s in seeds] + [('nf', 0, NF)]


# --- parts ----------------------------------------------------------------------------

def part_warm(r: Runner, seeds) -> list[str]:
    rows = ['| method | noise, seed (A / B) | B cold e1 | B warm e1 | warm / cold | cold e2, e3 '
            '| warm e2, e3 |', '|---|---|---|---|---|---|---|']
    for m in ('m1_ls', 'm2'):
        src = {f'A_{m}_{t}': (None, (f'learner.method={m}', 'batches=6', f'seed={s}', *n))
               for t, s, n in noise_tags(seeds)}
        r.run(src)
        runs = {}
        for t, s, n in noise_tags(seeds):
            base = (f'learner.method={m}', 'batches=3', f'seed={s + 5}', *B_PLANT, *n)
            runs[f'Bc_{m}_{t}'] = (None, base)
            runs[f'Bw_{m}_{t}'] = (None, (*base, f'learner.warm_start={r.folder(f"A_{m}_{t}")}'))
        res = r.run(runs)
        for t, s, _ in noise_tags(seeds):
            c, w = res[f'Bc_{m}_{t}']['error_norm'], res[f'Bw_{m}_{t}']['error_norm']
            label = 'noise-free' if t == 'nf' else f'0.1 degC, {s} / {s + 5}'
            rows.append(f'| {m} | {label} | {c[0]:.2f} | {w[0]:.2f} | **{w[0] / c[0]:.3f}** | '
                        f'{c[1]:.2f}, {c[2]:.2f} | {w[1]:.2f}, {w[2]:.2f} |')
    return rows


def within_specs(seeds, methods=('m1', 'm1_ls', 'm2'), extra=()):
    specs = {}
    for t, s, n in noise_tags(seeds):
        specs[f'nmpc_{t}'] = (None, ('learner.method=nmpc', f'seed={s}', *n))
        for m in methods:
            specs[f'{m}_off_{t}'] = (None, (f'learner.method={m}', f'seed={s}', *n, *extra))
            specs[f'{m}_on_{t}'] = (None, (f'learner.method={m}', f'seed={s}', *n, *ON, *extra))
    return specs


def part_within(r: Runner, seeds) -> list[str]:
    res = r.run(within_specs(seeds))
    rows = ['| method | noise, seed | e7 off | e7 on | e7 bound (nmpc) | on / bound | '
            'e6 on / off | e10 on / off | corrections applied b6, b7, b10 |',
            '|---|---|---|---|---|---|---|---|---|']
    for m in ('m1', 'm1_ls', 'm2'):
        for t, s, _ in noise_tags(seeds):
            off, on, nm = f'{m}_off_{t}', f'{m}_on_{t}', f'nmpc_{t}'
            ap = res[on]['applied']
            rows.append(f'| {m} | {"noise-free" if t == "nf" else f"0.1 degC, {s}"} | '
                        f'{e(res, off, 7):.2f} | {e(res, on, 7):.2f} | {e(res, nm, 7):.2f} | '
                        f'**{e(res, on, 7) / e(res, nm, 7):.2f}** | '
                        f'{e(res, on, 6) / e(res, off, 6):.3f} | '
                        f'{e(res, on, 10) / e(res, off, 10):.3f} | {ap[5]}, {ap[6]}, {ap[9]} |')
    return rows


def part_noise03(r: Runner, seeds) -> list[str]:
    """On / off per batch, and the control: off with only batch 7's sensor noise redrawn,
    the spread that any other batch 7 gives batches 8-10."""
    specs = {}
    for s in seeds:
        for m in ('m1', 'm1_ls', 'm2'):
            base = (f'learner.method={m}', f'seed={s}', 'reactor.noise_std=0.3')
            specs[f'n03_{m}_off_s{s}'] = (None, base)
            specs[f'n03_{m}_on_s{s}'] = (None, (*base, *ON))
            specs[f'n03_{m}_redraw_s{s}'] = (None, (*base, f'{REDRAW}7'))
    res = r.run(specs)
    rows = ['| method | seed | batches 1-6 on / off, worst | corrections b1-6 | '
            'batches 8-10 on / off | batches 8-10, batch 7 redrawn / off | e7 off -> on | '
            'fallbacks off / on |', '|---|---|---|---|---|---|---|---|']
    later = {'on': [], 'redraw': []}
    for m in ('m1', 'm1_ls', 'm2'):
        for s in seeds:
            off = res[f'n03_{m}_off_s{s}']['error_norm']
            ratio = {t: [b / a for a, b in zip(off, res[f'n03_{m}_{t}_s{s}']['error_norm'])]
                     for t in ('on', 'redraw')}
            for t in later:
                later[t] += ratio[t][7:10]
            on, off_fallbacks = res[f'n03_{m}_on_s{s}'], res[f'n03_{m}_off_s{s}']['fallbacks']
            rows.append(f'| {m} | {s} | {max(ratio["on"][:6]):.4f} | {sum(on["applied"][:6])} | '
                        + ' | '.join(', '.join(f'{v:.4f}' for v in ratio[t][7:10])
                                     for t in ('on', 'redraw'))
                        + f' | {off[6]:.2f} -> {on["error_norm"][6]:.2f} | '
                        f'{off_fallbacks} / {on["fallbacks"]} |')
    rows.append('')
    for t, text in (('on', 'adaptation on'), ('redraw', 'off, batch 7 redrawn')):
        v = sorted(later[t])
        rows.append(f'batches 8-10, {text} / off: {sum(x > 1 for x in v)} of {len(v)} worse, '
                    f'range {v[0]:.4f} to {v[-1]:.4f}, median {v[len(v) // 2]:.4f}')
    return rows


def part_claims(r: Runner) -> list[str]:
    """test_reproduction's assertions, unchanged, on runs with the adaptation on."""
    tr = test_module('test_reproduction.py', 'test_reproduction')
    specs = {'claims_nmpc': (None, ('learner.method=nmpc',))}
    specs.update({f'claims_{m}_on': (None, (f'learner.method={m}', *ON))
                  for m in ('m1', 'm2', 'm3', 'ilmpc', 'none')})
    specs['claims_ilmpc_const_on'] = (None, ('learner.method=ilmpc', *ON, 'batches=12',
                                             'reactor.theta_schedule={1: 0.09}'))
    res = r.run(specs)
    runs = {m: res[f'claims_{m}_on']['error_norm'] for m in ('m1', 'm2', 'm3', 'ilmpc',
                                                              'ilmpc_const', 'none')}
    runs['nmpc'] = res['claims_nmpc']['error_norm']
    both, one = ('m1', 'm2'), (None,)
    checks = [
        ('second batch <= 10 % of the first',
         tr.test_second_batch_at_most_10_percent_of_the_first, both),
        ('recovers from the theta change within two batches',
         tr.test_recovers_from_the_theta_change_within_two_batches, both),
        ('Method 3 decreases over batches 1-6', tr.test_method3_decreases_over_batches_1_to_6, one),
        ('IL-MPC needs at least twice as many batches',
         tr.test_ilmpc_needs_at_least_twice_as_many_batches, one),
        ('converged Method 1 close to the exact-model bound',
         tr.test_converged_method1_close_to_the_exact_model_bound, one),
        ('every learning method beats no learning',
         tr.test_every_learning_method_beats_no_learning, one)]
    rows = ['| claim (tests/test_reproduction.py) | method | with the adaptation on |',
            '|---|---|---|']
    for text, fn, methods in checks:
        for m in methods:
            try:
                fn(runs, m) if m else fn(runs)
                verdict = 'holds'
            except AssertionError:
                verdict = 'fails'
            rows.append(f'| {text} | {m or "-"} | {verdict} |')
    rows += ['', '| the recovery claim, part by part | m1 | m2 |', '|---|---|---|']
    parts = [('the jump is real: e7 > 2 e6', lambda x: x[6] > 2 * x[5]),
             ('back within two batches: min(e8, e9) <= 1.2 max(e6, e_nmpc)',
              lambda x: any(x[b - 1] <= 1.2 * max(x[5], runs['nmpc'][b - 1]) for b in (8, 9))),
             ('90 % of the jump gone by e9', lambda x: x[6] - x[8] >= 0.9 * (x[6] - x[5]))]
    for text, cond in parts:
        rows.append(f'| {text} | ' + ' | '.join('holds' if cond(runs[m]) else 'fails'
                                               for m in ('m1', 'm2')) + ' |')
    rows.append('')
    rows.append('e_i with the adaptation on: ' + '; '.join(
        f'{m}: ' + ', '.join(f'{v:.2f}' for v in runs[m]) for m in ('m1', 'm2', 'm3', 'ilmpc')))
    rows.append('corrections applied per batch: ' + '; '.join(
        f'{m}: {res[f"claims_{m}_on"]["applied"]}' for m in ('m1', 'm2', 'm3', 'ilmpc')))
    return rows


def part_rbd(r: Runner) -> list[str]:
    rbd = str(checkout() / 'config' / 'rbd_m1.yaml')
    r.run({'rbd_A': (rbd, ('batches=3',))})
    res = r.run({'rbd_Bc': (rbd, RBD_B),
                 'rbd_Bw': (rbd, (*RBD_B, f'learner.warm_start={r.folder("rbd_A")}')),
                 'rbd_off': (rbd, ()), 'rbd_on': (rbd, ON)})
    a = r.cache['rbd_A']['error_norm']
    c, w = res['rbd_Bc']['error_norm'], res['rbd_Bw']['error_norm']
    off, on = res['rbd_off']['error_norm'], res['rbd_on']['error_norm']
    rows = ['| RBD warm start | e1 | e2 |', '|---|---|---|',
            f'| source A (nominal charge), batches 1-3: {", ".join(f"{v:.2f}" for v in a)} | | |',
            f'| B cold (22 / 22 kmol, 1 kmol water) | {c[0]:.2f} | {c[1]:.2f} |',
            f'| B warm-started from A | {w[0]:.2f} | {w[1]:.2f} |',
            f'| warm / cold | **{w[0] / c[0]:.3f}** | {w[1] / c[1]:.3f} |', '',
            '| RBD campaign (config/rbd_m1.yaml), batch | ' + ' | '.join(
                str(b) for b in range(1, len(off) + 1)) + ' |',
            '|---' * (len(off) + 1) + '|',
            '| adaptation off | ' + ' | '.join(f'{v:.2f}' for v in off) + ' |',
            '| adaptation on | ' + ' | '.join(f'{v:.2f}' for v in on) + ' |',
            '| corrections applied | ' + ' | '.join(str(v) for v in res['rbd_on']['applied'])
            + ' |']
    return rows


def part_qpcost() -> list[str]:
    """Per-sample OSQP time of batch 7 (seed 0, m1_ls), off and on, split by whether the
    sample's P changed. One run each; the figures are this computer's, as loaded as it is."""
    import numpy as np
    from mlmpc_core.campaign import run_batch
    from mlmpc_core.config import load_config
    from mlmpc_core.methods import make_controller, make_learner
    from mlmpc_core.plants import make_plant
    from mlmpc_core.reference import reference_trajectory
    rows = ['| batch 7, m1_ls, seed 0 | samples | P updates | median us / sample | '
            'median us, samples with a P update | median us, the others | EKF step median us | '
            'median ADMM iterations |', '|---|---|---|---|---|---|---|---|']
    for tag, sets in (('off', ()), ('on', ON)):
        cfg = load_config(None, ['learner.method=m1_ls', 'batches=7', *sets])
        plant, ctrl, learner = make_plant(cfg), make_controller(cfg), make_learner(cfg)
        ref = reference_trajectory(cfg)
        model = learner.initial_model()
        for b in range(1, 7):
            data, _ = run_batch(plant, ctrl, model, b, ref)
            model = learner.update(data, model)
        changed, iters, ekf = [], [], []
        backend_solve = ctrl._backend.solve

        def solve(q, lo, hi, Px=None, **kw):  # the backend gets P's values when they change
            changed.append(Px is not None)
            out = backend_solve(q, lo, hi, Px=Px, **kw)
            iters.append(ctrl._backend.iterations)
            return out
        ctrl._backend.solve = solve
        if ctrl._adapt is not None:
            ekf_step = ctrl._adapt.step

            def step(*a):
                t0 = time.perf_counter_ns()
                out = ekf_step(*a)
                ekf.append((time.perf_counter_ns() - t0) / 1e3)
                return out
            ctrl._adapt.step = step
        _, results = run_batch(plant, ctrl, model, 7, ref)
        us = np.array([x.solve_us for x in results])
        ch = np.array(changed)
        rows.append(f'| adaptation {tag} | {len(us)} | {int(ch.sum())} | {np.median(us):.0f} | '
                    f'{np.median(us[ch]) if ch.any() else float("nan"):.0f} | '
                    f'{np.median(us[~ch]):.0f} | '
                    f'{np.median(ekf) if ekf else float("nan"):.0f} | {np.median(iters):.0f} |')
    return rows


def part_figure(r: Runner) -> list[str]:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    r.run({'fig_A': (None, ('learner.method=m1_ls', 'batches=6'))})
    base = ('learner.method=m1_ls', 'seed=5', 'reactor.theta_schedule={1: 0.07, 7: 0.05}')
    warm = (f'learner.warm_start={r.folder("fig_A")}',)
    curves = {'cold, batch-to-batch only (today)': (None, base),
              'warm-started, batch-to-batch only': (None, (*base, *warm)),
              'cold, within-batch adaptation too': (None, (*base, *ON)),
              'warm-started, within-batch adaptation too': (None, (*base, *warm, *ON))}
    names = {label: f'fig_{i}' for i, label in enumerate(curves)}
    res = r.run({names[k]: v for k, v in curves.items()})
    fig, ax = plt.subplots(figsize=(7.5, 4.5))
    for (label, name), style in zip(names.items(), ('o-', 's--', '^-', 'd:')):
        y = res[name]['error_norm']
        ax.semilogy(range(1, len(y) + 1), y, style, label=label)
    ax.axvline(6.5, color='grey', lw=0.8)
    ax.text(6.6, 12.0, 'fouling\n0.07 -> 0.05', fontsize=8)
    ax.set_xlabel('batch')
    ax.set_ylabel('||r - y||_2 over the batch (degC)')
    ax.set_title('Unit B (theta 0.07, seed 5), m1_ls; warm start from unit A (6 batches)')
    ax.grid(True, which='both', alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    path = r.out / 'learning.png'
    fig.savefig(path, dpi=110)
    rows = ['| batch | ' + ' | '.join(curves) + ' |', '|---' * (len(curves) + 1) + '|']
    for b in range(10):
        rows.append(f'| {b + 1} | ' + ' | '.join(f'{res[names[k]]["error_norm"][b]:.2f}'
                                                for k in curves) + ' |')
    return rows + ['', f'figure: {path}']


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--out', required=True)
    ap.add_argument('--seeds', type=int, nargs='+', default=[0, 1, 2, 3, 4])
    ap.add_argument('--jobs', type=int, default=max(1, (os.cpu_count() or 1)))
    ap.add_argument('--parts', nargs='+', choices=PARTS, default=list(PARTS))
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    r = Runner(out, args.jobs)
    report = []
    for part in args.parts:
        print(f'== {part}', flush=True)
        t0 = time.perf_counter()
        if part == 'warm':
            rows = part_warm(r, args.seeds)
        elif part == 'within':
            rows = part_within(r, args.seeds)
        elif part == 'noise03':
            rows = part_noise03(r, args.seeds)
        elif part == 'claims':
            rows = part_claims(r)
        elif part == 'rbd':
            rows = part_rbd(r)
        elif part == 'qpcost':
            rows = part_qpcost()
        else:
            rows = part_figure(r)
        report += [f'### {part} ({time.perf_counter() - t0:.0f} s)', '', *rows, '']
        print('\n'.join(rows), flush=True)
    (out / 'tables.md').write_text('\n'.join(report) + '\n')
    print(f'wrote {out / "tables.md"}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
