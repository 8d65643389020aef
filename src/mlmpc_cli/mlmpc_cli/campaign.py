"""Run an ML-MPC campaign: offline (the batch loop in one process) or over ROS.

    mlmpc-campaign --config config/reactor_m1.yaml --set batches=4 --offline --out out/m1
    mlmpc-campaign --resume --out out/m1     # continue a stopped campaign (ROS mode)
    mlmpc-campaign --fleet 4 --set batches=3 --out out/fleet   # 4 units, one graph

A folder that already holds a campaign is refused unless --resume or --force is given.
Exit codes: 0 done, 1 the campaign failed, 2 bad config or options (nothing changed),
130 SIGINT, 128+N another stop signal N.
"""
import argparse
import os
import sys
import time
from pathlib import Path

from mlmpc_bringup.run_folder import RunFolderError, plan_run, prepare
from mlmpc_core.config import ConfigError, load_config


def print_progress(batch, n_batches, entry, prefix=''):
    median = entry['qp_solve_us']['median']  # None: no QP solution was applied
    say(f"{prefix}batch {batch}/{n_batches}  error_norm={entry['error_norm']:.4f}  "
        f"qp_median_us={'-' if median is None else f'{median:.0f}'}  "
        f"fallbacks={entry['fallback_count']}"
        + (f"  faults={len(entry['faults'])}" if entry.get('faults') else ''))


def say(text: str, stream=None) -> None:
    """Print, even when the terminal is gone (SIGHUP): then the line is dropped and the
    stream pointed at /dev/null, so exiting does not fail on it either."""
    stream = stream or sys.stdout
    try:
        print(text, file=stream, flush=True)
    except OSError:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, stream.fileno())
        os.close(devnull)


def graph_missing() -> bool:
    """ROS mode without a built workspace: said, before the folder is touched."""
    try:
        import mlmpc_bringup.campaign  # noqa: F401
    except ImportError as exc:
        print(f'ROS mode needs the built workspace: run scripts/setup.sh and '
              f'source scripts/env.sh ({exc})', file=sys.stderr)
        return True
    return False


def through_graph(label: str, run):
    """ROS mode: (run(), None), or (None, the exit code) once what stopped it is said."""
    from mlmpc_bringup.campaign import CampaignFailed, Interrupted
    try:
        return run(), None
    except CampaignFailed as exc:
        say(f'{label} failed: {exc}', sys.stderr)
        return None, exc.exit_code
    except Interrupted as exc:
        say(f'interrupted: {exc.signal_name}: all nodes stopped; finished batch logs are '
            f'complete')
        return None, exc.exit_code


def parse_node_params(ap, args) -> dict:
    node_params = {'plant': {'timing_mode': args.timing}}
    if getattr(args, 'hmi_users', None):  # the screen's login (mlmpc-users)
        node_params['hmi'] = {'users_file': str(Path(args.hmi_users).resolve())}
    if args.rate_factor is not None:
        node_params['plant']['rate_factor'] = args.rate_factor
    for item in args.param:
        name, sep, value = item.partition('=')
        node, dot, key = name.partition('.')
        if not sep or not dot or node not in ('plant', 'mpc', 'learner') or not key:
            ap.error(f'--param {item!r}: want NODE.NAME=VALUE, NODE one of plant, mpc, '
                     'learner')
        node_params.setdefault(node, {})[key] = value
    return node_params


def run_fleet(ap, args, deployment) -> int:
    """--fleet N, or a deployment file's fleet section: every unit in <out>/unit_NN."""
    from dataclasses import replace

    from mlmpc_bringup.deployment import FleetSpec
    from mlmpc_bringup.fleet_campaign import (
        plan_folders, run_fleet_offline, run_fleet_ros, summarise, write_plan)
    from mlmpc_core.fleet import plan_fleet
    if args.key_file or args.hmi:
        ap.error('a fleet makes a key per unit and has no operator screen: --key-file and '
                 '--hmi do not go with it')
    spec = deployment.fleet if deployment is not None and deployment.fleet else FleetSpec(1)
    for field, value in (('units', args.fleet), ('seed', args.fleet_seed),
                         ('nodes_per_process', args.nodes_per_process),
                         ('warm_start', args.fleet_warm_start)):
        if value is not None:
            spec = replace(spec, **{field: value})
    if spec.nodes_per_process < 1 or spec.seed < 0:
        ap.error('--nodes-per-process must be >= 1 and --fleet-seed >= 0')
    if not args.offline and graph_missing():
        return 2
    node_params = None if args.offline else parse_node_params(ap, args)
    out = Path(args.out).resolve()
    try:
        plans = plan_fleet(args.config, args.set, spec.units, seed=spec.seed, draw=spec.draw,
                           per_unit=spec.per_unit, warm_start=spec.warm_start)
        folders = plan_folders(plans, out, resume=args.resume, force=args.force)
    except (ConfigError, RunFolderError) as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 2
    try:
        out.mkdir(parents=True, exist_ok=True)
        write_plan(out, spec, plans)
    except OSError as exc:
        print(f'error: {out}: cannot write the fleet folder ({exc.strerror or exc})',
              file=sys.stderr)
        return 2

    def progress(unit, batch, n_batches, entry):
        print_progress(batch, n_batches, entry, prefix=f'{unit}  ')

    started = time.monotonic()
    failed = {}
    if args.offline:
        from mlmpc_core.warm_start import WarmStartError
        try:
            run_fleet_offline(plans, folders, progress)
        except WarmStartError as exc:  # refused before that unit's first batch
            print(f'error: {exc}', file=sys.stderr)
            return 2
        extra = {'mode': 'offline'}
    else:
        result, code = through_graph('fleet', lambda: run_fleet_ros(
            plans, folders, out, spec, progress, node_params=node_params,
            respawn=not args.no_respawn, max_restarts=args.max_restarts, notify=say,
            deployment=deployment if deployment is not None and deployment.placed else None))
        if code is not None:
            return code
        failed = {u: d['error'] for u, d in result['units'].items() if 'error' in d}
        extra = {'mode': 'ros', 'exit_codes': result['exit_codes'],
                 'restarts': {u: d['restarts'] for u, d in result['units'].items()}}
    extra.update(wall_s=time.monotonic() - started, failed_units=failed)
    summary = summarise(out, plans, extra)
    for p in plans:
        if p.cfg.output.figures and (out / p.name / 'summary.json').is_file():
            from mlmpc_core.case_study import make_figures
            make_figures(out / p.name, p.cfg.output.tracking_batches)
    for row in summary['across_units']:
        print(f"batch {row['batch']}: {row['units']} units, error_norm median "
              f"{row['error_norm_median']:.4f} (min {row['error_norm_min']:.4f}, max "
              f"{row['error_norm_max']:.4f}), faults {row['faults']}")
    for unit, why in failed.items():
        print(f'{unit}: learner stopped its campaign: {why}', file=sys.stderr)
    print(f"fleet of {len(plans)} units: {extra['wall_s']:.1f} s, summary in "
          f"{out / 'fleet_summary.json'}")
    return 1 if failed else 0


def run_coordinator(ap, args, deployment) -> int:
    """--coordinate: the campaign of the key over the agents' nodes; this host's folder
    gets the summary from the graph's events."""
    if deployment is None or not deployment.placed or not args.key_file or args.offline \
            or args.hmi or args.fleet is not None:
        ap.error('--coordinate needs --deployment with hosts: and --key-file, and goes '
                 'with neither --offline, --hmi nor --fleet (a fleet: the file\'s fleet:)')
    if not args.host_timeout > 0:
        ap.error('--host-timeout must be > 0')
    if graph_missing():
        return 2
    from mlmpc_bringup.coordinator import coordinate
    from mlmpc_bringup.site_units import fleet_units, resumed, single_unit
    out = Path(args.out).resolve()
    try:
        if deployment.fleet is not None:
            units = fleet_units(deployment, args.config, args.set, out, args.key_file,
                                force=args.force, rejoin=False, resume=args.resume)
        else:
            given = None if args.resume and not args.config and not args.set \
                else load_config(args.config, args.set)
            plan = plan_run(out, given, resume=args.resume, force=args.force)
            plans = resumed({'': plan}) if args.resume else {'': plan}
            units = None if plans is None else [single_unit(plans[''], args.key_file)]
    except (ConfigError, RunFolderError) as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 2
    if units is None:
        print(f'the campaign in {out} was seen to its end already; nothing to do')
        return 0

    def progress(unit, batch, n_batches, entry):
        print_progress(batch, n_batches, entry, prefix=f'{unit}  ' if unit else '')

    record, code = through_graph('campaign', lambda: coordinate(
        deployment, units, out, args.key_file, progress=progress, notify=say,
        nodes_per_process=getattr(deployment.fleet, 'nodes_per_process', 1),
        host_timeout_s=args.host_timeout))
    if code is not None:
        return code
    say(f"{len(units)} unit(s) done, summary in {out}; beats refused: "
        f"{record['refused'] or 'none'}")
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--config', help='YAML/JSON config file (defaults if omitted)')
    ap.add_argument('--set', action='append', default=[], metavar='KEY=VALUE',
                    help='override a config key, e.g. --set mpc.horizon=20 (repeatable)')
    ap.add_argument('--offline', action='store_true',
                    help='run the batch loop in this process (no ROS)')
    ap.add_argument('--out', required=True, help='output folder')
    folder = ap.add_mutually_exclusive_group()
    folder.add_argument('--resume', action='store_true',
                        help='continue the campaign in --out after its last complete batch '
                             '(with the folder\'s config.yaml; a config given must equal it)')
    folder.add_argument('--force', action='store_true',
                        help='delete the campaign files in --out first and start afresh')
    ap.add_argument('--key-file', metavar='PATH',
                    help='ROS mode: the campaign key (hex, mode 0600) instead of a new '
                         '<out>/campaign.key')
    ap.add_argument('--no-respawn', action='store_true',
                    help='ROS mode: a node that dies ends the campaign (default: restart it)')
    ap.add_argument('--max-restarts', type=int, default=3, metavar='N',
                    help='ROS mode: restarts per node before giving up (default 3)')
    ap.add_argument('--timing', choices=('lockstep', 'realtime'), default='lockstep',
                    help='ROS mode: plant timing (default lockstep: deterministic sim time)')
    ap.add_argument('--rate-factor', type=float, default=None,
                    help='ROS realtime mode: sim seconds per wall second')
    ap.add_argument('--param', action='append', default=[], metavar='NODE.NAME=VALUE',
                    help='ROS mode: a node parameter, e.g. --param plant.safe_input=20.0 or '
                         '--param learner.sample_timeout_s=5 (repeatable; each node checks '
                         'its own)')
    ap.add_argument('--hmi', action='store_true',
                    help='ROS mode: also serve the operator screen on http://127.0.0.1:PORT/ '
                         '(docs/OPERATIONS.md)')
    ap.add_argument('--hmi-port', type=int, default=8088, metavar='PORT',
                    help='port of the operator screen (default 8088)')
    ap.add_argument('--hmi-users', metavar='FILE',
                    help='users who may log in to the screen and command the unit (made by '
                         'mlmpc-users; without it the screen only reads)')
    ap.add_argument('--deployment', metavar='FILE',
                    help='ROS mode: place the nodes on hosts (YAML, docs/DEPLOYMENT.md); on '
                         'this machine the hosts are network namespaces (needs root)')
    ap.add_argument('--fleet', type=int, metavar='N',
                    help='run N batch units at once, each in its own namespace and folder '
                         '(<out>/unit_01, ...), with a fleet summary (docs/DEPLOYMENT.md); '
                         "or give a deployment file's fleet section")
    ap.add_argument('--fleet-seed', type=int, metavar='S',
                    help='fleet: draws each unit\'s seed and plant scenario (default 0)')
    ap.add_argument('--fleet-warm-start', metavar='DIR',
                    help="fleet: every unit starts from an earlier fleet's closest unit "
                         "(DIR: that fleet's folder) or from one unit (DIR: its folder)")
    ap.add_argument('--nodes-per-process', type=int, metavar='K',
                    help='fleet, ROS mode: nodes of one role hosted by one process (default 8)')
    ap.add_argument('--coordinate', action='store_true',
                    help='with --deployment and --key-file: start nothing; drive the nodes '
                         "the hosts' agents (mlmpc-host) start, over DDS")
    ap.add_argument('--host-timeout', type=float, default=5.0, metavar='S',
                    help='--coordinate: a host whose agent is not heard for S s is lost')
    args = ap.parse_args(argv)
    if args.max_restarts < 0:
        ap.error('--max-restarts must be >= 0')
    if args.hmi and (args.offline or not 0 < args.hmi_port < 65536):
        ap.error('--hmi needs ROS mode and a --hmi-port in 1..65535')
    deployment = None
    if args.deployment:
        from mlmpc_bringup.deployment import DeploymentError, load as load_deployment
        from mlmpc_ros.names import ROLES
        try:
            deployment = load_deployment(args.deployment, list(ROLES))
        except DeploymentError as exc:
            print(f'error: {exc}', file=sys.stderr)
            return 2
        if deployment.placed and (args.offline or args.hmi):
            ap.error('--deployment with hosts needs ROS mode, and does not go with --hmi (the '
                     "screen serves on this host's loopback)")
    if args.coordinate:
        return run_coordinator(ap, args, deployment)
    if args.fleet is not None or (deployment is not None and deployment.fleet is not None):
        return run_fleet(ap, args, deployment)
    if args.fleet_seed is not None or args.nodes_per_process is not None \
            or args.fleet_warm_start is not None:
        ap.error('--fleet-seed, --fleet-warm-start and --nodes-per-process go with --fleet')
    if deployment is not None and not deployment.placed:
        deployment = None
    try:
        # resume with neither --config nor --set: the folder's config.yaml
        given = None if args.resume and not args.config and not args.set \
            else load_config(args.config, args.set)
    except ConfigError as exc:
        print(f'config error: {exc}', file=sys.stderr)
        return 2
    out = Path(args.out)
    if args.offline and args.resume:
        print('--resume is not supported offline (an offline campaign is one process: '
              'run it again with --force)', file=sys.stderr)
        return 2
    # Decided before anything is written: a refused run leaves the folder as it was.
    try:
        plan = plan_run(out, given, resume=args.resume, force=args.force)
    except RunFolderError as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 2
    cfg = plan.cfg
    if plan.mode == 'complete':
        print(f'the campaign in {plan.out_dir} is already complete ({len(plan.done)} of '
              f'{cfg.batches} batches); nothing to do')
        return 0
    if args.offline:
        from mlmpc_core.campaign import run_offline
        try:
            if plan.mode == 'force':
                from mlmpc_bringup.run_folder import remove_campaign
                remove_campaign(plan.out_dir)
            out.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            print(f'error: {out}: cannot write the campaign folder ({exc.strerror or exc})',
                  file=sys.stderr)
            return 2
        from mlmpc_core.warm_start import WarmStartError
        try:
            entries = run_offline(cfg, out, progress=print_progress)
        except WarmStartError as exc:  # refused before any batch ran
            print(f'error: {exc}', file=sys.stderr)
            return 2
    else:
        if graph_missing():
            return 2
        node_params = parse_node_params(ap, args)
        # a plant server that refuses us: nothing written (one on a serving host of the
        # deployment is reachable only from the hosts, once made: the gateway's configure
        # refuses instead)
        if cfg.plant.interface == 'opcua' and not (deployment and deployment.serves):
            from mlmpc_opcua.client import refusal
            reason = refusal(cfg.opcua)
            if reason:
                print(f'error: {reason}', file=sys.stderr)
                return 2
        try:
            campaign = prepare(plan, args.key_file)
        except RunFolderError as exc:
            print(f'error: {exc}', file=sys.stderr)
            return 2
        if plan.resume:
            last = max(plan.done, default=0)
            print(f'resuming campaign {campaign.campaign_id} in {plan.out_dir} after batch '
                  f'{last} ({len(plan.done)} of {cfg.batches} done)', flush=True)
        def run():
            from mlmpc_bringup.campaign import run_ros
            return run_ros(cfg, out, node_params=node_params, progress=print_progress,
                           campaign=campaign, resume=plan.resume,
                           respawn=not args.no_respawn, max_restarts=args.max_restarts,
                           notify=say, hmi_port=args.hmi_port if args.hmi else None,
                           deployment=deployment)
        campaign, code = through_graph('campaign', run)
        if code is not None:
            return code
        entries = campaign['batches']
        lat = [e['loop_latency_ms']['p99'] for e in entries if e.get('loop_latency_ms')]
        print(f"graph: {campaign['wall_s']:.1f} s wall, loop latency p99 max "
              f"{max(lat):.2f} ms, missed samples {sum(e['missed_samples'] for e in entries)}")
        for failure in campaign['failures']:
            print(f"learner failure: {failure}")
        if cfg.output.figures:
            from mlmpc_core.case_study import make_figures
            make_figures(out, cfg.output.tracking_batches)
    print(f"method {cfg.learner.method}: {len(entries)} batches, "
          f"summary in {out / 'summary.json'}")
    return 0


if __name__ == '__main__':
    sys.exit(main())
