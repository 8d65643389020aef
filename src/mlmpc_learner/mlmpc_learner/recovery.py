"""Where a campaign stands, rebuilt from its run folder: the learner does this at every
start, so a replaced learner and `mlmpc-campaign --resume` pick the campaign up the same
way. No rclpy.

The folder holds `batch_NNN.mcap` for every finished batch, `summary.json`, and for a run
cut short (the plant died, the learner was stopped or killed) its log: `batch_NNN.mcap.tmp`
while it is written, then `batch_NNN.attemptA.incomplete.mcap` once set aside. A batch
whose log is not finished runs again as its next attempt.
"""
from __future__ import annotations

import json
import os
import re
from dataclasses import dataclass, field
from pathlib import Path

from mlmpc_core.data import BatchData, LpvModel
from mlmpc_core.summary import SUMMARY, batch_entry, control_stats
from mlmpc_learner.bag import BatchLogError, read_batch_log, salvage_log
from mlmpc_learner.log_tools import batch_from_log, model_from_log


def batch_log_path(out_dir, batch: int) -> Path:
    return Path(out_dir) / f'batch_{int(batch):03d}.mcap'


def attempt_log_path(out_dir, batch: int, attempt: int) -> Path:
    return Path(out_dir) / f'batch_{int(batch):03d}.attempt{int(attempt)}.incomplete.mcap'


def attempts_recorded(out_dir, batch: int) -> list[Path]:
    pattern = re.compile(rf'batch_{int(batch):03d}\.attempt(\d+)\.incomplete\.mcap(\.tmp)?')
    return sorted(p for p in Path(out_dir).iterdir() if pattern.fullmatch(p.name))


def next_attempt_path(out_dir, batch: int) -> Path:
    """Where the next attempt of `batch` to be set aside goes."""
    return attempt_log_path(out_dir, batch, len(attempts_recorded(out_dir, batch)) + 1)


def shelve_attempt(tmp_path, out_dir, batch: int) -> Path:
    """Set a run's unfinished log aside as the batch's next aborted attempt.

    A log finished by a clean stop (marked incomplete) is moved as it is; one cut by a
    kill is salvaged (its complete chunks); one with nothing to salvage keeps its bytes
    under the attempt's name + '.tmp'."""
    tmp_path = Path(tmp_path)
    dest = next_attempt_path(out_dir, batch)
    try:
        read_batch_log(tmp_path)
    except BatchLogError:
        try:
            salvage_log(tmp_path, out=dest)
            tmp_path.unlink()
            return dest
        except BatchLogError:
            dest = dest.with_name(dest.name + '.tmp')
    os.replace(tmp_path, dest)
    return dest


@dataclass
class Standing:
    next_batch: int                   # the batch to run next (B + 1: the campaign is done)
    next_attempt: int                 # its attempt
    entries: list[dict]               # summary entries of the finished batches
    ran_on: LpvModel | None = None    # the model the last finished batch ran on
    last_data: BatchData | None = None  # that batch, as recorded
    notes: list[str] = field(default_factory=list)  # what the recovery did


def recover(out_dir, cfg) -> Standing:
    """Rebuild the campaign's standing from `out_dir`; a folder without logs is batch 1."""
    out_dir = Path(out_dir)
    notes: list[str] = []
    summary = out_dir / SUMMARY
    entries = {}
    if summary.is_file():
        entries = {int(e['batch']): e for e in json.loads(summary.read_text())['batches']}
    ran_on, data, batch = None, None, 1
    while batch_log_path(out_dir, batch).is_file():
        log = read_batch_log(batch_log_path(out_dir, batch))
        data, results, _ = batch_from_log(log, cfg, batch)
        ran_on = model_from_log(log, batch, ran_on)
        if ran_on is None:
            raise BatchLogError(f'{batch_log_path(out_dir, batch)}: no /learner/model, so '
                                'the model the batch ran on is unknown')
        if batch not in entries:  # the learner stopped between the log and the summary
            entries[batch] = batch_entry(data, ran_on, control_stats(results),
                                         cfg.learner.method,
                                         {'log': batch_log_path(out_dir, batch).name,
                                          'faults': [{'kind': 'entry_rebuilt_from_log'}]})
            notes.append(f'batch {batch}: summary entry rebuilt from its log')
        batch += 1
    # only a batch's log in progress: an attempt set aside with nothing to salvage keeps
    # its bytes as batch_NNN.attemptA.incomplete.mcap.tmp and must stay where it is
    for tmp in sorted(p for p in out_dir.glob('batch_*.mcap.tmp')
                      if re.fullmatch(r'batch_\d+\.mcap\.tmp', p.name)):
        cut = int(re.match(r'batch_(\d+)', tmp.name).group(1))
        dest = shelve_attempt(tmp, out_dir, cut)
        notes.append(f'{tmp.name}: unfinished log set aside as {dest.name}')
    done = [entries[b] for b in sorted(entries) if b < batch]
    return Standing(next_batch=batch, next_attempt=len(attempts_recorded(out_dir, batch)) + 1,
                    entries=done, ran_on=ran_on, last_data=data, notes=notes)
