"""Running a study's cells as Dask tasks: on a LocalCluster sized to the machine, or on the
cluster of `--scheduler tcp://HOST:8786`.

Each task runs the cell's campaign as `run_campaign.py --offline` does (run_offline on
the cell's checked settings) in OUT/cells/KEY/, then stores its rows. The cell's seed is
in its config, from the study file: no worker draws anything, so a cell gives the same
numbers on any worker, in any order. A finished cell (stored) is skipped; a failed one
keeps its error and traceback in OUT/failed/KEY.json and is run again with retry_failed.
A cell that starts warm from a source cell (sources.py) is a task that takes the source's
task's result: Dask runs it once the source is stored, on any worker.
"""
from __future__ import annotations

import copy
import json
import os
import shutil
import socket
import subprocess
import sys
import time
import traceback
from contextlib import contextmanager
from pathlib import Path

from mlmpc_core.atomic import write_bytes

from . import store
from .sources import CELLS, ROLE
from .study_file import SOURCE_CELL, Study, cell_key

FAILED = 'failed'


def _write_json(path: Path, doc) -> None:
    write_bytes(path, json.dumps(doc, indent=1, sort_keys=True, default=str).encode())


class ClusterLost(RuntimeError):
    """The scheduler went away mid-study; the cells stored so far stay."""

    def __str__(self):
        return (f'lost the Dask scheduler {self.args[0]}: the cells finished so far are '
                'stored; run the same command again to resume')


def failures(out) -> dict:
    """key -> failure record of the cells that failed and were not run since."""
    root = Path(out) / FAILED
    if not root.is_dir():
        return {}
    return {p.stem: json.loads(p.read_text()) for p in root.glob('*.json')}


def cell_spec(study: Study, cell, out) -> dict:
    """What a worker needs of a cell (or of a source cell): plain data only, so any
    worker can run it."""
    values, types = dict(cell.values), study.column_types()
    if cell.role == ROLE:
        types = {ROLE: 'str'}
    elif study.sources:
        values[SOURCE_CELL] = cell.needs
    return {'key': cell.key, 'values': values, 'config': cell.config,
            'mode': study.mode, 'types': types, 'needs': cell.needs, 'role': cell.role,
            'trajectories': study.trajectories, 'out': str(Path(out).resolve())}


def _run_graph(cfg, cell_dir: Path) -> list[dict]:
    """mode: graph: the node graph in a ROS domain of its own (mlmpc-campaign, the
    installed command: a worker needs the built workspace, not a checkout)."""
    import yaml
    from domain_coordinator import domain_id
    config = cell_dir.parent / f'.{cell_dir.name}.yaml'
    config.write_text(yaml.safe_dump(cfg.to_dict(), sort_keys=False))
    with domain_id() as domain:
        env = {**os.environ, 'ROS_DOMAIN_ID': str(domain)}
        proc = subprocess.run([sys.executable, '-m', 'mlmpc_cli.campaign',
                               '--config', str(config), '--force', '--out', str(cell_dir)],
                              env=env, capture_output=True, text=True)
    config.unlink()
    if proc.returncode != 0:
        raise RuntimeError(f'mlmpc-campaign exit {proc.returncode}: {proc.stderr[-2000:]}')
    return json.loads((cell_dir / 'summary.json').read_text())['batches']


def _check_one_blas_thread() -> None:
    """OpenBLAS's thread count changes the last bits of a campaign's numbers; Dask's
    nanny starts every worker with one (distributed.nanny.pre-spawn-environ)."""
    if os.environ.get('OPENBLAS_NUM_THREADS') != '1' and \
            os.environ.get('OMP_NUM_THREADS') != '1':
        raise RuntimeError('this worker runs BLAS on more than one thread (OMP_NUM_THREADS '
                           'is not 1): its numbers would differ in the last bits; start '
                           'workers with their nanny (the default)')


def _worker_address() -> str | None:
    from distributed import get_worker
    try:
        return get_worker().address
    except ValueError:  # called outside a worker
        return None


def _config(spec: dict, out: Path):
    """The cell's checked settings; a warm start on a source gets its folder's path here
    (the config names it relative to the study folder)."""
    from mlmpc_core.config import settings_from
    cfg = settings_from(spec['config'])
    if cell_key(cfg.to_dict(), spec['mode'], role=spec['role']) != spec['key']:
        raise RuntimeError('this worker resolves the cell to another config or runs '
                           'another project version than the study')
    if not spec['needs']:
        return cfg
    if not store.is_stored(out, spec['needs'], store.SOURCES):
        raise RuntimeError(f"its source cell {spec['needs']} is not stored (it failed "
                           'before: --retry-failed runs it again)')
    config = copy.deepcopy(spec['config'])
    warm = config['learner']['warm_start']
    warm['dir'] = str(out / warm['dir'])
    return settings_from(config)


def run_cell(spec: dict, source: dict | None = None) -> dict:
    """The Dask task of one cell: its campaign, then its rows into the store. Errors are
    returned, not raised, so they are recorded with their traceback. source: the result
    of the source cell's task, when that ran in this study run."""
    from mlmpc_core.campaign import run_offline

    started = time.perf_counter()
    key, out = spec['key'], Path(spec['out'])
    table = store.SOURCES if spec['role'] else store.BATCHES
    where = {'key': key, 'worker': f'{socket.gethostname()}:{os.getpid()}'}
    if store.is_stored(out, key, table):
        # run again by Dask after its worker died: a source's folder may be being read
        return {**where, 'ok': True, 'stored': False, 'seconds': 0.0}
    if source is not None and not source['ok']:
        return {**where, 'ok': False, 'traceback': '', 'seconds': 0.0,
                'error': f"its source cell {spec['needs']} failed: {source['error']}"}
    try:
        _check_one_blas_thread()
        cfg = _config(spec, out)
        cell_dir = out / CELLS / key
        shutil.rmtree(cell_dir, ignore_errors=True)  # a run cut before it was stored
        cell_dir.mkdir(parents=True)
        _write_json(cell_dir / 'cell.json', {'key': key, 'values': spec['values'],
                                             'worker': _worker_address()})
        if spec['mode'] == 'graph':
            entries = _run_graph(cfg, cell_dir)
        else:
            entries = run_offline(cfg, cell_dir)
        batches = store.batch_table(entries, key, spec['values'], spec['types'])
        traj = None
        if spec['trajectories']:
            traj = store.trajectory_table(
                sorted((cell_dir / 'trajectories').glob('batch_*.npz')), key)
        stored = store.write_cell(out, key, batches, traj, table=table)
        return {**where, 'ok': True, 'stored': stored,
                'seconds': time.perf_counter() - started}
    except Exception as exc:  # recorded as a failed cell, the study goes on
        return {**where, 'ok': False, 'error': f'{type(exc).__name__}: {exc}',
                'traceback': traceback.format_exc(),
                'seconds': time.perf_counter() - started}


@contextmanager
def dask_client(scheduler: str | None = None, workers: int | None = None):
    """A client of the cluster at `scheduler`, or of a LocalCluster of `workers` processes
    (default: one per core) with one thread each, on 127.0.0.1 and no dashboard."""
    from dask.distributed import Client, LocalCluster
    if scheduler:
        with Client(scheduler) as client:
            yield client
        return
    n = workers or os.cpu_count() or 1
    with LocalCluster(n_workers=n, threads_per_worker=1, processes=True, host='127.0.0.1',
                      dashboard_address=None) as cluster, Client(cluster) as client:
        yield client


class Progress:
    """done / running / failed and the ETA, on a tqdm bar."""

    def __init__(self, total: int, client, enabled: bool = True):
        from tqdm import tqdm
        self.client, self.done, self.failed = client, 0, 0
        self.threads = client.nthreads()
        self.bar = tqdm(total=total, unit='cell', disable=not enabled, file=sys.stderr,
                        dynamic_ncols=True)

    def update(self, ok: bool) -> None:
        self.done += ok
        self.failed += not ok
        # processing counts tasks queued on a worker too; at most one runs per thread
        running = sum(min(len(tasks), self.threads.get(w, 1))
                      for w, tasks in self.client.processing().items())
        self.bar.set_postfix_str(f'done {self.done} running {running} failed {self.failed}',
                                 refresh=False)
        self.bar.update(1)

    def close(self) -> None:
        self.bar.close()


def run_cells(client, specs: list[dict], record, progress: bool = True) -> list[dict]:
    """Submit every spec as a task keyed by its cell, a cell after the source cell it
    needs when that is in specs too; record(result) as each ends."""
    from dask.distributed import as_completed
    by_key, futures = {}, {}
    for spec in sorted(specs, key=lambda s: s['role'] is None):  # sources first
        needed = [by_key[spec['needs']]] if spec['needs'] in by_key else []
        future = client.submit(run_cell, spec, *needed, key=f'cell-{spec["key"]}',
                               pure=False)
        by_key[spec['key']] = future
        futures[future] = spec['key']
    bar = Progress(len(futures), client, progress)
    results = []
    try:
        for future in as_completed(futures):
            if future.status == 'cancelled':  # the client lost its scheduler
                raise ClusterLost(client.scheduler.address)
            if future.status == 'finished':
                result = future.result()
            else:  # the task itself erred: the workers that ran it died (KilledWorker)
                exc = future.exception()
                result = {'key': futures[future], 'ok': False,
                          'error': f'{type(exc).__name__}: {exc}',
                          'traceback': ''.join(traceback.format_exception(exc))}
            record(result)
            results.append(result)
            bar.update(result['ok'])
    except OSError as exc:  # no scheduler to reconnect to
        raise ClusterLost(f'{client.scheduler.address} ({exc})') from None
    finally:
        bar.close()
    return results


def run_study(study: Study, out, scheduler: str | None = None, workers: int | None = None,
              retry_failed: bool = False, progress: bool = True, say=print,
              client=None) -> dict:
    """Run the cells of `study` not yet stored in `out`; returns the counts. client: a
    Dask client to use (else one of `scheduler`, or of a LocalCluster)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    if study.path.is_file():
        shutil.copyfile(study.path, out / 'study.yaml')
    _write_json(out / 'cells.json', [{'key': c.key, 'values': c.values}
                                     for c in study.cells])
    if study.sources:
        _write_json(out / 'sources.json', [{'key': c.key, 'values': c.values}
                                           for c in study.sources])
    done = store.finished(out) | store.finished(out, store.SOURCES)
    failed = failures(out)
    every = study.sources + study.cells
    todo = [c for c in every if c.key not in done and (retry_failed or c.key not in failed)]
    skipped = sum(c.key in done for c in every)
    held = sum(c.key in failed and c.key not in done for c in every) \
        if not retry_failed else 0
    n = len(study.sources)
    with_sources = f" (and {n} source cell{'s' * (n != 1)})" if n else ''
    say(f'study: {len(study.cells)} cells{with_sources}; {skipped} already done, skipped; '
        + (f'{held} failed before, skipped (--retry-failed runs them); ' if held else '')
        + f'{len(todo)} to run')

    def record(result):
        path = out / FAILED / f"{result['key']}.json"
        if result['ok']:
            path.unlink(missing_ok=True)
        else:
            cell = next(c for c in every if c.key == result['key'])
            _write_json(path, {**result, 'values': cell.values})

    results = []
    specs = [cell_spec(study, c, out) for c in todo]
    if specs and client is not None:
        results = run_cells(client, specs, record, progress)
    elif specs:
        with dask_client(scheduler, workers) as client:
            results = run_cells(client, specs, record, progress)
    bad = [r for r in results if not r['ok']]
    for r in bad:
        say(f"cell {r['key']} failed: {r['error']} (traceback in {out / FAILED}/"
            f"{r['key']}.json)")
    counts = {'cells': len(every), 'skipped': skipped, 'held_failed': held,
              'ran': len(results) - len(bad), 'failed': len(bad)}
    say(f"study: {counts['ran']} cells run, {counts['failed']} failed, "
        f"{counts['skipped']} skipped; store {store.store_dir(out)}")
    return counts


__all__ = ['ClusterLost', 'dask_client', 'failures', 'run_cell', 'run_cells', 'run_study']
