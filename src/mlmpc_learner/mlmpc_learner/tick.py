"""The live learner's timer: it only looks at the supervisor's timeouts; everything else
happens as messages arrive.

Wall (steady) clock: on sim time a ROS-clock timer would never fire before the plant
publishes /clock, and the plant only starts when the learner asks it to. It fires every
TICK_S while a timeout can fall due soon (the graph at start-up, service calls and their
retries); while a batch runs, when its next timeout is due, and at least every
TICK_IDLE_S (samples move that timeout on without the timer being re-armed).
"""
from __future__ import annotations

import time

from rclpy.clock import Clock, ClockType

from mlmpc_core.supervision import BatchSupervisor, Phase

TICK_S = 0.1
TICK_IDLE_S = 1.0


def steady_timer(node, period_s: float, callback):
    return node.create_timer(period_s, callback, clock=Clock(clock_type=ClockType.STEADY_TIME))


def tick_period(sup: BatchSupervisor, active: bool, now: float) -> float:
    """Seconds until the supervisor's tick can change something."""
    if not active or sup.phase in (Phase.DONE, Phase.FAILED):
        return TICK_IDLE_S
    due = sup.next_timeout()
    if due is None:
        return TICK_S
    return min(max(due - now, TICK_S), TICK_IDLE_S)


class TickTimer:
    def __init__(self, node, callback):
        self.ns = int(TICK_S * 1e9)
        self.timer = steady_timer(node, TICK_S, callback)

    def arm(self, sup: BatchSupervisor, active: bool) -> None:
        """The timer at tick_period from now, if that changed its period."""
        ns = int(tick_period(sup, active, time.monotonic()) * 1e9)
        if abs(ns - self.ns) > 1_000_000:
            self.ns = ns
            self.timer.timer_period_ns = ns
            self.timer.reset()
