"""Benchmark of the node graph: the default reactor campaign (10 x 400 samples, Method 1)
through plant, MPC and learner in three processes, lockstep timing.

Prints wall time, real-time factor (sim time / wall time) and the loop latency
(measurement published -> input received, measured by the plant) over every sample of
the campaign, read back from the batch logs' END events. Needs `source scripts/env.sh`.

    mlmpc-benchmark-graph [--runs 3] [--set key=value ...] [--deployment FILE]

With --deployment, each run is done twice, on one host and on the deployment's hosts
(docs/DEPLOYMENT.md; root), one after the other, and the medians are compared. Each
campaign is a `mlmpc-campaign` process of its own, as a user runs it (a process that
has used DDS cannot move its participant to another host).
"""
import argparse
import json
import re
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from mlmpc_bringup.deployment import load as load_deployment
from mlmpc_bringup.nodes import GRAPH
from mlmpc_core.config import load_config
from mlmpc_core.summary import load_campaign
from mlmpc_interfaces.msg import BatchEvent
from mlmpc_learner.bag import read_batch_log
from mlmpc_ros import names

from .common import CAMPAIGN, checkout



def batch_timings(out: Path):
    """Each finished batch log of a campaign folder: (wall s, sim s, loop latencies ms,
    missed samples, wall START, wall END), the wall times being the log's receive times
    (s since the epoch), from the plant's START and END events."""
    for path in sorted(out.glob('batch_[0-9][0-9][0-9].mcap')):
        events = read_batch_log(path)['topics'][names.BATCH_EVENT]['messages']
        start = next((t, sim) for t, sim, ev in events if ev.event == BatchEvent.START)
        end = next((t, sim, ev) for t, sim, ev in events if ev.event == BatchEvent.END)
        detail = json.loads(end[2].detail_json)
        yield ((end[0] - start[0]) / 1e9, (end[1] - start[1]) / 1e9,
               detail['loop_latency_samples_ms'], int(detail['missed_samples']),
               start[0] / 1e9, end[0] / 1e9)


def latencies_from_logs(out: Path) -> np.ndarray:
    return np.concatenate([np.asarray(b[2]) for b in batch_timings(out)])


def run_campaign(out: Path, sets, options) -> float:
    """The default campaign through mlmpc-campaign; its graph wall time (s)."""
    argv = [*CAMPAIGN, '--out', str(out),
            '--force', '--config', str(checkout() / 'config' / 'reactor_default.yaml'),
            '--set', 'output.figures=false', *[a for s in sets for a in ('--set', s)],
            *options]
    proc = subprocess.run(argv, capture_output=True, text=True)
    found = re.search(r'^graph: ([0-9.]+) s wall', proc.stdout, re.M)
    if proc.returncode != 0 or not found:
        raise SystemExit(f'campaign failed ({proc.returncode}):\n{proc.stdout}{proc.stderr}')
    return float(found.group(1))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--runs', type=int, default=3)
    ap.add_argument('--set', action='append', default=[], metavar='KEY=VALUE')
    ap.add_argument('--deployment', metavar='FILE', help='also run on these hosts')
    args = ap.parse_args(argv)
    cfg = load_config(checkout() / 'config' / 'reactor_default.yaml',
                      ['output.figures=false', *args.set])
    sim_s = cfg.batches * cfg.plant.batch_minutes * 60.0
    placements = {'one host': []}
    if args.deployment:
        load_deployment(args.deployment, list(GRAPH))  # refused here if it is bad
        placements[Path(args.deployment).stem] = ['--deployment', args.deployment]
    rows: dict = {name: [] for name in placements}
    for run in range(args.runs):
        for name, options in placements.items():
            with tempfile.TemporaryDirectory() as tmp:
                wall = run_campaign(Path(tmp), args.set, options)
                entries = load_campaign(Path(tmp))['batches']
                lat = latencies_from_logs(Path(tmp))
                rows[name].append((wall, np.median(lat), np.percentile(lat, 99),
                                   lat.max(), lat.size,
                                   sum(e['missed_samples'] for e in entries),
                                   [e['error_norm'] for e in entries]))
            w, med, p99, mx, n, missed, _ = rows[name][-1]
            print(f'run {run + 1}, {name}: wall {w:.2f} s, real-time factor {sim_s / w:.0f}, '
                  f'loop latency median {med:.3f} ms, p99 {p99:.3f} ms, max {mx:.1f} ms '
                  f'({n} samples, {missed} missed)', flush=True)
    medians = {}
    for name, r in rows.items():
        medians[name] = [float(np.median([x[i] for x in r])) for i in range(3)]
        w, med, p99 = medians[name]
        print(f'{name}, median of {args.runs} runs: wall {w:.2f} s, real-time factor '
              f'{sim_s / w:.0f}, loop latency median {med:.3f} ms, p99 {p99:.3f} ms')
    if len(rows) == 2:
        (a, ra), (b, rb) = rows.items()
        same = all(x[6] == y[6] for x, y in zip(ra, rb))
        print(f'{b} / {a}: wall {medians[b][0] / medians[a][0]:.2f}x, latency median '
              f'{medians[b][1] / medians[a][1]:.2f}x, p99 {medians[b][2] / medians[a][2]:.2f}x; '
              f'error_norms identical: {same}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
