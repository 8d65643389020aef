#!/usr/bin/env python3
"""scripts/run_campaign.py with node parameters, for the fault tests and the restart benchmark.

    run_graph.py [run_campaign.py options] --param plant.input_timeout_s=1.0 ...

`--param NODE.NAME=VALUE` (repeatable) is passed to that node as `-p NAME:=VALUE`, on top
of what run_campaign.py itself passes; everything else is run_campaign.py's own command
line, handled by its own main() (same folder rules, exit codes, messages). run_campaign.py
has no such option, and these parameters (timeouts, safe input) are a test's business.
"""
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def split_params(argv: list[str]) -> tuple[list[str], dict]:
    rest, params = [], {}
    args = iter(argv)
    for arg in args:
        if arg == '--param' or arg.startswith('--param='):
            spec = arg.split('=', 1)[1] if arg.startswith('--param=') else next(args, '')
            key, sep, value = spec.partition('=')
            node, dot, name = key.partition('.')
            if not (sep and dot and node and name):
                sys.exit(f'run_graph.py: --param wants NODE.NAME=VALUE, got {spec!r}')
            params.setdefault(node, {})[name] = value
        else:
            rest.append(arg)
    return rest, params


def main() -> int:
    argv, params = split_params(sys.argv[1:])
    sys.path.insert(0, str(ROOT / 'scripts'))
    import run_campaign  # noqa: E402  (sets up its own sys.path)
    if params:
        import mlmpc_bringup.campaign as campaign
        run_ros = campaign.run_ros

        def run_ros_with_params(cfg, out_dir, *, node_params=None, **kw):
            merged = {node: dict(p) for node, p in (node_params or {}).items()}
            for node, p in params.items():
                merged.setdefault(node, {}).update(p)
            return run_ros(cfg, out_dir, node_params=merged, **kw)
        # run_campaign.main imports run_ros from the module when it runs
        campaign.run_ros = run_ros_with_params
    return run_campaign.main(argv)


if __name__ == '__main__':
    sys.exit(main())
