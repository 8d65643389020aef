"""Studies on a LocalCluster: scheduling overhead per cell, and 1 worker against 2; the
offline campaign a study's cell runs.

    mlmpc-benchmark-studies [--cells 8] [--batches 2] [--batch-minutes 20] [--out DIR]
    mlmpc-benchmark-studies --offline [--runs 5] [--config FILE] [--set KEY=VALUE ...]

overhead per cell = (wall time of the cells' tasks - their summed run time / workers)
/ cells, cluster start excluded; the speed-up is the wall time on 1 worker over 2.
--offline: the campaign of --config (default config/reactor_default.yaml, figures off)
`--runs` times, each in a fresh process: run_offline's wall and CPU time (imports before
it excluded, those it does itself included) and the whole process's wall time; medians.
"""
import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from mlmpc_studies.runner import cell_spec, dask_client, run_cells
from mlmpc_studies.study_file import load_study

from .common import checkout


def timed(study, out: Path, workers: int) -> tuple[float, float, float]:
    """(cluster start s, wall s of the tasks, summed task run time s)."""
    t0 = time.perf_counter()
    with dask_client(workers=workers) as client:
        client.wait_for_workers(workers)
        t1 = time.perf_counter()
        results = run_cells(client, [cell_spec(study, c, out) for c in study.cells],
                            lambda r: None, progress=False)
        t2 = time.perf_counter()
    if not all(r['ok'] for r in results):
        raise SystemExit(f"a cell failed: {next(r for r in results if not r['ok'])}")
    return t1 - t0, t2 - t1, sum(r['seconds'] for r in results)


# one offline campaign in a fresh interpreter: argv = config, out, KEY=VALUE overrides
_CHILD = """
import json, sys, time
from mlmpc_core.campaign import run_offline
from mlmpc_core.config import load_config
cfg = load_config(sys.argv[1], sys.argv[3:])
t0, c0 = time.perf_counter(), time.process_time()
run_offline(cfg, sys.argv[2])
print(json.dumps({'wall': time.perf_counter() - t0, 'cpu': time.process_time() - c0}))
"""


def cpu_model() -> str:
    try:
        for line in Path('/proc/cpuinfo').read_text().splitlines():
            if line.startswith('model name'):
                return f"{line.split(':', 1)[1].strip()}, {os.cpu_count()} cores"
    except OSError:
        pass
    return f'{platform.processor() or platform.machine()}, {os.cpu_count()} cores'


def offline_campaign(config: str, sets: list[str], runs: int, root: Path,
                     config_arg: str | None = None) -> int:
    over = ['output.figures=false', *sets]
    walls, cpus, procs = [], [], []
    for i in range(runs):
        out = root / f'run{i}'
        t0 = time.perf_counter()
        done = subprocess.run([sys.executable, '-c', _CHILD, config, str(out), *over],
                              capture_output=True, text=True)
        procs.append(time.perf_counter() - t0)
        if done.returncode != 0:
            raise SystemExit(f'run {i + 1} failed:\n{done.stderr}')
        t = json.loads(done.stdout.strip().splitlines()[-1])
        walls.append(t['wall'])
        cpus.append(t['cpu'])
        print(f"run {i + 1}: run_offline {t['wall']:.3f} s wall, {t['cpu']:.3f} s CPU; "
              f'process {procs[-1]:.3f} s', flush=True)
    med = statistics.median
    print(f'offline campaign {Path(config).name} {" ".join(over)}: run_offline median {med(walls):.3f} s '
          f'(min {min(walls):.3f}, max {max(walls):.3f}), CPU {med(cpus):.3f} s, whole '
          f'process {med(procs):.3f} s; {runs} runs; {cpu_model()}, load average '
          f'{os.getloadavg()[0]:.1f}; command: mlmpc-benchmark-studies --offline '
          f'--runs {runs}' + (f' --config {config_arg}' if config_arg else '')
          + ''.join(f' --set {s}' for s in sets))
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--cells', type=int, default=8, help='seeds of Method 1 (default 8)')
    ap.add_argument('--batches', type=int, default=2)
    ap.add_argument('--batch-minutes', type=float, default=20.0)
    ap.add_argument('--out', help='folder for the runs (default: a temporary one)')
    ap.add_argument('--offline', action='store_true',
                    help='time the offline campaign instead (no cluster)')
    ap.add_argument('--runs', type=int, default=5, help='--offline: runs (default 5)')
    ap.add_argument('--config', help='--offline: campaign config '
                    '(default config/reactor_default.yaml)')
    ap.add_argument('--set', action='append', default=[], metavar='KEY=VALUE',
                    help='--offline: a config override (repeatable)')
    args = ap.parse_args(argv)
    root = Path(args.out or tempfile.mkdtemp(prefix='bench_studies_'))
    root.mkdir(parents=True, exist_ok=True)
    if args.offline:
        config = args.config or str(checkout() / 'config' / 'reactor_default.yaml')
        return offline_campaign(config, args.set, args.runs, root, args.config)
    path = root / 'study.yaml'
    path.write_text(f'base: {checkout() / "config" / "reactor_default.yaml"}\n'
                    f'set: {{batches: {args.batches}, plant.batch_minutes: '
                    f'{args.batch_minutes}, output.figures: false, '
                    'output.trajectories: false}\n'
                    f'axes: {{seed: {{range: [0, {args.cells}]}}}}\n')
    study = load_study(path)
    walls = {}
    for workers in (1, 2):
        start, wall, busy = timed(study, root / f'w{workers}', workers)
        walls[workers] = wall
        overhead = (wall - busy / workers) / len(study.cells)
        print(f'{workers} worker(s): cluster start {start:.1f} s; {len(study.cells)} cells in '
              f'{wall:.2f} s, {busy / len(study.cells):.3f} s per cell run; scheduling '
              f'overhead per cell {1000 * overhead:.1f} ms')
    print(f'2 workers against 1: {walls[1] / walls[2]:.2f}x')
    return 0

