"""Batch 1 of a fresh campaign with `learner.warm_start`: another unit's last model and
MPC memory, read the way this learner picks up its own campaign (recovery.recover), so a
warm start and a resume restore the memory by one mechanism. No rclpy.

A source with batch logs (a graph campaign) is read from its finished batch_NNN.mcap;
one without (an offline campaign) from its summary and trajectories
(mlmpc_core.warm_start). The source folder is never written: recover() runs on a
temporary folder of links to its finished logs, so a source still running (its
batch_NNN.mcap.tmp) is left alone.
"""
from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

import numpy as np

from mlmpc_core.summary import SUMMARY
from mlmpc_core.warm_start import (WarmStartError, candidate_from, load_offline, pick_batch,
                                   source_config, source_spec)
from mlmpc_learner.recovery import batch_log_path, recover

__all__ = ['batch1_candidate', 'warm_start_for', 'WarmStartError']


def finished_logs(folder: Path) -> list[int]:
    """Batches 1..n with a finished log (what recover() walks)."""
    done, batch = [], 1
    while batch_log_path(folder, batch).is_file():
        done.append(batch)
        batch += 1
    return done


def from_logs(cfg, folder: Path, pinned: int | None):
    src_cfg = source_config(folder, cfg)
    batch = pick_batch(finished_logs(folder), pinned, folder)
    with tempfile.TemporaryDirectory(prefix='warm_start_') as view:
        for b in range(1, batch + 1):
            os.symlink(batch_log_path(folder, b).resolve(), batch_log_path(view, b))
        if (folder / SUMMARY).is_file():
            os.symlink((folder / SUMMARY).resolve(), Path(view) / SUMMARY)
        try:
            standing = recover(view, src_cfg)
        except Exception as exc:  # a log that cannot be read back is a refusal, not a crash
            raise WarmStartError(f'{folder}: its batch logs cannot be read back: '
                                 f'{type(exc).__name__}: {exc}') from None
    source = {'dir': str(folder.resolve()), 'batch': batch,
              'read': batch_log_path(folder, batch).name}
    campaign = folder / 'campaign.json'
    if campaign.is_file():
        source['campaign_id'] = json.loads(campaign.read_text()).get('campaign_id')
    return candidate_from(cfg, src_cfg, standing.last_data, standing.ran_on, source)


def warm_start_for(cfg):
    """The WarmStart of `cfg`'s learner.warm_start (None without one); WarmStartError
    with the reason when the source does not fit. A launcher can call it before it
    starts any node."""
    value = cfg.learner.warm_start
    if value is None:
        return None
    folder, pinned = source_spec(value)
    if not folder.is_dir():
        raise WarmStartError(f'learner.warm_start: {folder} is not a folder')
    return from_logs(cfg, folder, pinned) if finished_logs(folder) else load_offline(cfg)


def batch1_candidate(cfg, initial):
    """(model, u_prev, source) for batch 1 of a fresh campaign, for the learner node.

    Without learner.warm_start: the estimator's `initial` model, u_init and None. With
    it: the source's last model and applied u, and the description the summary records
    for batch 1. A source that does not fit ends the node (SystemExit) with the reason."""
    try:
        ws = warm_start_for(cfg)
    except WarmStartError as exc:
        raise SystemExit(f'learner: learner.warm_start refused: {exc}') from None
    if ws is None:
        return initial, np.full(cfg.n_samples, float(cfg.mpc.u_init)), None
    return ws.model, ws.u_prev, ws.source
