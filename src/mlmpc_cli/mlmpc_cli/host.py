"""A host's agent: start and supervise the nodes a deployment places on this host.

    mlmpc-campaign-key new /etc/mlmpc/campaign.key       # once; copied to every host
    mlmpc-host --deployment plant.yaml --host control --out /var/lib/mlmpc \\
        --key-file /etc/mlmpc/campaign.key --config reactor.yaml

Every host is given the same deployment file, config (--config, --set) and key; with a
`fleet:` section the agent runs its role's unit containers, each unit in <out>/unit_NN. The
nodes start once the coordinator (`mlmpc-campaign --deployment FILE --coordinate`) is
heard. A folder that holds this campaign is joined again (an agent started again goes
on); one that holds another is refused unless --force. Exit codes: 0 the campaign is
over (the coordinator finalized every node here), 1 a node was given up on, 2 bad
options, config, key or folder (nothing started) or a node that exited with a bad config
or parameter, 130 SIGINT, 128+N another signal N.
"""
import argparse
import sys
from pathlib import Path

from mlmpc_bringup.run_folder import RunFolderError, holds_campaign, plan_run
from mlmpc_core.config import ConfigError, load_config

from .campaign import graph_missing, parse_node_params, say


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--deployment', required=True, metavar='FILE')
    ap.add_argument('--host', required=True, help="this host's name in the deployment")
    ap.add_argument('--out', required=True, help="this host's own folder")
    ap.add_argument('--key-file', required=True, metavar='PATH',
                    help='the campaign key (mlmpc-campaign-key new), the same on every host')
    ap.add_argument('--config', help='YAML/JSON config file (defaults if omitted)')
    ap.add_argument('--set', action='append', default=[], metavar='KEY=VALUE')
    ap.add_argument('--force', action='store_true',
                    help="delete the campaign files in --out that are not this key's")
    ap.add_argument('--max-restarts', type=int, default=3, metavar='N')
    ap.add_argument('--timing', choices=('lockstep', 'realtime'), default='lockstep')
    ap.add_argument('--rate-factor', type=float, default=None)
    ap.add_argument('--param', action='append', default=[], metavar='NODE.NAME=VALUE')
    args = ap.parse_args(argv)
    if args.max_restarts < 0:
        ap.error('--max-restarts must be >= 0')
    if graph_missing():
        return 2
    from mlmpc_bringup.deployment import DeploymentError, load as load_deployment
    from mlmpc_bringup.host_agent import AgentFailed, run_agent
    from mlmpc_bringup.site_units import fleet_units, single_unit
    from mlmpc_ros.names import ROLES
    try:
        deployment = load_deployment(args.deployment, list(ROLES))
        if not deployment.placed:
            raise DeploymentError(f'{args.deployment}: an agent needs hosts:')
        out = Path(args.out).resolve()
        if deployment.fleet is not None:
            units = fleet_units(deployment, args.config, args.set, out, args.key_file,
                                force=args.force)
        else:
            plan = plan_run(out, load_config(args.config, args.set),
                            resume=holds_campaign(out) and not args.force, force=args.force)
            if plan.mode == 'complete':
                say(f'the campaign in {plan.out_dir} is already complete; nothing to do')
                return 0
            units = [single_unit(plan, args.key_file)]
    except (DeploymentError, ConfigError, RunFolderError) as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 2
    try:
        return run_agent(deployment, args.host, units, out / 'logs', args.key_file,
                         nodes_per_process=getattr(deployment.fleet, 'nodes_per_process', 1),
                         node_params=parse_node_params(ap, args),
                         max_restarts=args.max_restarts, notify=say)
    except (AgentFailed, DeploymentError) as exc:
        say(f'agent failed: {exc}', sys.stderr)
        return getattr(exc, 'exit_code', 2)


if __name__ == '__main__':
    sys.exit(main())
