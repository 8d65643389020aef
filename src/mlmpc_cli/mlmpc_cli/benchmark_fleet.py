"""How the graph scales with the number of batch units (a benchmark, not a test).

Each run is a `mlmpc-campaign --fleet N` process of its own, as a user runs it:

- lockstep: N units as fast as the machine goes. Prints the total samples per second,
  each unit's real-time factor (sim time / wall time of its batch), the loop latency
  (measurement published -> input received, every sample of every unit) and the CPU of
  every process (the unit containers and the launcher).
- realtime: the plant on the wall clock at --rate-factor (48: one sample each 0.25 s per
  unit). N grows until a batch has a missed sample or a loop latency p99 above
  --p99-limit-ms; prints the largest N that passed.
- offline: the same fleet without ROS (the batch loop in one process), the lower bound
  on what a unit costs.

    mlmpc-benchmark-fleet --mode lockstep --units 1 2 4 8 16
    mlmpc-benchmark-fleet --mode realtime --units 8 16 32 64 \\
        --deployment config/deployments/three_hosts.yaml
    mlmpc-benchmark-fleet --mode offline --units 1 4 16

CPU is read from /proc/<pid>/stat of each process of the run (pids.json) every
--poll-s; what counts is the CPU used between the first batch START and the last END
(start-up and shut-down left out); a process's CPU per sample divides that by the samples
of the units it hosts. Needs `source scripts/env.sh` (and root for --deployment).
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from mlmpc_core.config import load_config

from .benchmark_graph import batch_timings
from .common import CAMPAIGN
from .profile_graph import cpu_seconds

def run_fleet(n: int, args, timing: str, options=()) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / 'fleet'
        argv = [*CAMPAIGN, '--out', str(out),
                '--fleet', str(n), '--nodes-per-process', str(args.nodes_per_process),
                '--set', f'batches={args.batches}', '--set', 'output.figures=false',
                *[a for s in args.set for a in ('--set', s)], *options]
        if timing != 'offline':
            argv += ['--timing', timing]
            if timing == 'realtime':
                argv += ['--rate-factor', str(args.rate_factor)]
        else:
            argv += ['--offline']
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.monotonic()
        proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                text=True)
        series: dict[str, list] = {}  # process -> [(wall time, CPU s)]
        while proc.poll() is None:
            pids = {}
            try:
                pids = json.loads((out / 'logs' / 'pids.json').read_text())
            except (OSError, ValueError):
                pass
            for name, pid in {**pids, 'launcher': proc.pid}.items():
                value = cpu_seconds(pid)
                if value is not None:
                    series.setdefault(name, []).append((time.time(), value))
            time.sleep(args.poll_s)
        wall = time.monotonic() - t0
        text = proc.stdout.read()
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        if proc.returncode != 0:
            raise SystemExit(f'fleet of {n} failed ({proc.returncode}):\n{text[-3000:]}')
        units = sorted(p for p in out.iterdir() if p.name.startswith('unit_'))
        res = {'n': n, 'wall_s': wall,
               'cpu_total_s': (after.ru_utime + after.ru_stime
                               - before.ru_utime - before.ru_stime)}
        if timing == 'offline':
            return res
        batches = [b for u in units for b in batch_timings(u)]
        # CPU while batches ran (first START to last END), without start-up and shut-down
        t0, t1 = min(b[4] for b in batches), max(b[5] for b in batches)
        res['phase_s'] = t1 - t0
        res['cpu'] = {}
        for name, points in series.items():
            t, c = np.asarray(points).T
            res['cpu'][name] = float(np.interp(t1, t, c) - np.interp(t0, t, c))
        lat = np.concatenate([np.asarray(b[2]) for b in batches])
        res.update(rtf=[b[1] / b[0] for b in batches], lat=lat,
                   missed=sum(b[3] for b in batches))
        return res


def per_sample_ms(res: dict, k: int, batches: int, nodes_per_process: int) -> dict:
    """CPU ms per sample of each process: by the samples of the units it hosts."""
    n = res['n']
    out = {}
    for name, seconds in sorted(res['cpu'].items()):
        if name == 'launcher':
            hosted = n
        else:
            chunk = int(name.rsplit('_', 1)[1])
            hosted = min(nodes_per_process, n - (chunk - 1) * nodes_per_process)
        out[name] = 1e3 * seconds / (hosted * k * batches)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--mode', choices=('lockstep', 'realtime', 'offline'), required=True)
    ap.add_argument('--units', type=int, nargs='+', default=[1, 2, 4, 8, 16])
    ap.add_argument('--nodes-per-process', type=int, default=8)
    ap.add_argument('--batches', type=int, default=1)
    ap.add_argument('--rate-factor', type=float, default=48.0)
    ap.add_argument('--p99-limit-ms', type=float, default=20.0)
    ap.add_argument('--deployment', metavar='FILE', help='run the fleet on these hosts')
    ap.add_argument('--poll-s', type=float, default=0.2)
    ap.add_argument('--set', action='append', default=[], metavar='KEY=VALUE')
    args = ap.parse_args(argv)
    cfg = load_config(None, [f'batches={args.batches}', *args.set])
    k = cfg.n_samples
    options = ['--deployment', args.deployment] if args.deployment else []
    where = f'on {Path(args.deployment).stem}' if args.deployment else 'on one host'
    print(f'{args.mode} fleet {where}, {args.batches} batch(es) of {k} samples per unit, '
          f'{args.nodes_per_process} nodes per process, {os.cpu_count()} cores', flush=True)
    largest, previous = None, None
    for n in args.units:
        res = run_fleet(n, args, args.mode, options)
        samples = n * k * args.batches
        if args.mode == 'offline':
            # start-up (imports) is paid once per run: the step from the previous N is
            # what one more unit's sample costs
            step = '' if previous is None else (
                f', {1e3 * (res["cpu_total_s"] - previous[1]) / (samples - previous[0]):.2f} '
                f'ms per sample more than N={previous[2]}')
            print(f'N={n:3d}: wall {res["wall_s"]:.1f} s, {samples / res["wall_s"]:.0f} '
                  f'samples/s, CPU {res["cpu_total_s"]:.1f} s = '
                  f'{1e3 * res["cpu_total_s"] / samples:.2f} ms per sample{step}', flush=True)
            previous = (samples, res['cpu_total_s'], n)
            continue
        lat = res['lat']
        p99 = float(np.percentile(lat, 99))
        cpu = per_sample_ms(res, k, args.batches, args.nodes_per_process)
        total_cpu = sum(res['cpu'].values())
        line = (f'N={n:3d}: {samples / res["phase_s"]:.0f} samples/s, real-time '
                f'factor per unit median {np.median(res["rtf"]):.1f} (min '
                f'{min(res["rtf"]):.1f}), loop latency median {np.median(lat):.2f} ms p99 '
                f'{p99:.2f} ms, missed {res["missed"]}, CPU {total_cpu:.1f} s = '
                f'{1e3 * total_cpu / samples:.2f} ms per sample; per process ms/sample: '
                + ', '.join(f'{name} {v:.2f}' for name, v in cpu.items()))
        print(line, flush=True)
        if args.mode == 'realtime':
            ok = res['missed'] == 0 and p99 <= args.p99_limit_ms
            if not ok:
                print(f'N={n}: fails (missed {res["missed"]}, p99 {p99:.1f} ms > '
                      f'{args.p99_limit_ms:g} ms or samples missed)', flush=True)
                break
            largest = n
    if args.mode == 'realtime':
        print(f'largest fleet in real time (rate_factor {args.rate_factor:g}, no missed '
              f'sample, p99 <= {args.p99_limit_ms:g} ms) {where}: N = {largest}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
