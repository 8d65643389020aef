"""Warm start and within-batch adaptation, measured: the tables and the figure of
docs/LEARNING.md. The campaigns are the studies of studies/learning/, run on Dask as any
study (`mlmpc-study run`: resumable, a LocalCluster or `--scheduler`), each into its own
study folder OUT/STUDY/; the tables are read back from their stores.

    mlmpc-compare-learning --out out/learning [--parts ...] [--scheduler tcp://HOST:8786]

Parts (default all), and their studies:

warm     warm.yaml: unit A (seed s, default plant, 6 batches) is the source; unit B
         (seed s + 5, theta 0.07) runs 3 batches cold and 3 warm-started from A's folder;
         m1_ls, m2; default noise for every seed, and noise-free.
within   within.yaml: the default campaign (fouling 0.09 -> 0.05 before batch 7), online
         adaptation off and on, against the exact-model bound (nmpc) of the same seed.
noise03  noise03.yaml: reactor.noise_std 0.3, off and on: every batch's ratio on / off;
         and off with batch 7's sensor noise redrawn (plant.noise_redraw_batches), the
         spread any other batch 7 gives batches 8-10.
claims   claims.yaml: tests/test_reproduction.py's own assertions on runs with the
         adaptation on (every ML-MPC method; the nmpc bound as it is).
rbd      rbd_warm.yaml, rbd_adaptation.yaml: warm start on the reactive batch
         distillation (the 10 % larger wet charge, batch 1 cold / warm), and the 15-batch
         RBD campaign with the adaptation off and on.
qpcost   median OSQP update + solve time per sample, off and on, and on the samples where
         a correction reached the QP (P changes: a refactorisation), batch 7, seed 0: a
         profile of one batch in this process, not a study.
figure   figure.yaml: OUT/learning.png, unit B (seed 5, theta 0.07, fouling to 0.05 at
         batch 7), m1_ls.
"""
import argparse
import json
import sys
import time
from pathlib import Path

from .common import checkout, test_module

ON = ('mpc.online_adaptation=true',)
PARTS = ('warm', 'within', 'noise03', 'claims', 'rbd', 'qpcost', 'figure')
STUDIES = {'warm': ('warm',), 'within': ('within',), 'noise03': ('noise03',),
           'claims': ('claims',), 'rbd': ('rbd_warm', 'rbd_adaptation'),
           'figure': ('figure',)}
METHOD, ADAPT, LABEL, SEED = 'learner.method', 'mpc.online_adaptation', 'label', 'seed'
WARM = 'learner.warm_start'


class Campaigns:
    """A study folder's campaigns (cells and source cells), read from its store: per
    batch error_norm, the corrections applied and the fallbacks."""

    def __init__(self, folder: Path):
        from mlmpc_studies import store
        from mlmpc_studies.query import query
        self.cells = json.loads((folder / 'cells.json').read_text())
        self.runs = {}
        tables = [store.BATCHES] + ([store.SOURCES] if store.finished(folder, store.SOURCES)
                                    else [])
        for table in tables:
            names, rows = query(folder, f'SELECT * FROM {table} ORDER BY cell, batch')
            for row in rows:
                r = dict(zip(names, row))
                run = self.runs.setdefault(r['cell'], {'error_norm': [], 'applied': [],
                                                       'fallbacks': 0})
                run['error_norm'].append(r['error_norm'])
                run['applied'].append(r.get('controller_adaptation_applied'))
                run['fallbacks'] += r['fallback_count']
                run['source_cell'] = r.get('source_cell')

    def get(self, want: dict) -> dict:
        """The one cell whose axis values include these {dotted key: value}: its run,
        with its axis values as 'values'."""
        cells = [c for c in self.cells
                 if all(c['values'].get(k) == v for k, v in want.items())]
        if len(cells) != 1:
            raise LookupError(f'{len(cells)} cells have {want}')
        return {**self.runs[cells[0]['key']], 'values': cells[0]['values']}

    def source_of(self, run: dict) -> dict:
        return self.runs[run['source_cell']]


def run_studies(parts, out: Path, scheduler, workers) -> dict:
    """{study name: Campaigns}, each study run (or resumed) into OUT/NAME/."""
    from mlmpc_studies.runner import dask_client, run_study
    from mlmpc_studies.study_file import load_study
    names = [n for part in parts for n in STUDIES.get(part, ())]
    if not names:
        return {}
    folder = checkout() / 'studies' / 'learning'
    with dask_client(scheduler, workers) as client:
        for name in names:
            print(f'== study {name}', flush=True)
            counts = run_study(load_study(folder / f'{name}.yaml'), out / name,
                               client=client)
            if counts['failed']:
                raise SystemExit(f'study {name}: {counts["failed"]} cells failed (see '
                                 f'{out / name / "failed"})')
    return {name: Campaigns(out / name) for name in names}


NOISE_TAGS = [(f's{s}', f'0.1 degC, {s}') for s in range(5)] + [('nf', 'noise-free')]


# --- parts ----------------------------------------------------------------------------

def part_warm(c: Campaigns) -> list[str]:
    rows = ['| method | noise, seed (A / B) | B cold e1 | B warm e1 | warm / cold | cold e2, e3 '
            '| warm e2, e3 |', '|---|---|---|---|---|---|---|']
    for m in ('m1_ls', 'm2'):
        for tag, text in NOISE_TAGS:
            c0 = c.get({METHOD: m, LABEL: tag, WARM: None})['error_norm']
            warm = c.get({METHOD: m, LABEL: tag, WARM: {'source': 'unit_a'}})
            w, seeds = warm['error_norm'], warm['values']
            if tag != 'nf':
                text = f"0.1 degC, {seeds['sources.unit_a.seed']} / {seeds[SEED]}"
            rows.append(f'| {m} | {text} | {c0[0]:.2f} | {w[0]:.2f} | **{w[0] / c0[0]:.3f}** |'
                        f' {c0[1]:.2f}, {c0[2]:.2f} | {w[1]:.2f}, {w[2]:.2f} |')
    return rows


def part_within(c: Campaigns) -> list[str]:
    rows = ['| method | noise, seed | e7 off | e7 on | e7 bound (nmpc) | on / bound | '
            'e6 on / off | e10 on / off | corrections applied b6, b7, b10 |',
            '|---|---|---|---|---|---|---|---|---|']
    for m in ('m1', 'm1_ls', 'm2'):
        for tag, text in NOISE_TAGS:
            off = c.get({METHOD: m, LABEL: tag, ADAPT: False})['error_norm']
            on_run = c.get({METHOD: m, LABEL: tag, ADAPT: True})
            on, ap = on_run['error_norm'], on_run['applied']
            nm = c.get({METHOD: 'nmpc', LABEL: tag})['error_norm']
            rows.append(f'| {m} | {text} | {off[6]:.2f} | {on[6]:.2f} | {nm[6]:.2f} | '
                        f'**{on[6] / nm[6]:.2f}** | {on[5] / off[5]:.3f} | '
                        f'{on[9] / off[9]:.3f} | {ap[5]}, {ap[6]}, {ap[9]} |')
    return rows


def part_noise03(c: Campaigns) -> list[str]:
    """On / off per batch, and the control: off with only batch 7's sensor noise redrawn,
    the spread that any other batch 7 gives batches 8-10."""
    rows = ['| method | seed | batches 1-6 on / off, worst | corrections b1-6 | '
            'batches 8-10 on / off | batches 8-10, batch 7 redrawn / off | e7 off -> on | '
            'fallbacks off / on |', '|---|---|---|---|---|---|---|---|']
    later = {'on': [], 'redraw': []}
    for m in ('m1', 'm1_ls', 'm2'):
        for s in range(5):
            run = {t: c.get({METHOD: m, SEED: s, LABEL: t}) for t in ('off', 'on', 'redraw')}
            off = run['off']['error_norm']
            ratio = {t: [b / a for a, b in zip(off, run[t]['error_norm'])]
                     for t in ('on', 'redraw')}
            for t in later:
                later[t] += ratio[t][7:10]
            on = run['on']
            rows.append(f'| {m} | {s} | {max(ratio["on"][:6]):.4f} | {sum(on["applied"][:6])} | '
                        + ' | '.join(', '.join(f'{v:.4f}' for v in ratio[t][7:10])
                                     for t in ('on', 'redraw'))
                        + f' | {off[6]:.2f} -> {on["error_norm"][6]:.2f} | '
                        f'{run["off"]["fallbacks"]} / {on["fallbacks"]} |')
    rows.append('')
    for t, text in (('on', 'adaptation on'), ('redraw', 'off, batch 7 redrawn')):
        v = sorted(later[t])
        rows.append(f'batches 8-10, {text} / off: {sum(x > 1 for x in v)} of {len(v)} worse, '
                    f'range {v[0]:.4f} to {v[-1]:.4f}, median {v[len(v) // 2]:.4f}')
    return rows


def part_claims(c: Campaigns) -> list[str]:
    """test_reproduction's assertions, unchanged, on runs with the adaptation on."""
    tr = test_module('test_reproduction.py', 'test_reproduction')
    names = ('nmpc', 'm1', 'm2', 'm3', 'ilmpc', 'none', 'ilmpc_const')
    res = {name: c.get({LABEL: name}) for name in names}
    runs = {name: res[name]['error_norm'] for name in names}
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
        f'{m}: {res[m]["applied"]}' for m in ('m1', 'm2', 'm3', 'ilmpc')))
    return rows


def part_rbd(warm: Campaigns, adapt: Campaigns) -> list[str]:
    cold = warm.get({WARM: None})
    wst = warm.get({WARM: {'source': 'nominal'}})
    a, c, w = warm.source_of(wst)['error_norm'], cold['error_norm'], wst['error_norm']
    off = adapt.get({ADAPT: False})['error_norm']
    on_run = adapt.get({ADAPT: True})
    on = on_run['error_norm']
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
            '| corrections applied | ' + ' | '.join(str(v) for v in on_run['applied'])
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


def part_figure(c: Campaigns, out: Path) -> list[str]:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    cold, warm = None, {'source': 'unit_a'}
    curves = {'cold, batch-to-batch only (today)': (cold, False),
              'warm-started, batch-to-batch only': (warm, False),
              'cold, within-batch adaptation too': (cold, True),
              'warm-started, within-batch adaptation too': (warm, True)}
    norms = {label: c.get({WARM: ws, ADAPT: on})['error_norm']
             for label, (ws, on) in curves.items()}
    fig, ax = plt.subplots(figsize=(7.5, 4.5))
    for (label, y), style in zip(norms.items(), ('o-', 's--', '^-', 'd:')):
        ax.semilogy(range(1, len(y) + 1), y, style, label=label)
    ax.axvline(6.5, color='grey', lw=0.8)
    ax.text(6.6, 12.0, 'fouling\n0.07 -> 0.05', fontsize=8)
    ax.set_xlabel('batch')
    ax.set_ylabel('||r - y||_2 over the batch (degC)')
    ax.set_title('Unit B (theta 0.07, seed 5), m1_ls; warm start from unit A (6 batches)')
    ax.grid(True, which='both', alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    path = out / 'learning.png'
    fig.savefig(path, dpi=110)
    rows = ['| batch | ' + ' | '.join(curves) + ' |', '|---' * (len(curves) + 1) + '|']
    for b in range(10):
        rows.append(f'| {b + 1} | ' + ' | '.join(f'{norms[k][b]:.2f}' for k in curves) + ' |')
    return rows + ['', f'figure: {path}']


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--out', required=True)
    ap.add_argument('--parts', nargs='+', choices=PARTS, default=list(PARTS))
    ap.add_argument('--scheduler', metavar='tcp://HOST:8786',
                    help='an existing Dask cluster (default: a LocalCluster on this machine)')
    ap.add_argument('--workers', type=int, metavar='N',
                    help='LocalCluster: worker processes (default: one per core)')
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    studies = run_studies(args.parts, out, args.scheduler, args.workers)
    tables = {'warm': lambda: part_warm(studies['warm']),
              'within': lambda: part_within(studies['within']),
              'noise03': lambda: part_noise03(studies['noise03']),
              'claims': lambda: part_claims(studies['claims']),
              'rbd': lambda: part_rbd(studies['rbd_warm'], studies['rbd_adaptation']),
              'qpcost': part_qpcost,
              'figure': lambda: part_figure(studies['figure'], out)}
    report = []
    for part in args.parts:
        print(f'== {part}', flush=True)
        t0 = time.perf_counter()
        rows = tables[part]()
        report += [f'### {part} ({time.perf_counter() - t0:.0f} s)', '', *rows, '']
        print('\n'.join(rows), flush=True)
    (out / 'tables.md').write_text('\n'.join(report) + '\n')
    print(f'wrote {out / "tables.md"}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
