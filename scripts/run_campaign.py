#!/usr/bin/env python3
"""Run an ML-MPC campaign: offline (the batch loop in one process) or over ROS.

    run_campaign.py --config config/reactor_m1.yaml --set batches=4 --offline --out out/m1
"""
import argparse
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / 'src' / 'mlmpc_core'))  # works without a colcon build

from mlmpc_core.config import ConfigError, load_config  # noqa: E402


def print_progress(batch, n_batches, entry):
    print(f"batch {batch}/{n_batches}  error_norm={entry['error_norm']:.4f}  "
          f"qp_median_us={entry['qp_solve_us']['median']:.0f}  "
          f"fallbacks={entry['fallback_count']}", flush=True)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--config', help='YAML/JSON config file (defaults if omitted)')
    ap.add_argument('--set', action='append', default=[], metavar='KEY=VALUE',
                    help='override a config key, e.g. --set mpc.horizon=20 (repeatable)')
    ap.add_argument('--offline', action='store_true',
                    help='run the batch loop in this process (no ROS)')
    ap.add_argument('--out', required=True, help='output folder')
    ap.add_argument('--timing', choices=('lockstep', 'realtime'), default='lockstep',
                    help='ROS mode: plant timing (default lockstep: deterministic sim time)')
    ap.add_argument('--rate-factor', type=float, default=None,
                    help='ROS realtime mode: sim seconds per wall second')
    args = ap.parse_args(argv)
    try:
        cfg = load_config(args.config, args.set)
    except ConfigError as exc:
        print(f'config error: {exc}', file=sys.stderr)
        return 2
    out = Path(args.out)
    if args.offline:
        from mlmpc_core.campaign import run_offline
        entries = run_offline(cfg, out, progress=print_progress)
    else:
        try:
            from mlmpc_bringup.campaign import CampaignFailed, run_ros
        except ImportError as exc:
            print(f'ROS mode needs the built workspace: run scripts/setup.sh and '
                  f'source scripts/env.sh ({exc})', file=sys.stderr)
            return 2
        node_params = {'plant': {'timing_mode': args.timing}}
        if args.rate_factor is not None:
            node_params['plant']['rate_factor'] = args.rate_factor
        try:
            campaign = run_ros(cfg, out, node_params=node_params, progress=print_progress)
        except CampaignFailed as exc:
            print(f'campaign failed: {exc}', file=sys.stderr)
            return 1
        except KeyboardInterrupt:
            print('interrupted: all nodes stopped; finished batch logs are complete', flush=True)
            return 130
        entries = campaign['batches']
        lat = [e['loop_latency_ms']['p99'] for e in entries if e.get('loop_latency_ms')]
        print(f"graph: {campaign['wall_s']:.1f} s wall, loop latency p99 max "
              f"{max(lat):.2f} ms, missed samples {sum(e['missed_samples'] for e in entries)}")
        for failure in campaign['failures']:
            print(f"learner failure: {failure}")
        if cfg['output']['figures']:
            from mlmpc_core.figures import make_figures
            make_figures(out, cfg['output']['tracking_batches'])
    print(f"method {cfg['learner']['method']}: {len(entries)} batches, "
          f"summary in {out / 'summary.json'}")
    return 0


if __name__ == '__main__':
    sys.exit(main())
