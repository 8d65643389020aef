"""Inspect batch logs: topics, types, message counts, duration, error_norm, completeness.

    mlmpc-inspect-logs out/m1                      # every log of a campaign folder
    mlmpc-inspect-logs out/m1/batch_004.mcap.tmp --salvage
    mlmpc-inspect-logs out/m1 --figures out/m1/from_logs --json

error_norm needs the reference: from config.yaml next to the logs, or --config / --set.
--salvage writes the intact part of each damaged log to <name>.salvaged.mcap (marked
incomplete). Exit code: 0 all logs complete, 1 some incomplete / damaged / missing,
2 bad arguments. Logic: mlmpc_learner.log_tools.
"""
import argparse
import json
import sys

from mlmpc_core.config import ConfigError, load_config


def _print(rep: dict) -> None:
    print(f"{rep['path']}: {rep['status'].upper()}"
          + (f" (batch {rep['batch']})" if rep.get('batch') is not None else ''))
    if rep['status'] != 'complete':
        print(f"  {rep['message']}")
    if rep['topics']:
        width = max(len(t) for t in rep['topics'])
        for topic, info in sorted(rep['topics'].items()):
            print(f"  {topic:<{width}}  {info['count']:6d}  {info['type']}")
    print(f"  messages: {rep['message_count']}"
          + (f", salvageable: {rep['salvageable']}" if rep.get('salvageable') is not None else ''))
    if rep.get('duration_s') is not None:
        sim = rep.get('sim_span_s')
        print(f"  duration: {rep['duration_s']:.3f} s recorded"
              + (f", {sim:.1f} s sim time (/clock)" if sim is not None else ''))
    if rep.get('missed_samples') is not None:
        print(f"  missed samples: {rep['missed_samples']}")
    if rep.get('error_norm') is not None:
        print(f"  error_norm: {rep['error_norm']:.6g}")
    elif rep.get('error_norm_note'):
        print(f"  error_norm: {rep['error_norm_note']}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('logs', nargs='+', help='batch logs (.mcap, .mcap.tmp) or folders')
    ap.add_argument('--config', help='campaign config (default: config.yaml next to the logs)')
    ap.add_argument('--set', action='append', default=[], metavar='KEY=VALUE')
    ap.add_argument('--salvage', action='store_true',
                    help='write the intact part of damaged logs to <name>.salvaged.mcap')
    ap.add_argument('--figures', metavar='DIR', help='PNG figures from the complete logs')
    ap.add_argument('--json', action='store_true', help='print the reports as JSON')
    args = ap.parse_args(argv)
    try:
        from mlmpc_learner.bag import BatchLogError, salvage_log
        from mlmpc_learner.log_tools import find_config, figures_from_logs, inspect_log, log_paths
    except ImportError as exc:
        print(f'inspect: needs the built workspace (scripts/setup.sh; source '
              f'scripts/env.sh): {exc}', file=sys.stderr)
        return 2
    paths = log_paths(args.logs)
    if not paths:
        print('inspect: no batch logs found', file=sys.stderr)
        return 1
    cfgs = {}

    def cfg_for(path):
        src = args.config or find_config(path)
        if src is None and not args.set:
            return None
        key = str(src)
        if key not in cfgs:
            cfgs[key] = load_config(src, args.set)
        return cfgs[key]
    reports, bad = [], 0
    try:
        for path in paths:
            rep = inspect_log(path, cfg_for(path))
            if args.salvage and rep['status'] in ('incomplete', 'corrupt'):
                try:
                    res = salvage_log(path)
                    rep['salvaged_to'] = str(res['out'])
                    rep['message'] += (f"; salvaged {res['messages']} messages -> "
                                       f"{res['out']}")
                except BatchLogError as exc:
                    rep['message'] += f'; salvage: {exc}'
            bad += not rep['ok']
            reports.append(rep)
            if not args.json:
                _print(rep)
    except ConfigError as exc:
        print(f'inspect: config error: {exc}', file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(reports, indent=1, default=str))
    else:
        print(f'{len(reports)} log(s): {len(reports) - bad} complete, {bad} not')
    if args.figures:
        cfg = cfg_for(paths[0])
        if cfg is None:
            print('inspect: --figures needs the config (config.yaml next to the logs, or '
                  '--config)', file=sys.stderr)
            return 2
        try:
            for png in figures_from_logs(paths, cfg, args.figures):
                print(f'figure: {png}')
        except BatchLogError as exc:
            print(f'inspect: figures: {exc}', file=sys.stderr)
            return 1
    return 1 if bad else 0


if __name__ == '__main__':
    sys.exit(main())
