#!/usr/bin/env python3
"""Smoke run of the node graph: start the three nodes, ask each for its status, stop them."""
import sys
import tempfile
import time

import rclpy
from rclpy.node import Node

from mlmpc_bringup.nodes import GRAPH, executable
from mlmpc_bringup.processes import Children
from mlmpc_interfaces.srv import GetStatus


def main() -> int:
    rclpy.init()
    node = Node('smoke_graph')
    with tempfile.TemporaryDirectory() as logs, Children(logs) as children:
        for name, (pkg, exe) in GRAPH.items():
            children.start(name, [executable(pkg, exe)])
        for name in GRAPH:
            client = node.create_client(GetStatus, f'/{name}/get_status')
            if not client.wait_for_service(timeout_sec=20.0):
                children.check_alive()
                print(f'{name}: no status service after 20 s', file=sys.stderr)
                return 1
            future = client.call_async(GetStatus.Request())
            t0 = time.monotonic()
            while not future.done() and time.monotonic() - t0 < 10:
                rclpy.spin_once(node, timeout_sec=0.05)
            res = future.result()
            print(f'{name}: {res.node} state={res.state}')
    node.destroy_node()
    rclpy.shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
