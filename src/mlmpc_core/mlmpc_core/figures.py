"""PNG figures from a campaign output folder (matplotlib Agg, no display needed).

`case_study.make_figures` draws those of the folder's case study (CaseStudy.figures); the generic
ones, which a case study of the Eq. 7 form gets by default:

tracking.png   y, reference and u of selected batches (a grid)
error_norm.png ||e||_2 per batch (the paper's Fig. 16/17): measured, and true (noise-free)
d_hat.png      d_hat of selected batches against the plant's true reaction heat d
theta_hat.png  theta_hat per batch (mean, min..max band) against the plant's true theta
"""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .atomic import write_atomic  # noqa: E402
from .summary import load_campaign  # noqa: E402


def _selected(batches: list[int], chosen=None) -> list[int]:
    if chosen:
        return [b for b in chosen if b in batches]
    return sorted({b for b in (1, 2, max(batches)) if b in batches})


def save(fig, path: Path) -> Path:
    """Write the figure to `path` as PNG (atomically) and close it."""
    write_atomic(path, lambda fh: fig.savefig(fh, dpi=110, format='png'))
    plt.close(fig)
    return path


def plot_tracking(doc: dict, path: Path, batches=None) -> Path:
    trajs = doc['trajectories']
    sel = _selected(sorted(trajs), batches)
    n = len(sel)
    cols = min(3, n)
    rows = int(np.ceil(n / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.0 * rows), squeeze=False,
                             sharex=True, sharey=True)
    for ax, b in zip(axes.flat, sel):
        tr = trajs[b]
        t = tr['t']
        ax.plot(t, tr['reference'][:, 0], 'k--', lw=1.0, label='reference')
        ax.plot(t, tr['y'][:, 0], 'C0', lw=1.0, label='T (measured)')
        ax.step(t[:-1], tr['u'][:, 0], 'C3', where='post', lw=0.8, label='Tj')
        err = np.linalg.norm(tr['reference'] - tr['y'])
        ax.set_title(f'batch {b}  ||e||2={err:.2f}', fontsize=9)
        ax.grid(alpha=0.3)
    for ax in axes.flat[n:]:
        ax.set_visible(False)
    for ax in axes[-1]:
        ax.set_xlabel('t [min]')
    for ax in axes[:, 0]:
        ax.set_ylabel('[degC]')
    axes[0, 0].legend(fontsize=7, loc='lower right')
    fig.suptitle(f"tracking, method {doc['method']}")
    fig.tight_layout()
    return save(fig, path)


def error_norm_axes(ax, doc: dict) -> list[int]:
    """||e||2 per batch on a log axis: on the measured output (what the sensor saw) and,
    where the entries carry it, on the plant's true output (what the controller achieved)."""
    b = [e['batch'] for e in doc['batches']]
    en = [e['error_norm'] for e in doc['batches']]
    ax.plot(b, en, 'o-', label=f"{doc['method']} (measured y)")
    true = [e.get('error_norm_true') for e in doc['batches']]
    if any(v is not None for v in true):
        ax.plot(b, [np.nan if v is None else v for v in true], 's--', ms=4,
                label=f"{doc['method']} (true y)")
    ax.set_xlabel('batch')
    ax.set_ylabel('||e||2')
    ax.set_yscale('log')
    ax.set_xticks(b)
    ax.grid(alpha=0.3, which='both')
    ax.legend(fontsize=8)
    return b


def plot_error_norm(doc: dict, path: Path) -> Path:
    fig, ax = plt.subplots(figsize=(5.5, 3.6))
    error_norm_axes(ax, doc)
    ax.set_title('tracking error per batch')
    fig.tight_layout()
    return save(fig, path)


def plot_d_hat(doc: dict, path: Path, batches=None) -> Path:
    trajs = doc['trajectories']
    sel = _selected(sorted(trajs), batches)
    fig, ax = plt.subplots(figsize=(6.5, 3.8))
    for i, b in enumerate(sel):
        tr = trajs[b]
        t = tr['t'][:-1]
        ax.plot(t, tr['d_hat'], color=f'C{i}', lw=1.0, label=f'd_hat batch {b}')
        if 'd' in tr:
            ax.plot(t, tr['d'], color=f'C{i}', lw=0.8, ls=':', label=f'd true batch {b}')
    ax.set_xlabel('t [min]')
    ax.set_ylabel('d [K/min]')
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, ncol=2)
    ax.set_title(f"disturbance (reaction heat), method {doc['method']}")
    fig.tight_layout()
    return save(fig, path)


def plot_theta_hat(doc: dict, path: Path) -> Path:
    entries = doc['batches']
    b = np.array([e['batch'] for e in entries])
    mean = np.array([e['theta_hat']['mean'] for e in entries])
    lo = np.array([e['theta_hat']['min'] for e in entries])
    hi = np.array([e['theta_hat']['max'] for e in entries])
    fig, ax = plt.subplots(figsize=(5.5, 3.6))
    ax.fill_between(b, lo, hi, alpha=0.25, step='mid', label='theta_hat min..max')
    ax.plot(b, mean, 'o-', label='theta_hat mean')
    trajs = doc['trajectories']
    truth = [float(np.mean(trajs[x]['theta'])) if x in trajs and 'theta' in trajs[x]
             else np.nan for x in b]
    ax.plot(b, truth, 'k--s', ms=3, label='theta true')
    ax.set_yscale('log')
    ax.set_xticks(b)
    ax.set_xlabel('batch')
    ax.set_ylabel('theta [1/min]')
    ax.grid(alpha=0.3, which='both')
    ax.legend(fontsize=8)
    ax.set_title(f"parameter, method {doc['method']}")
    fig.tight_layout()
    return save(fig, path)


def generic_figures(doc: dict, out_dir: Path, batches=None) -> list[Path]:
    """error_norm.png, theta_hat.png and, with trajectories, tracking.png and d_hat.png."""
    out_dir = Path(out_dir)
    paths = [plot_error_norm(doc, out_dir / 'error_norm.png'),
             plot_theta_hat(doc, out_dir / 'theta_hat.png')]
    if doc['trajectories']:
        paths += [plot_tracking(doc, out_dir / 'tracking.png', batches),
                  plot_d_hat(doc, out_dir / 'd_hat.png', batches)]
    return paths
