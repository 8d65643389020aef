"""The one main() of every node: init, construct, spin until a stop signal, the parent's
death, or shutdown."""
from __future__ import annotations

import gc
import os
import signal
import sys
import time

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.signals import SignalHandlerOptions

from mlmpc_ros.executors import make_executor

# SIGHUP: the terminal closed. SIGTERM: a supervisor, or the parent-death signal the
# launcher arms. Both end the node as Ctrl-C does.
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
# How often the loop gets back to Python: bounds the delay of a signal and of the
# parent check.
POLL_S = 0.25
# How long a process whose nodes are all finalized waits before it tears down its DDS
# entities: the answer to the transition that finalized the last one may still be on its
# way to the caller (an answer sent in the instant the process ends can be lost).
LINGER_S = 0.5


def run_node(node_class, args=None) -> int:
    """A node whose constructor raises SystemExit (bad config or parameter) exits 2 with
    the message; so does a managed node with `autostart` whose configure fails. A managed
    node that reaches `finalized` (a shutdown transition) exits 0. SIGINT, SIGTERM, SIGHUP
    or the parent's death end it cleanly: its `close()` (if any) is called while the
    context is still up, no traceback."""
    return run_nodes([node_class], args)


def run_nodes(factories, args=None, serve=None) -> int:
    """Several nodes in this process on one executor, as a component container hosts
    them: each factory() builds one. The rules of run_node, for all of them together:
    the process ends when every node is finalized. serve(nodes): a node of the process's
    own that serves the built ones (their lifecycle calls, say), spun with them."""
    # Our handlers, not rclpy's: rclpy's would shut the context down from inside the
    # signal (so close() could not publish) and raise from wherever the loop is.
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop: list[int] = []
    constructing = [True]

    def on_signal(signum, _frame):
        stop.append(signum)
        if constructing[0]:  # a constructor may wait (for a service, a file): leave it
            raise KeyboardInterrupt

    previous = {sig: signal.signal(sig, on_signal) for sig in STOP_SIGNALS}
    parent = os.getppid()
    nodes: list = []
    try:
        try:
            for factory in factories:
                nodes.append(factory())
        except SystemExit as exc:
            print(exc, file=sys.stderr)
            _close(nodes)
            return 2
        finally:
            constructing[0] = False
        for node in nodes:
            if not _autostart(node):
                print(f'{node.get_name()}: {node.failure}', file=sys.stderr)
                _close(nodes)
                return 2
        servers = [] if serve is None else [serve(nodes)]

        def finalized():
            return all(getattr(n, 'finalized', False) for n in nodes)
        _spin(nodes + servers, lambda: not stop and os.getppid() == parent and not finalized(),
              linger=lambda: not stop and finalized())
        return 0
    except KeyboardInterrupt:  # a stop signal while the nodes were being built
        return 0
    finally:
        rclpy.try_shutdown()
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def _autostart(node) -> bool:
    """A managed node with `autostart`: configure and activate now; False if refused."""
    if not (node.has_parameter('autostart') and node.get_parameter('autostart').value):
        return True
    from rclpy.lifecycle import TransitionCallbackReturn
    return (node.trigger_configure() == TransitionCallbackReturn.SUCCESS
            and node.trigger_activate() == TransitionCallbackReturn.SUCCESS)


def _close(nodes, executor=None) -> None:
    """close() each node while the context is up, then destroy it."""
    try:
        for node in nodes:
            if hasattr(node, 'close'):
                node.close()
    finally:
        if executor is not None:
            executor.shutdown(timeout_sec=1.0)
        for node in nodes:
            node.destroy_node()


def _spin(nodes, keep_going, linger=lambda: False) -> None:
    """spin_once in a loop, so the signal handlers and the parent check get to run; then,
    if linger(), wait LINGER_S before the nodes are destroyed."""
    # Everything built so far (imports, the plant, the QP) lives as long as the nodes:
    # moving it out of the collector's reach keeps full collections, and their pauses
    # of milliseconds, out of the per-sample loop.
    gc.collect()
    gc.freeze()
    executor = make_executor()
    try:
        for node in nodes:
            executor.add_node(node)
        while keep_going() and rclpy.ok():
            executor.spin_once(timeout_sec=POLL_S)
        if linger():  # DDS's own threads deliver (and repair) the answer meanwhile
            time.sleep(LINGER_S)
    except ExternalShutdownException:
        pass
    finally:
        _close(nodes, executor)
