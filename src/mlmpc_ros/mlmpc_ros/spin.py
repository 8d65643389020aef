"""The one main() of every node: init, construct, spin until SIGINT or shutdown."""
from __future__ import annotations

import gc
import sys

import rclpy
from rclpy.executors import ExternalShutdownException


def run_node(node_class, args=None) -> int:
    """A node whose constructor raises SystemExit (bad config or parameter) exits 2 with
    the message; SIGINT ends it cleanly with the node's `close()` (if any) called."""
    rclpy.init(args=args)
    try:
        node = node_class()
    except SystemExit as exc:
        print(exc, file=sys.stderr)
        rclpy.try_shutdown()
        return 2
    # Everything built so far (imports, the plant, the QP) lives as long as the node:
    # moving it out of the collector's reach keeps full collections, and their pauses of
    # milliseconds, out of the per-sample loop.
    gc.collect()
    gc.freeze()
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if hasattr(node, 'close'):
            node.close()
        node.destroy_node()
        rclpy.try_shutdown()
    return 0
