"""Warm start: batch 1 of a new unit runs on another unit's last model and on its MPC
batch-to-batch memory (the input its last batch applied), `learner.warm_start`.

The model is what the source's learner would hand its own next batch: the source's
estimator (its config) run on its last complete batch and on the model that batch ran
on, exactly as a resumed learner rebuilds its candidate. The memory is that batch's
applied u; the MPC takes delta u as its first difference (MlMpc.set_memory). Without the
memory batch 1 stays bound by the Delta u constraint around u_prev = u_init.

The new unit's own config judges the result: a source of another case study or sample
grid, a model outside the new unit's bounds or a memory outside its input range is
refused with the reason (WarmStartError), before anything runs.

`learner.warm_start` is a folder, or {dir: FOLDER, batch: N} to pin the source batch
(a source still running moves on; a learner restarted in batch 1 must find the same).
This module reads offline folders (summary.json + trajectories/batch_NNN.npz); the
learner node reads a graph folder's batch logs (mlmpc_learner.warm_start) and hands the
result to `candidate_from` here, so both check and describe it the same way.
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .config import ConfigError, read_yaml, settings_from
from .data import BatchData, LpvModel
from .model_check import memory_rejection, model_rejection
from .summary import SUMMARY, trajectory_path

CONFIG = 'config.yaml'


class WarmStartError(ValueError):
    """The source cannot start this unit; the message says why."""


@dataclass
class WarmStart:
    model: LpvModel  # for batch 1 of the new unit
    u_prev: np.ndarray  # (K,) the source's last applied input: the MPC's memory
    source: dict  # what the summary records about where both came from


def source_spec(value) -> tuple[Path, int | None]:
    """(folder, pinned batch or None) of a `learner.warm_start` value."""
    if isinstance(value, (str, Path)):
        return Path(value).expanduser(), None
    if hasattr(value, 'keys') and set(value) <= {'dir', 'batch'} and 'dir' in value:
        batch = value.get('batch')
        return Path(str(value['dir'])).expanduser(), None if batch is None else int(batch)
    raise WarmStartError(f'learner.warm_start must be a folder or {{dir, batch}}, got {value!r}')


def source_config(folder: Path, cfg):
    """The source's config (its config.yaml, else the one in summary.json), refused if it
    cannot start a unit of config `cfg`."""
    folder = Path(folder)
    if (folder / CONFIG).is_file():
        raw, where = read_yaml((folder / CONFIG).read_text()), CONFIG
    elif (folder / SUMMARY).is_file():
        raw, where = json.loads((folder / SUMMARY).read_text()).get('config'), SUMMARY
    else:
        raise WarmStartError(f'{folder} holds no campaign (no {CONFIG}, no {SUMMARY})')
    if not isinstance(raw, dict):
        raise WarmStartError(f'{folder / where}: no config in it')
    try:
        src = settings_from(raw)
    except ConfigError as exc:
        raise WarmStartError(f'{folder / where}: its config is not usable here: {exc}') from None
    reason = fit_rejection(src, cfg)
    if reason:
        raise WarmStartError(f'{folder}: {reason}')
    return src


def fit_rejection(src_cfg, cfg) -> str:
    """Why a source of config src_cfg cannot start a unit of config cfg, or ''."""
    a, b = src_cfg.plant, cfg.plant
    if a.kind != b.kind:
        return (f'the source is another case study (plant.kind {a.kind!r}, '
                f'this unit {b.kind!r})')
    if src_cfg.n_samples != cfg.n_samples:
        return (f'the source has {src_cfg.n_samples} samples per batch, '
                f'this unit {cfg.n_samples}')
    if abs(float(a.dt) - float(b.dt)) > 1e-12 * float(b.dt):
        return f'the source samples every {a.dt:g} min, this unit every {b.dt:g} min'
    return ''


def finished_offline(folder: Path) -> list[int]:
    """Batches of an offline folder with a summary entry and a trajectory file."""
    path = Path(folder) / SUMMARY
    if not path.is_file():
        return []
    done = {int(e['batch']) for e in json.loads(path.read_text()).get('batches', [])}
    return sorted(b for b in done if trajectory_path(folder, b).is_file())


def offline_batch(folder: Path, batch: int, src_cfg) -> tuple[BatchData, LpvModel]:
    """(the batch as the source's learner saw it, the model it ran on) from its .npz."""
    from .summary import load_trajectory
    tr = load_trajectory(folder, batch)
    K = src_cfg.n_samples
    data = BatchData(batch=int(batch), dt=float(tr['dt']), t=tr['t'], y=tr['y'], x=tr['x'],
                     u=tr['u'], reference=tr['reference'])
    if data.u.shape[0] != K:
        raise WarmStartError(f'{trajectory_path(folder, batch)}: {data.u.shape[0]} inputs, '
                             f'its config says {K}')
    model = LpvModel(batch=int(batch), theta_hat=tr['theta_hat'], d_hat=tr['d_hat'],
                     theta_known=bool(tr['theta_known']), u_ff=tr.get('u_ff'),
                     b_hat=tr.get('b_hat'))
    return data, model


def candidate_from(cfg, src_cfg, data: BatchData, ran_on: LpvModel,
                   source: dict) -> WarmStart:
    """The source's estimate after `data` (its last batch) and its applied u, checked
    against this unit's config."""
    from .methods import make_learner
    reason = fit_rejection(src_cfg, cfg)
    if reason:
        raise WarmStartError(f"{source['dir']}: {reason}")
    try:
        model = make_learner(src_cfg).update(data, ran_on)
    except Exception as exc:  # the source's estimator refused its own batch
        raise WarmStartError(f"{source['dir']}: the source's estimator failed on batch "
                             f"{data.batch}: {type(exc).__name__}: {exc}") from None
    model = model.copy(batch=1)
    u_prev = np.asarray(data.u, dtype=float)[:, 0].copy()
    reason = model_rejection(model, cfg, 1) or memory_rejection(u_prev, cfg)
    if reason:
        raise WarmStartError(f"{source['dir']}: the source's model or memory fails this "
                             f'unit\'s checks: {reason}')
    source = {**source, 'method': src_cfg.learner.method,
              'model_theta_hat_mean': float(np.mean(model.theta_hat)),
              'u_prev_mean': float(np.mean(u_prev))}
    return WarmStart(model=model, u_prev=u_prev, source=source)


def pick_batch(done: list[int], pinned: int | None, folder: Path) -> int:
    if not done:
        raise WarmStartError(f'{folder}: no finished batch to start from')
    if pinned is None:
        return done[-1]
    if pinned not in done:
        raise WarmStartError(f'{folder}: batch {pinned} is not finished there '
                             f'(finished: {done[0]}..{done[-1]})')
    return pinned


def load_offline(cfg) -> WarmStart:
    """Warm start of `cfg` from an offline (or any) folder's summary and trajectories."""
    folder, pinned = source_spec(cfg.learner.warm_start)
    if not folder.is_dir():
        raise WarmStartError(f'learner.warm_start: {folder} is not a folder')
    src_cfg = source_config(folder, cfg)
    batch = pick_batch(finished_offline(folder), pinned, folder)
    data, ran_on = offline_batch(folder, batch, src_cfg)
    source = {'dir': str(folder.resolve()), 'batch': batch,
              'read': str(trajectory_path(folder, batch).relative_to(folder))}
    return candidate_from(cfg, src_cfg, data, ran_on, source)
