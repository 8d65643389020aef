"""Campaign outputs: `summary.json` (one entry per batch) and `trajectories/batch_NNN.npz`.

Every file is written atomically (atomic.py), so a crash leaves either the previous
complete file or the new one, never half a file.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from .atomic import write_atomic, write_bytes
from .data import BatchData, ControlResult, LpvModel
from .trajectory_stats import median_p99

SUMMARY = 'summary.json'
TRAJ_DIR = 'trajectories'


def control_stats(results: list[ControlResult]) -> dict:
    """qp_solve_us {median, p99} and fallback_count of one batch, from its ControlResults
    (independent of how a controller's own stats() accumulates)."""
    return {'qp_solve_us': median_p99([r.solve_us for r in results]),
            'fallback_count': int(sum(bool(r.fallback) for r in results))}


def _stats(arr) -> dict:
    a = np.asarray(arr, dtype=float).reshape(-1)
    return {'mean': float(np.mean(a)), 'min': float(np.min(a)), 'max': float(np.max(a)),
            'first': float(a[0]), 'last': float(a[-1])}


def error_norm_true(data: BatchData, y_true) -> float | None:
    """||r - y||2 on the plant's true (noise-free) output, (K+1, ny) like data.y; None
    when the plant did not report it. For figures and summaries, never for a learner."""
    if y_true is None:
        return None
    y = np.asarray(y_true, dtype=float).reshape(np.shape(data.y))
    return float(np.linalg.norm(np.asarray(data.reference, float) - y))


def batch_entry(data: BatchData, model: LpvModel, ctrl_stats: dict, method: str,
                extra: dict | None = None, y_true=None) -> dict:
    """The summary.json entry of one finished batch; the ROS campaign builds the same.
    y_true: the plant's true output (truth['y']), for error_norm_true."""
    entry = {
        'batch': int(data.batch),
        'method': method,
        'error_norm': data.error_norm(),
        'error_norm_true': error_norm_true(data, y_true),
        'samples': int(data.n_samples),
        'qp_solve_us': dict(ctrl_stats.get('qp_solve_us', {'median': None, 'p99': None})),
        'fallback_count': int(ctrl_stats.get('fallback_count', 0)),
        'theta_hat': _stats(model.theta_hat),
        'd_hat': _stats(model.d_hat),
        'theta_known': bool(model.theta_known),
    }
    if model.b_hat is not None:
        entry['b_hat'] = _stats(model.b_hat)
    if extra:
        entry.update(jsonable(extra))
    return entry


def jsonable(obj):
    """numpy scalars/arrays and int-keyed dicts -> plain JSON types; NaN/inf -> None."""
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return jsonable(obj.tolist())
    if isinstance(obj, (np.bool_, bool)):
        return bool(obj)
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        f = float(obj)
        return f if math.isfinite(f) else None
    return obj


def write_summary(out_dir, cfg, method: str, entries: list[dict], extra: dict | None = None):
    doc = {'method': method, 'config': jsonable(cfg.to_dict()), 'batches': jsonable(entries)}
    if extra:
        doc.update(jsonable(extra))
    text = json.dumps(doc, indent=1, allow_nan=False).encode()
    write_bytes(Path(out_dir) / SUMMARY, text)


def trajectory_path(out_dir, batch: int) -> Path:
    return Path(out_dir) / TRAJ_DIR / f'batch_{int(batch):03d}.npz'


def write_trajectory(out_dir, data: BatchData, model: LpvModel, results: list[ControlResult],
                     truth: dict | None = None) -> Path:
    """t, y, x, u, reference, theta_hat, d_hat (+ u_ff, b_hat), per-sample solve_us /
    fallback, and the plant truth theta, d, x_true, y_true (figures only)."""
    arrays = {
        'batch': np.int64(data.batch), 'dt': np.float64(data.dt),
        't': np.asarray(data.t, float), 'y': np.asarray(data.y, float),
        'x': np.asarray(data.x, float), 'u': np.asarray(data.u, float),
        'reference': np.asarray(data.reference, float),
        'theta_hat': np.asarray(model.theta_hat, float), 'd_hat': np.asarray(model.d_hat, float),
        'theta_known': np.bool_(model.theta_known),
        'solve_us': np.array([r.solve_us for r in results], float),
        'fallback': np.array([bool(r.fallback) for r in results], bool),
    }
    if model.u_ff is not None:
        arrays['u_ff'] = np.asarray(model.u_ff, float)
    if model.b_hat is not None:
        arrays['b_hat'] = np.asarray(model.b_hat, float)
    if truth:
        K = data.n_samples
        arrays['theta'] = np.broadcast_to(np.asarray(truth['theta'], float), (K,)).copy()
        if truth.get('d') is not None:
            arrays['d'] = np.asarray(truth['d'], float)
        if truth.get('x') is not None:
            arrays['x_true'] = np.asarray(truth['x'], float)
        if truth.get('y') is not None:
            arrays['y_true'] = np.asarray(truth['y'], float)
        for name, value in (truth.get('arrays') or {}).items():  # RBD: the plant's own terms
            arrays[f'true_{name}'] = np.asarray(value, float)
    path = trajectory_path(out_dir, data.batch)
    write_atomic(path, lambda fh: np.savez_compressed(fh, **arrays))
    return path


def load_trajectory(out_dir, batch: int) -> dict:
    with np.load(trajectory_path(out_dir, batch)) as npz:
        return {k: npz[k] for k in npz.files}


def load_campaign(out_dir, trajectories: bool = True) -> dict:
    """{'method', 'config', 'batches': [entries], 'trajectories': {batch: arrays}}."""
    out_dir = Path(out_dir)
    doc = json.loads((out_dir / SUMMARY).read_text())
    doc['trajectories'] = {}
    if trajectories:
        for entry in doc['batches']:
            path = trajectory_path(out_dir, entry['batch'])
            if path.is_file():
                doc['trajectories'][entry['batch']] = load_trajectory(out_dir, entry['batch'])
    return doc


def error_norms(doc: dict) -> list[float]:
    return [e['error_norm'] for e in doc['batches']]
