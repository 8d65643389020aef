"""Benchmark of the plant behind OPC UA: the same real-time campaign (rate factor 48 by
default) with the ROS plant and through a plant server + gateway, one after the other;
prints missed samples and the loop latency (median, p99) of each, and the OPC UA hop's
added latency. Loop latency: plant node, measurement published -> input
received; plant server, PV written -> MV_Request received (so it includes the OPC UA
subscription's publishing and the gateway, both ways). With --fleet N: instead, a fleet of
N units through one plant server of N units (each gateway on its own unit object, hosted
in unit containers): missed samples and loop latency per unit and over all units, the CPU
model and the load average. With --lockstep: the whole default campaign (every batch of
its config) in lockstep through the ROS plant, through OPC UA, and offline; each batch's
error_norm and the largest relative difference between them. Needs `source scripts/env.sh`.

    mlmpc-benchmark-opcua [--rate-factor 48] [--batches 1] [--fleet N] [--keep DIR]
        [--set key=value]
    mlmpc-benchmark-opcua --lockstep [--set key=value]
"""
import argparse
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from mlmpc_core.campaign import run_offline
from mlmpc_core.config import load_config
from mlmpc_core.summary import load_campaign

from .benchmark_graph import latencies_from_logs
from .common import CAMPAIGN, checkout, test_module


def default_config():
    return checkout() / 'config' / 'reactor_default.yaml'


def cpu_model() -> str:
    out = subprocess.run(['lscpu'], capture_output=True, text=True).stdout
    model = next((line.split(':', 1)[1].strip() for line in out.splitlines()
                  if line.startswith('Model name')), 'unknown CPU')
    return f'{model}, {os.cpu_count()} cores'


def campaign(out: Path, sets: list[str], rate: float | None, *options: str) -> Path:
    """A graph campaign of the default config: real time at `rate`, or lockstep (None)."""
    timing = ['--timing', 'lockstep'] if rate is None else \
        ['--timing', 'realtime', '--rate-factor', str(rate)]
    argv = [*CAMPAIGN, '--out', str(out), *options, '--config', str(default_config()),
            *timing, *[a for s in sets for a in ('--set', s)]]
    proc = subprocess.run(argv, capture_output=True, text=True)
    if proc.returncode != 0:
        sys.exit(f'campaign failed ({out}):\n{proc.stdout}\n{proc.stderr}')
    return out


def summary_batches(out: Path) -> list[dict]:
    return load_campaign(out, trajectories=False)['batches']


def figures(out: Path) -> dict:
    """Loop latency and missed samples of a campaign folder."""
    lat = latencies_from_logs(out)
    missed = sum(b['missed_samples'] for b in summary_batches(out))
    return {'median': float(np.median(lat)), 'p99': float(np.percentile(lat, 99)),
            'samples': len(lat), 'missed': missed, 'latencies': lat}


def row(name: str, r: dict) -> str:
    return (f'{name:10s} samples {r["samples"]:5d}  missed {r["missed"]}  loop latency '
            f'median {r["median"]:.2f} ms  p99 {r["p99"]:.2f} ms')


def fleet(tmp: Path, site_tools, site: Path, n: int, sets: list[str], rate: float) -> int:
    """N units through one server; per unit and over all units."""
    server_sets = [a for s in sets for a in ('--set', s)]
    load_before = os.getloadavg()[0]
    with site_tools.PlantServer(site, default_config(), '--units', str(n), '--timing',
                                'realtime', '--rate-factor', str(rate), *server_sets) as server:
        campaign(tmp / 'fleet', sets + site_tools.gateway_settings(site, server.endpoint),
                 rate, '--fleet', str(n))
        server_cpu = server.cpu_seconds()
    units = {d.name: figures(d) for d in sorted((tmp / 'fleet').glob('unit_[0-9]*'))}
    for name, r in units.items():
        print(row(name, r))
    lat = np.concatenate([r['latencies'] for r in units.values()])
    print(row('all units', {'samples': len(lat), 'median': float(np.median(lat)),
                            'p99': float(np.percentile(lat, 99)),
                            'missed': sum(r['missed'] for r in units.values())}))
    print(f'plant server: {server_cpu:.1f} s CPU, {1e3 * server_cpu / len(lat):.2f} ms per '
          'sample (its start and the idle time before and after the batch included)')
    print(f'{n} units through one plant server, rate factor {rate:g}; {cpu_model()}; load '
          f'average {load_before:.2f} before, {os.getloadavg()[0]:.2f} after')
    return 0


def lockstep(tmp: Path, site_tools, site: Path, sets: list[str]) -> int:
    """The campaign through the ROS plant, through OPC UA and offline: equal to 1e-9?"""
    server_sets = [a for s in sets for a in ('--set', s)]
    ros = [b['error_norm'] for b in summary_batches(campaign(tmp / 'ros', sets, None))]
    with site_tools.PlantServer(site, default_config(), *server_sets) as server:
        through_opcua = summary_batches(campaign(
            tmp / 'opcua', sets + site_tools.gateway_settings(site, server.endpoint), None))
    opcua = [b['error_norm'] for b in through_opcua]
    offline = [b['error_norm'] for b in
               run_offline(load_config(tmp / 'ros' / 'config.yaml'), tmp / 'offline')]
    if not len(ros) == len(opcua) == len(offline):
        sys.exit(f'batches differ: ROS plant {len(ros)}, OPC UA {len(opcua)}, '
                 f'offline {len(offline)}')
    print('batch  ROS plant          OPC UA             offline')
    for k, row_ in enumerate(zip(ros, opcua, offline), start=1):
        print(f'{k:5d}  ' + '  '.join(f'{e:<17.12g}' for e in row_))
    worst = max(abs(a - b) / abs(b) for r in zip(ros, opcua, offline)
                for a, b in ((r[0], r[1]), (r[1], r[2]), (r[0], r[2])))
    missed = sum(b['missed_samples'] for b in through_opcua)
    print(f'{len(ros)} batches in lockstep; largest relative difference {worst:.2e} '
          f'({"within" if worst <= 1e-9 else "NOT within"} 1e-9); OPC UA missed {missed}; '
          f'{cpu_model()}')
    return 0 if worst <= 1e-9 else 1


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--rate-factor', type=float, default=48.0)
    ap.add_argument('--batches', type=int, default=None,
                    help='batches (default 1; --lockstep: the config\'s)')
    ap.add_argument('--fleet', type=int, metavar='N',
                    help='N units through one server (instead of the one-unit comparison)')
    ap.add_argument('--lockstep', action='store_true',
                    help='the whole campaign in lockstep: ROS plant, OPC UA and offline equal?')
    ap.add_argument('--set', action='append', default=[])
    ap.add_argument('--keep', type=Path, metavar='DIR',
                    help='run in DIR (new) and keep it: the logs, batch logs, summaries')
    args = ap.parse_args(argv)
    batches = args.batches if args.batches is not None or args.lockstep else 1
    sets = ([] if batches is None else [f'batches={batches}']) + \
        ['output.figures=false', *args.set]
    if args.keep is not None:
        args.keep.mkdir(parents=True)
    with tempfile.TemporaryDirectory(prefix='bench_opcua_') as tmp:
        tmp = args.keep.resolve() if args.keep is not None else Path(tmp)
        site_tools = test_module('support/opcua_site.py', 'support.opcua_site')
        site = site_tools.build_site(tmp / 'site')
        if args.lockstep:
            return lockstep(tmp, site_tools, site, sets)
        if args.fleet is not None:
            return fleet(tmp, site_tools, site, args.fleet, sets, args.rate_factor)
        ros = figures(campaign(tmp / 'ros', sets, args.rate_factor))
        server_sets = [a for s in args.set for a in ('--set', s)]
        with site_tools.PlantServer(site, default_config(), '--timing', 'realtime',
                                    '--rate-factor', str(args.rate_factor),
                                    *server_sets) as server:
            opcua = figures(campaign(tmp / 'opcua',
                                     sets + site_tools.gateway_settings(site, server.endpoint),
                                     args.rate_factor))
    for name, r in (('ROS plant', ros), ('OPC UA', opcua)):
        print(row(name, r))
    print(f'OPC UA hop adds: median {opcua["median"] - ros["median"]:+.2f} ms, '
          f'p99 {opcua["p99"] - ros["p99"]:+.2f} ms (rate factor {args.rate_factor:g})')
    return 0

