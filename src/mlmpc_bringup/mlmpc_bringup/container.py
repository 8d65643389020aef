"""A process that hosts several nodes of the graph on one executor, as a ROS 2 component
container does: the MPCs of many batch units on one control host, say.

    unit_container --spec SPEC.json

SPEC: {"nodes": [{"role": "mpc", "unit": "unit_01", "ros_args": [...]}, ...]}: each node
is built in its unit's namespace with its own arguments (those a node process of its own
would get after --ros-args) and no global ones, so the units share nothing but the
process. The exit codes and signals are those of a node process (mlmpc_ros.spin); the
process ends when every node it hosts is finalized.
"""
from __future__ import annotations

import argparse
import json
import sys
from importlib import import_module

from mlmpc_ros import names
from mlmpc_ros.spin import run_nodes

# role -> (module, class) of the node
NODE_CLASSES = {
    'plant': ('mlmpc_plant.plant_node', 'PlantNode'),
    'mpc': ('mlmpc_controller.mpc_node', 'MpcNode'),
    'learner': ('mlmpc_learner.learner_node', 'LearnerNode'),
}


def read_spec(path: str) -> list[dict]:
    with open(path) as fh:
        nodes = json.load(fh)['nodes']
    for n in nodes:
        if n.get('role') not in NODE_CLASSES or not isinstance(n.get('ros_args'), list):
            raise ValueError(f'{path}: each node needs a role ({", ".join(NODE_CLASSES)}) '
                             f'and ros_args, got {n!r}')
    return nodes


def factory(node: dict):
    module, cls = NODE_CLASSES[node['role']]
    node_class = getattr(import_module(module), cls)
    namespace = names.unit_namespace(node.get('unit', '')) or '/'
    return lambda: node_class(namespace=namespace, cli_args=['--ros-args', *node['ros_args']],
                              use_global_arguments=False)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--spec', required=True, help='JSON file: the nodes to host')
    args, ros_args = ap.parse_known_args(argv)
    try:
        nodes = read_spec(args.spec)
    except (OSError, ValueError, KeyError) as exc:
        print(f'unit_container: {exc}', file=sys.stderr)
        return 2
    return run_nodes([factory(n) for n in nodes], ros_args or None)


if __name__ == '__main__':
    sys.exit(main())
