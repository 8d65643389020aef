"""The executor every node spins in (`mlmpc_ros.spin`).

rclpy's EventsExecutor (rclpy.experimental, C++) by default: it waits on the middleware's
events and keeps its timers in C++, where SingleThreadedExecutor rebuilds a wait set of
every entity in Python at each wake-up (per message, per timer tick, per spin_once
timeout). Measured per sample of the graph: docs/BENCHMARKS.md, "Per-sample cost of the
graph". Same callbacks, in the same order per entity, on the node's one thread.

MLMPC_EXECUTOR=single (environment) picks SingleThreadedExecutor instead, e.g. to measure
the two side by side (mlmpc-profile-graph --env MLMPC_EXECUTOR=single).
"""
from __future__ import annotations

import os
import time

from rclpy.executors import Executor, SingleThreadedExecutor

ENV = 'MLMPC_EXECUTOR'
KINDS = ('events', 'single')
DEFAULT = 'events'


def make_executor(kind: str | None = None) -> Executor:
    kind = kind or os.environ.get(ENV) or DEFAULT
    if kind == 'events':
        from rclpy.experimental.events_executor import EventsExecutor
        return EventsExecutor()
    if kind == 'single':
        return SingleThreadedExecutor()
    raise ValueError(f'{ENV}={kind!r}: one of {", ".join(KINDS)}')


def spin_for(executor: Executor, seconds: float) -> None:
    """Every callback that comes due within `seconds`: spin_once runs only one, and a
    loop that does other work between spin_once calls (the launcher's) would otherwise
    fall behind a fleet's /diagnostics and answers."""
    until = time.monotonic() + seconds
    while (left := until - time.monotonic()) > 0:
        executor.spin_once(timeout_sec=left)
