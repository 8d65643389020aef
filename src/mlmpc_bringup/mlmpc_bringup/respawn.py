"""Supervised restarts of one node, as a ROS launch file's `respawn=True` with a bound.

A pure state machine (no processes, no clock of its own: the caller passes `now`), so the
decisions are unit-tested without ROS:

    RUNNING --on_exit--> BACKING_OFF --restarted--> RUNNING
          \\--on_exit (budget spent, or a config error)--> GAVE_UP
"""
from __future__ import annotations

import enum
from collections import deque
from dataclasses import dataclass

# run_node's exit code for a bad config or parameter: the same argv fails the same way.
CONFIG_ERROR_EXIT = 2


class NodeState(enum.Enum):
    RUNNING = 'running'
    BACKING_OFF = 'backing_off'
    GAVE_UP = 'gave_up'


@dataclass(frozen=True)
class Restart:
    """Start the node again at `at` (the caller's clock), after `delay_s`."""
    at: float
    delay_s: float
    restart: int   # this is restart `restart` of `limit`
    limit: int


@dataclass(frozen=True)
class GiveUp:
    reason: str


class RestartPolicy:
    """At most `max_restarts` restarts (within any `window_s` seconds; None: over the whole
    campaign), the n-th after backoff_s[n-1] (the last value repeats)."""

    def __init__(self, max_restarts: int = 3, backoff_s=(0.5, 1.0, 2.0),
                 window_s: float | None = None):
        if int(max_restarts) != max_restarts or max_restarts < 0:
            raise ValueError(f'max_restarts must be an integer >= 0, got {max_restarts!r}')
        backoff_s = tuple(float(b) for b in backoff_s)
        if any(not b >= 0 for b in backoff_s):
            raise ValueError(f'backoff_s must be >= 0, got {backoff_s!r}')
        if window_s is not None and not window_s > 0:
            raise ValueError(f'window_s must be > 0 or None, got {window_s!r}')
        self.max_restarts = int(max_restarts)
        self.backoff_s = backoff_s or (0.0,)
        self.window_s = window_s
        self.state = NodeState.RUNNING
        self.pending: Restart | None = None
        self.gave_up: GiveUp | None = None
        self._restarted_at: deque[float] = deque()

    @property
    def restarts(self) -> int:
        """Restarts that count against the budget now."""
        return len(self._restarted_at)

    def on_exit(self, code: int, now: float) -> Restart | GiveUp:
        """The node ended (not asked to): restart it, or give up."""
        if self.state is not NodeState.RUNNING:
            raise RuntimeError(f'on_exit in state {self.state.name}: the node is not running')
        if code == CONFIG_ERROR_EXIT:
            return self._give_up(f'exit code {code} means a bad config or parameter, '
                                 'which a restart would not fix')
        if self.window_s is not None:
            while self._restarted_at and self._restarted_at[0] <= now - self.window_s:
                self._restarted_at.popleft()
        if len(self._restarted_at) >= self.max_restarts:
            within = f' within {self.window_s:g} s' if self.window_s is not None else ''
            return self._give_up(f'gave up after {len(self._restarted_at)} restart'
                                 f'{"" if len(self._restarted_at) == 1 else "s"}{within} '
                                 f'(limit {self.max_restarts})')
        n = len(self._restarted_at) + 1
        delay = self.backoff_s[min(n, len(self.backoff_s)) - 1]
        self.pending = Restart(at=now + delay, delay_s=delay, restart=n,
                               limit=self.max_restarts)
        self.state = NodeState.BACKING_OFF
        return self.pending

    def due(self, now: float) -> bool:
        """True once a pending restart's backoff has passed."""
        return self.state is NodeState.BACKING_OFF and now >= self.pending.at

    def restarted(self, now: float) -> None:
        """The caller started the node again."""
        if self.state is not NodeState.BACKING_OFF:
            raise RuntimeError(f'restarted in state {self.state.name}: no restart pending')
        self._restarted_at.append(now)
        self.pending = None
        self.state = NodeState.RUNNING

    def _give_up(self, reason: str) -> GiveUp:
        self.state = NodeState.GAVE_UP
        self.gave_up = GiveUp(reason)
        return self.gave_up
