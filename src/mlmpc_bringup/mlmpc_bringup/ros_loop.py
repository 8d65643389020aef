"""What the launcher, a host agent and the coordinator share as processes: stop signals
that only set a flag, and their own rclpy node with the nodes' executor."""
from __future__ import annotations

import signal
from contextlib import contextmanager

import rclpy
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from mlmpc_ros.executors import make_executor

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
LOOP_S = 0.05


class Interrupted(KeyboardInterrupt):
    """The launcher was asked to stop by a signal; every node has been stopped."""

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = int(signum)

    @property
    def signal_name(self) -> str:
        return signal.Signals(self.signum).name

    @property
    def exit_code(self) -> int:
        return 130 if self.signum == signal.SIGINT else 128 + self.signum


class StopSignals:
    """Context manager: SIGINT, SIGTERM and SIGHUP only set a flag, which the caller's
    loop acts on, so a stop in progress is never cut short by a second signal (rclpy's
    own handling would turn SIGTERM into an ExternalShutdownException out of spin)."""

    def __init__(self):
        self.received: list[int] = []
        self.previous: dict = {}

    def __enter__(self) -> 'StopSignals':
        self.previous = {sig: signal.signal(sig, lambda signum, _frame:
                                            self.received.append(signum))
                         for sig in STOP_SIGNALS}
        return self

    def __exit__(self, *exc) -> bool:
        for sig, handler in self.previous.items():
            signal.signal(sig, handler)
        return False

    def __bool__(self) -> bool:
        return bool(self.received)

    def interrupted(self) -> Interrupted:
        return Interrupted(self.received[0])


@contextmanager
def own_node(name: str):
    """(node, executor): this process's node on the nodes' executor (mlmpc_ros.executors),
    rclpy without its signal handlers (StopSignals has them)."""
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = executor = None
    try:
        node = Node(name)
        executor = make_executor()
        executor.add_node(node)
        yield node, executor
    finally:
        if executor is not None:
            executor.shutdown(timeout_sec=1.0)
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
