#!/usr/bin/env python3
"""Benchmark of the node graph: the default reactor campaign (10 x 400 samples, Method 1)
through plant, MPC and learner in three processes, lockstep timing.

Prints wall time, real-time factor (sim time / wall time) and the loop latency
(measurement published -> input received, measured by the plant) over every sample of
the campaign, read back from the batch logs' END events. Needs `source scripts/env.sh`.

    python scripts/benchmark_graph.py [--runs 3] [--set key=value ...]
"""
import argparse
import json
import sys
import tempfile
from pathlib import Path

import numpy as np

from mlmpc_bringup.campaign import run_ros
from mlmpc_core.config import load_config
from mlmpc_learner.bag import read_batch_log
from mlmpc_ros import names

REPO = Path(__file__).resolve().parents[1]


def latencies_from_logs(out: Path) -> np.ndarray:
    samples = []
    for path in sorted(out.glob('batch_*.mcap')):
        for _, _, ev in read_batch_log(path)['topics'][names.BATCH_EVENT]['messages']:
            if ev.event == 1:  # END
                samples += json.loads(ev.detail_json)['loop_latency_samples_ms']
    return np.asarray(samples)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--runs', type=int, default=3)
    ap.add_argument('--set', action='append', default=[], metavar='KEY=VALUE')
    args = ap.parse_args()
    cfg = load_config(REPO / 'config' / 'reactor_default.yaml',
                      ['output.figures=false', *args.set])
    sim_s = cfg['batches'] * cfg['plant']['batch_minutes'] * 60.0
    rows = []
    for run in range(args.runs):
        with tempfile.TemporaryDirectory() as tmp:
            campaign = run_ros(cfg, Path(tmp))
            lat = latencies_from_logs(Path(tmp))
            rows.append((campaign['wall_s'], np.median(lat), np.percentile(lat, 99),
                         lat.max(), lat.size, sum(e['missed_samples'] for e in campaign['batches'])))
        w, med, p99, mx, n, missed = rows[-1]
        print(f'run {run + 1}: wall {w:.2f} s, real-time factor {sim_s / w:.0f}, '
              f'loop latency median {med:.3f} ms, p99 {p99:.3f} ms, max {mx:.1f} ms '
              f'({n} samples, {missed} missed)', flush=True)
    walls = np.array([r[0] for r in rows])
    print(f'median of {args.runs} runs: wall {np.median(walls):.2f} s, real-time factor '
          f'{sim_s / np.median(walls):.0f}, loop latency median '
          f'{np.median([r[1] for r in rows]):.3f} ms, p99 {np.median([r[2] for r in rows]):.3f} ms')
    return 0


if __name__ == '__main__':
    sys.exit(main())
