"""Run every method offline with the same config and put ||e||2 per batch on one plot.

    mlmpc-compare-methods --out out/compare [--batches 10] [--set key=value ...]
writes out/compare/<method>/ (a full campaign each), error_norm_all.png, comparison.json.
"""
import argparse
import json
import sys
import time
from pathlib import Path

from mlmpc_core.config import ConfigError, load_config
from mlmpc_core.methods import METHODS


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--out', required=True)
    ap.add_argument('--batches', type=int, default=None)
    ap.add_argument('--set', action='append', default=[], metavar='KEY=VALUE')
    ap.add_argument('--methods', default=','.join(METHODS),
                    help=f'comma-separated subset of {",".join(METHODS)}')
    args = ap.parse_args(argv)
    methods = [m for m in args.methods.split(',') if m]
    overrides = list(args.set)
    if args.batches is not None:
        overrides.append(f'batches={args.batches}')
    try:
        cfgs = {m: load_config(None, overrides + [f'learner.method={m}']) for m in methods}
    except ConfigError as exc:
        print(f'config error: {exc}', file=sys.stderr)
        return 2
    from mlmpc_core.campaign import run_offline
    from mlmpc_core.figures import compare_methods
    from mlmpc_core.atomic import write_bytes

    out = Path(args.out)
    dirs, table = {}, {}
    for m in methods:
        t0 = time.perf_counter()
        entries = run_offline(cfgs[m], out / m)
        dirs[m] = out / m
        table[m] = [e['error_norm'] for e in entries]
        print(f'{m:6s} ({time.perf_counter() - t0:5.1f} s): ' +
              ' '.join(f'{v:7.3f}' for v in table[m]), flush=True)
    compare_methods(dirs, out / 'error_norm_all.png')
    text = json.dumps({'error_norm': table, 'overrides': overrides}, indent=1).encode()
    write_bytes(out / 'comparison.json', text)
    print(f"wrote {out / 'error_norm_all.png'} and {out / 'comparison.json'}")
    return 0


if __name__ == '__main__':
    sys.exit(main())
