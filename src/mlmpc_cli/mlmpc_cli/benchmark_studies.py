"""Studies on a LocalCluster: scheduling overhead per cell, and 1 worker against 2.

    mlmpc-benchmark-studies [--cells 8] [--batches 2] [--batch-minutes 20] [--out DIR]

overhead per cell = (wall time of the cells' tasks - their summed run time / workers)
/ cells, cluster start excluded; the speed-up is the wall time on 1 worker over 2.
"""
import argparse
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


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--cells', type=int, default=8, help='seeds of Method 1 (default 8)')
    ap.add_argument('--batches', type=int, default=2)
    ap.add_argument('--batch-minutes', type=float, default=20.0)
    ap.add_argument('--out', help='folder for the runs (default: a temporary one)')
    args = ap.parse_args(argv)
    root = Path(args.out or tempfile.mkdtemp(prefix='bench_studies_'))
    root.mkdir(parents=True, exist_ok=True)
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

