"""Finished batches as the screen shows them, read from the campaign folder: which batch
logs are there, their summary entries, and one batch's tracking figure from its MCAP
(mlmpc_learner.bag.read_batch_log + mlmpc_learner.log_tools.batch_from_log, the same
reading the learner and the offline tools do). No rclpy."""
from __future__ import annotations

import json
import re
import threading
from pathlib import Path

import numpy as np

from mlmpc_learner.bag import BatchLogError, read_batch_log
from mlmpc_learner.log_tools import batch_from_log

FINISHED = re.compile(r'^batch_(\d{3})\.mcap$')


def _clean(a) -> list:
    return [float(v) if np.isfinite(v) else None for v in np.asarray(a, float).reshape(-1)]


class BatchLogs:
    def __init__(self, out_dir, cfg):
        self.out_dir = Path(out_dir) if out_dir else None
        self.cfg = cfg
        self._cache: dict[int, tuple[float, dict]] = {}  # batch -> (mtime, figure)
        self._summary = (None, [])  # (mtime, entries)
        self._lock = threading.Lock()

    def finished(self) -> list[int]:
        """Batches whose finished log (batch_NNN.mcap, renamed into place once whole) is
        in the folder."""
        if self.out_dir is None or not self.out_dir.is_dir():
            return []
        return sorted(int(m.group(1)) for p in self.out_dir.iterdir()
                      if (m := FINISHED.match(p.name)))

    def summary_entries(self) -> list[dict]:
        """summary.json's entries (re-read only when the file changed)."""
        if self.out_dir is None:
            return []
        path = self.out_dir / 'summary.json'
        try:
            mtime = path.stat().st_mtime
        except OSError:
            return []
        if mtime != self._summary[0]:
            try:
                self._summary = (mtime, json.loads(path.read_text()).get('batches', []))
            except (OSError, ValueError):
                return self._summary[1]  # written right now: the last good read
        return self._summary[1]

    def figure(self, batch: int) -> dict:
        """{'batch', 't', 'y', 'u', 'reference', 'u_min', 'u_max', 'error_norm'} of a
        finished batch, from its log; KeyError if there is none, ValueError if it cannot
        be read."""
        if self.out_dir is None:
            raise KeyError('no out_dir: the screen was started without a campaign folder')
        path = self.out_dir / f'batch_{int(batch):03d}.mcap'
        try:
            mtime = path.stat().st_mtime
        except OSError:
            raise KeyError(f'{path.name}: no finished log of batch {batch}') from None
        with self._lock:
            hit = self._cache.get(int(batch))
            if hit is not None and hit[0] == mtime:
                return hit[1]
            try:
                data, results, _ = batch_from_log(read_batch_log(path), self.cfg, int(batch))
            except (BatchLogError, ValueError, KeyError) as exc:
                raise ValueError(f'{path.name}: {exc}') from None
            m = self.cfg.mpc
            n = len(data.t)
            first = lambda a, rows: np.asarray(a, float).reshape(rows, -1)[:, 0]  # noqa: E731
            fig = {'batch': int(batch), 'log': path.name, 't': _clean(data.t),
                   'y': _clean(first(data.y, n)), 'reference': _clean(first(data.reference, n)),
                   'u': _clean(first(data.u, n - 1)), 'u_min': float(m.u_min),
                   'u_max': float(m.u_max), 'error_norm': float(data.error_norm()),
                   'held': [k for k, r in enumerate(results) if r.status in ('held',
                                                                            'rejected')]}
            self._cache[int(batch)] = (mtime, fig)
            return fig
