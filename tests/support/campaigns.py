"""Runs that several tests (and test files) read: each computed once per test run.

The `shared` fixture (session scope) computes a run the first time a test asks for it and
keeps it under the run's temporary root, which every xdist worker of the run sees; a file
lock per run makes a second worker wait for the first rather than compute it again.

- `shared.campaign(config, *overrides)`: `run_offline` on `load_config(config, overrides)`,
  as (its output folder, its summary entries as summary.json has them). Read the folder,
  never write into it.
- `shared.rbd_open_loop_batch()`: one noise-free RBD batch on the optimal Q profile;
  each call returns a copy of its own (tests change the plant's column).
"""
from __future__ import annotations

import fcntl
import hashlib
import json
import os
import pickle
import shutil
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest

from mlmpc_core.campaign import run_offline
from mlmpc_core.config import load_config

ROOT = Path(__file__).resolve().parents[2]
RBD_CONFIG = ROOT / 'config' / 'rbd_m1.yaml'
DONE = '.complete'


class SharedRuns:
    def __init__(self, root: Path):
        self.root = root
        self.root.mkdir(parents=True, exist_ok=True)
        self._campaigns: dict[str, tuple[Path, list[dict]]] = {}

    @contextmanager
    def _locked(self, key: str):
        with open(self.root / f'{key}.lock', 'a') as fh:
            fcntl.flock(fh, fcntl.LOCK_EX)
            try:
                yield
            finally:
                fcntl.flock(fh, fcntl.LOCK_UN)

    def campaign(self, config=None, *overrides: str) -> tuple[Path, list[dict]]:
        key = _key('campaign', str(config) if config is not None else None, overrides)
        if key not in self._campaigns:
            out = self.root / key
            with self._locked(key):
                if not (out / DONE).is_file():
                    shutil.rmtree(out, ignore_errors=True)  # left by a run that failed
                    run_offline(load_config(config, list(overrides)), out)
                    (out / DONE).touch()
            entries = json.loads((out / 'summary.json').read_text())['batches']
            self._campaigns[key] = (out, entries)
        return self._campaigns[key]

    def errors(self, config=None, *overrides: str) -> list[float]:
        """The campaign's error_norm per batch."""
        return [e['error_norm'] for e in self.campaign(config, *overrides)[1]]

    def _pickled(self, name: str, compute):
        path = self.root / f'{name}.pickle'
        with self._locked(name):
            if not path.is_file():
                blob = pickle.dumps(compute())
                path.with_suffix('.tmp').write_bytes(blob)
                os.replace(path.with_suffix('.tmp'), path)
        return pickle.loads(path.read_bytes())

    def rbd_open_loop_batch(self) -> dict:
        """{'plant', 'ms', 'Q'}: the plant after one batch (its `_Y`, `col`, `truth(1)`),
        its measurements, and Q, the reference's profile at the sample midpoints."""
        return self._pickled('rbd_open_loop_batch', _rbd_open_loop_batch)


def _rbd_open_loop_batch() -> dict:
    from mlmpc_core.cases.rbd.reference import load_reference
    from mlmpc_core.plants import make_plant
    plant = make_plant(load_config(RBD_CONFIG, ['rbd.noise_std=0.0']))
    ref = load_reference()
    Q = np.interp((np.arange(plant.n_samples) + 0.5) * plant.dt_s, ref['t_s'][:-1], ref['Q'])
    ms = [plant.start_batch(1)]
    for k in range(plant.n_samples):
        ms.append(plant.step([Q[k]]))
    return {'plant': plant, 'ms': ms, 'Q': Q}


def _key(*parts) -> str:
    return hashlib.sha256(json.dumps(parts, default=list).encode()).hexdigest()[:20]


@pytest.fixture(scope='session')
def shared(tmp_path_factory) -> SharedRuns:
    base = tmp_path_factory.getbasetemp()
    # an xdist worker's base is <run>/popen-gwN: the run's root is its parent
    run_root = base.parent if os.environ.get('PYTEST_XDIST_WORKER') else base
    return SharedRuns(run_root / 'shared_runs')
