"""A process that hosts several nodes of the graph on one executor, as a ROS 2 component
container does: the MPCs of many batch units on one control host, say.

    unit_container --spec SPEC.json

SPEC: {"process": "mpc_1", "nodes": [{"role": "mpc", "unit": "unit_01", "ros_args": [...]},
...]}: each node is built in its unit's namespace with its own arguments (those a node
process of its own would get after --ros-args) and no global ones, so the units share
nothing but the process. The exit codes and signals are those of a node process
(mlmpc_ros.spin); the process ends when every node it hosts is finalized.

The hosted nodes have no lifecycle, parameter or type-description services of their own:
the container serves their lifecycle calls through one service,
/PROCESS/change_node_state (mlmpc_interfaces/srv/ChangeNodeState). Each service is a
request reader and a reply writer that every process of the graph must discover: a plant,
MPC and learner of their own have 121 endpoints, 42 of them services; hosted, 49. A 64-unit
fleet had some 8,500, and the lifecycle calls made while so many appeared went unanswered.
Parameters are still declared, typed and checked; they are set at start-up (the spec's
ros_args), not while running.
"""
from __future__ import annotations

import argparse
import json
import sys
from importlib import import_module

from mlmpc_ros import names, qos
from mlmpc_ros.answer import ACCEPTED, REFUSED, answer
from mlmpc_ros.spin import run_nodes

# role -> (module, class) of the node
NODE_CLASSES = {
    'plant': ('mlmpc_plant.plant_node', 'PlantNode'),
    'mpc': ('mlmpc_controller.mpc_node', 'MpcNode'),
    'learner': ('mlmpc_learner.live_node', 'LiveLearnerNode'),
}
# the plant's place when its unit's plant is behind OPC UA (nodes.graph_node): its
# session's asyncio loop is a thread of each gateway's own, so gateways share a process
GATEWAY_CLASS = ('mlmpc_opcua.gateway_node', 'GatewayNode')
# what a hosted node leaves to its container
HOSTED_OPTIONS = {'enable_communication_interface': False, 'start_parameter_services': False,
                  'use_global_arguments': False}
HOSTED_ROS_ARGS = ['-p', 'start_type_description_service:=false']


def read_spec(path: str) -> tuple[str, list[dict]]:
    """(the process name, its nodes)."""
    with open(path) as fh:
        spec = json.load(fh)
    nodes, process = spec['nodes'], spec.get('process')
    if not isinstance(process, str) or not process:
        raise ValueError(f'{path}: the spec needs a "process" name, got {process!r}')
    for n in nodes:
        if n.get('role') not in NODE_CLASSES or not isinstance(n.get('ros_args'), list):
            raise ValueError(f'{path}: each node needs a role ({", ".join(NODE_CLASSES)}) '
                             f'and ros_args, got {n!r}')
    return process, nodes


def config_file_of(ros_args: list) -> str | None:
    """The config_file parameter among a node's ros_args (-p config_file:=PATH)."""
    for flag, value in zip(ros_args, ros_args[1:]):
        if flag == '-p' and value.startswith('config_file:='):
            return value.partition(':=')[2]
    return None


def class_of(node: dict) -> tuple[str, str]:
    """(module, class) of a hosted node: its role's, or the gateway for a plant whose
    unit's config has plant.interface opcua (the launcher names only the role)."""
    if node['role'] == 'plant':
        from mlmpc_core.config import load_config
        from .nodes import GATEWAY, graph_node
        path = config_file_of(node['ros_args'])
        if path and graph_node('plant', load_config(path)) == GATEWAY:
            return GATEWAY_CLASS
    return NODE_CLASSES[node['role']]


def factory(node: dict):
    module, cls = class_of(node)
    node_class = getattr(import_module(module), cls)
    namespace = names.unit_namespace(node.get('unit', '')) or '/'
    return lambda: node_class(namespace=namespace,
                              cli_args=['--ros-args', *node['ros_args'], *HOSTED_ROS_ARGS],
                              **HOSTED_OPTIONS)


def lifecycle_server(process: str):
    """serve(nodes) for run_nodes: a node of the container's own that answers the hosted
    nodes' lifecycle calls, as their own change_state / get_state services would."""
    def serve(nodes):
        from rclpy.node import Node
        from mlmpc_interfaces.srv import ChangeNodeState
        hosted = {names.node_id(n.role, n.unit): n for n in nodes}
        server = Node(process, start_parameter_services=False, use_global_arguments=False,
                      cli_args=['--ros-args', *HOSTED_ROS_ARGS])

        def on_call(request, response):
            node = hosted.get(request.node)
            if node is None:
                return answer(response, REFUSED, f'{request.node!r} is not hosted by {process} '
                                                 f'(it hosts {", ".join(hosted)})')
            if request.transition == ChangeNodeState.Request.GET_STATE \
                    or node.change_state(request.transition):
                answer(response, ACCEPTED)
            else:
                answer(response, REFUSED, node.failure or 'not a transition of its state')
            response.state = node.lifecycle_state
            return response
        server.create_service(ChangeNodeState, names.container_service(process), on_call,
                              qos_profile=qos.CONTAINER_CALLS)
        return server
    return serve


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--spec', required=True, help='JSON file: the nodes to host')
    args, ros_args = ap.parse_known_args(argv)
    try:
        process, nodes = read_spec(args.spec)
        factories = [factory(n) for n in nodes]
    except (OSError, ValueError, KeyError) as exc:  # a bad config: ConfigError, a ValueError
        print(f'unit_container: {exc}', file=sys.stderr)
        return 2
    return run_nodes(factories, ros_args or None, serve=lifecycle_server(process))


if __name__ == '__main__':
    sys.exit(main())
