"""The report of a study's store (OUT/report/):

    error_norm.png   error_norm per batch: median over the cells with the interquartile
                     band, per method, one panel per case (the paper's Fig. 16 with the
                     spread over seeds)
    converged.png    the converged (last) batch's error_norm, its distribution per method
    report.md        per case, a table per method

A case is one combination of the axes other than the method and the seed.
"""
from __future__ import annotations

import json
from collections import defaultdict
from pathlib import Path

import numpy as np

from .query import connect

METHOD, SEED = 'learner.method', 'seed'


def _axes(out) -> list[str]:
    cells = json.loads((Path(out) / 'cells.json').read_text())
    return list(cells[0]['values']) if cells else []


def load_rows(out) -> dict:
    """{(case, method): {batch: [error_norm of each cell]}}."""
    case_axes = [a for a in _axes(out) if a not in (METHOD, SEED)]
    cols = ', '.join(f'"{a}"' for a in case_axes)
    sql = (f'SELECT method, batch, error_norm{", " + cols if cols else ""} '
           'FROM batches ORDER BY cell, batch')
    groups: dict = defaultdict(lambda: defaultdict(list))
    for method, batch, value, *case in connect(out).execute(sql).fetchall():
        name = ', '.join(f'{a}={v}' for a, v in zip(case_axes, case)) or 'all cells'
        groups[(name, method)][batch].append(value)
    return groups


def _cases(groups) -> dict:
    cases: dict = defaultdict(dict)
    for (case, method), by_batch in sorted(groups.items()):
        cases[case][method] = by_batch
    return cases


def _figures(cases: dict, folder: Path) -> list[Path]:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    n = len(cases)
    fig, axs = plt.subplots(n, 1, figsize=(7, 3.2 * n), squeeze=False)
    fig2, axs2 = plt.subplots(n, 1, figsize=(7, 3.2 * n), squeeze=False)
    for (case, methods), ax, ax2 in zip(cases.items(), axs[:, 0], axs2[:, 0]):
        for method, by_batch in methods.items():
            b = sorted(by_batch)
            q25, q50, q75 = np.percentile([by_batch[k] for k in b], [25, 50, 75], axis=1)
            ax.semilogy(b, q50, marker='o', label=method)
            ax.fill_between(b, q25, q75, alpha=0.25)
        ax.set(title=case, xlabel='batch', ylabel='error_norm (median, IQR)')
        ax.legend(fontsize=8)
        names = list(methods)
        ax2.boxplot([methods[m][max(methods[m])] for m in names])
        ax2.set_xticks(range(1, len(names) + 1), names)
        ax2.set(title=f'{case}: converged batch', ylabel='error_norm')
        ax2.set_yscale('log')
    paths = [folder / 'error_norm.png', folder / 'converged.png']
    for f, path in zip((fig, fig2), paths):
        f.tight_layout()
        f.savefig(path, dpi=110)
        plt.close(f)
    return paths


def markdown_tables(cases: dict) -> str:
    lines = []
    for case, methods in cases.items():
        lines += [f'## {case}', '', '| method | cells | batch 1 median | converged batch | '
                  'converged median [IQR] |', '| --- | --- | --- | --- | --- |']
        for method, by_batch in methods.items():
            last = max(by_batch)
            q25, q50, q75 = np.percentile(by_batch[last], [25, 50, 75])
            lines.append(f'| {method} | {len(by_batch[last])} | '
                         f'{np.median(by_batch[min(by_batch)]):.4g} | {last} | '
                         f'{q50:.4g} [{q25:.4g}, {q75:.4g}] |')
        lines.append('')
    return '\n'.join(lines)


def write_report(out) -> list[Path]:
    folder = Path(out) / 'report'
    folder.mkdir(parents=True, exist_ok=True)
    cases = _cases(load_rows(out))
    if not cases:
        raise FileNotFoundError(f'{out}: no stored batches to report')
    paths = _figures(cases, folder)
    (folder / 'report.md').write_text('# Study report\n\nerror_norm per method and case '
                                      '(quartiles over the cells).\n\n'
                                      + markdown_tables(cases))
    return paths + [folder / 'report.md']


__all__ = ['write_report', 'markdown_tables', 'load_rows']
