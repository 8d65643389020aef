"""Benchmark of the plant behind OPC UA: the same real-time campaign (rate factor 48 by
default) with the ROS plant and through a plant server + gateway, one after the other; prints missed samples and the loop latency (median, p99) of each, and the
OPC UA hop's added latency. Loop latency: plant node, measurement published -> input
received; plant server, PV written -> MV_Request received (so it includes the OPC UA
subscription's publishing and the gateway, both ways). Needs `source scripts/env.sh`.

    mlmpc-benchmark-opcua [--rate-factor 48] [--batches 1] [--set key=value]
"""
import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from mlmpc_core.summary import load_campaign

from .benchmark_graph import latencies_from_logs
from .common import CAMPAIGN, checkout, test_module


def default_config():
    return checkout() / 'config' / 'reactor_default.yaml'




def campaign(out: Path, sets: list[str], rate: float) -> dict:
    argv = [*CAMPAIGN, '--out', str(out),
            '--config', str(default_config()), '--timing', 'realtime', '--rate-factor', str(rate),
            *[a for s in sets for a in ('--set', s)]]
    proc = subprocess.run(argv, capture_output=True, text=True)
    if proc.returncode != 0:
        sys.exit(f'campaign failed ({out}):\n{proc.stdout}\n{proc.stderr}')
    lat = latencies_from_logs(out)
    missed = sum(b['missed_samples'] for b in load_campaign(out, trajectories=False)['batches'])
    return {'median': float(np.median(lat)), 'p99': float(np.percentile(lat, 99)),
            'samples': len(lat), 'missed': missed}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--rate-factor', type=float, default=48.0)
    ap.add_argument('--batches', type=int, default=1)
    ap.add_argument('--set', action='append', default=[])
    args = ap.parse_args(argv)
    sets = [f'batches={args.batches}', 'output.figures=false', *args.set]
    with tempfile.TemporaryDirectory(prefix='bench_opcua_') as tmp:
        tmp = Path(tmp)
        site_tools = test_module('support/opcua_site.py', 'support.opcua_site')
        site = site_tools.build_site(tmp / 'site')
        ros = campaign(tmp / 'ros', sets, args.rate_factor)
        server_sets = [a for s in args.set for a in ('--set', s)]
        with site_tools.PlantServer(site, default_config(), '--timing', 'realtime',
                                    '--rate-factor', str(args.rate_factor),
                                    *server_sets) as server:
            opcua = campaign(tmp / 'opcua',
                             sets + site_tools.gateway_settings(site, server.endpoint),
                             args.rate_factor)
    for name, r in (('ROS plant', ros), ('OPC UA', opcua)):
        print(f'{name:10s} samples {r["samples"]:5d}  missed {r["missed"]}  loop latency '
              f'median {r["median"]:.2f} ms  p99 {r["p99"]:.2f} ms')
    print(f'OPC UA hop adds: median {opcua["median"] - ros["median"]:+.2f} ms, '
          f'p99 {opcua["p99"] - ros["p99"]:+.2f} ms (rate factor {args.rate_factor:g})')
    return 0

