"""Health levels of the nodes, as /diagnostics reports them: which level (OK / WARN / ERROR)
a set of counters gives under thresholds, and why. Plain Python (no ROS): the nodes'
/diagnostics publisher (mlmpc_ros.diagnostics) and the operator screen (mlmpc_hmi) use it,
and it is unit-tested alone.

A threshold is a `Limit(warn, error)` on one numeric key: value >= warn gives WARN,
value >= error gives ERROR; a bound <= 0 (or None) is off. The defaults (DEFAULT_LIMITS)
are what a node uses unless its parameters `diag.<key>.warn` / `diag.<key>.error` say
otherwise (docs/OPERATIONS.md lists them).

Counters that only grow over a node's life (rejected measurements, dropped messages) are
judged by what they did lately: `RecentIncrease` gives the increase over the last
`window_s` seconds, so one stray message warns for a while and then clears.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Iterable, Mapping

# The levels of diagnostic_msgs/DiagnosticStatus (byte OK=0, WARN=1, ERROR=2, STALE=3).
OK, WARN, ERROR, STALE = 0, 1, 2, 3
LEVEL_NAMES = {OK: 'OK', WARN: 'WARN', ERROR: 'ERROR', STALE: 'STALE'}

# /diagnostics publishing period (wall seconds) and the window of RecentIncrease.
DEFAULT_PERIOD_S = 1.0
DEFAULT_WINDOW_S = 60.0
# The operator screen: a node whose last status is older than this is shown down.
DEFAULT_STALE_AFTER_S = 3.0


@dataclass(frozen=True)
class Limit:
    """WARN at value >= warn, ERROR at value >= error; a bound that is None or <= 0 is off."""
    warn: float | None = None
    error: float | None = None

    def level(self, value) -> int:
        if value is None:
            return OK
        try:
            v = float(value)
        except (TypeError, ValueError):
            return OK
        if math.isnan(v):
            return OK
        if self.error is not None and self.error > 0 and v >= self.error:
            return ERROR
        if self.warn is not None and self.warn > 0 and v >= self.warn:
            return WARN
        return OK

    def bound(self, level: int) -> float | None:
        return self.error if level == ERROR else self.warn


# Per node: key -> Limit. The keys are the key-values the node reports.
DEFAULT_LIMITS: dict[str, dict[str, Limit]] = {
    'plant': {
        # samples of the batch in progress that got the safe input because no input came
        'missed_samples': Limit(warn=1, error=10),
        # inputs of the batch in progress refused as malformed (shape, non-finite)
        'rejected_inputs': Limit(warn=1, error=10),
        # inputs that came after the plant had moved on, in the batch in progress
        'late_inputs': Limit(warn=1),
        # messages dropped (unsigned, another run) in the last window
        'dropped_recent': Limit(warn=1),
    },
    'mpc': {
        # QP update + solve time, 99th percentile over the batch, microseconds
        # (measured: ~340 us; docs/BENCHMARKS.md)
        'qp_solve_p99_us': Limit(warn=10_000, error=100_000),
        # samples of the batch in progress where the controller fell back to a safe input
        'fallbacks': Limit(warn=1, error=10),
        # non-finite measurements handed to the fallback path, in the last window
        'rejected_measurements_recent': Limit(warn=1),
        # measurements / requests dropped (unsigned, out of sequence), in the last window
        'dropped_recent': Limit(warn=1),
        # model updates refused, in the last window
        'rejected_updates_recent': Limit(warn=1),
    },
    'learner': {
        # estimator or update failures over the campaign (the model was kept)
        'failures': Limit(warn=1),
        # messages dropped by the recorder (unsigned, another run), in the last window
        'dropped_recent': Limit(warn=1),
    },
}

# Learner phases (mlmpc_core.supervision.Phase values) that are alarms of their own.
LEARNER_PHASE_LEVEL = {'failed': ERROR, 'aborting': WARN}


def level_of(values: Mapping, limits: Mapping[str, Limit]) -> tuple[int, list[str]]:
    """The worst level over the limited keys of `values`, and one reason per key at WARN
    or above ('missed_samples 3 >= 1'), worst first. Keys without a limit, and limited
    keys missing from `values`, count as OK."""
    found = []
    for key, limit in limits.items():
        lvl = limit.level(values.get(key))
        if lvl > OK:
            found.append((lvl, f'{key} {_fmt(values[key])} >= {_fmt(limit.bound(lvl))}'))
    found.sort(key=lambda f: -f[0])
    return (found[0][0] if found else OK), [why for _, why in found]


def worst(levels: Iterable[int]) -> int:
    return max(levels, default=OK)


def summary(level: int, reasons: list[str]) -> str:
    """The status message: 'OK', or the reasons."""
    return 'OK' if level == OK or not reasons else '; '.join(reasons)


def learner_level(phase: str, model_update: str) -> tuple[int, list[str]]:
    """What the learner's state says by itself: a failed campaign is an ERROR, an aborted
    attempt being set aside and a model that was kept (not accepted) a WARN."""
    found = []
    if phase in LEARNER_PHASE_LEVEL:
        found.append((LEARNER_PHASE_LEVEL[phase], f'phase {phase}'))
    if model_update.startswith('kept'):
        found.append((WARN, f'model {model_update}'))
    found.sort(key=lambda f: -f[0])
    return (found[0][0] if found else OK), [why for _, why in found]


def is_stale(last_seen: float | None, now: float,
             after_s: float = DEFAULT_STALE_AFTER_S) -> bool:
    """A node is down when its last status is older than `after_s` (or never came)."""
    return last_seen is None or now - last_seen > after_s


class RecentIncrease:
    """How much a counter that only grows went up over the last `window_s` seconds.

    `update(value, now)` is called periodically with the counter's current value and the
    caller's clock (seconds). Until a whole window has been watched, the baseline is
    `start` (the counter's value when the node started: 0). A value below the last one
    (the counter was reset) starts afresh from 0."""

    def __init__(self, window_s: float = DEFAULT_WINDOW_S, start: float = 0.0):
        if not window_s > 0:
            raise ValueError(f'window_s must be > 0, got {window_s!r}')
        self.window_s = float(window_s)
        self._seen: deque[tuple[float, float]] = deque([(-math.inf, float(start))])

    def update(self, value: float, now: float) -> float:
        value = float(value)
        if value < self._seen[-1][1]:
            self._seen = deque([(-math.inf, 0.0)])
        self._seen.append((float(now), value))
        # the baseline: the newest value seen at or before the window's start
        while len(self._seen) >= 2 and self._seen[1][0] <= now - self.window_s:
            self._seen.popleft()
        return value - self._seen[0][1]


# Per node: the counters that only grow (or grow until the end of a batch); each gets a
# '<key>_recent' value, its increase over the last window, which the limits look at.
CUMULATIVE = {
    'plant': ('dropped',),
    'mpc': ('rejected_measurements', 'dropped', 'rejected_updates'),
    'learner': ('dropped',),
}


class NodeHealth:
    """One node's level: its reported values (a dict), the '<key>_recent' of its
    cumulative counters, the limits, and (learner) its phase and model update.

    `evaluate(values, now)` -> (level, message, values with the '_recent' keys added)."""

    def __init__(self, role: str, limits: Mapping[str, Limit] | None = None,
                 window_s: float = DEFAULT_WINDOW_S):
        if role not in DEFAULT_LIMITS:
            raise ValueError(f'unknown node role {role!r} (one of {sorted(DEFAULT_LIMITS)})')
        self.role = role
        self.limits = dict(DEFAULT_LIMITS[role] if limits is None else limits)
        self.recent = {key: RecentIncrease(window_s) for key in CUMULATIVE[role]}

    def evaluate(self, values: Mapping, now: float) -> tuple[int, str, dict]:
        out = dict(values)
        for key, counter in self.recent.items():
            if out.get(key) is not None:
                out[f'{key}_recent'] = int(counter.update(out[key], now))
        level, reasons = level_of(out, self.limits)
        if self.role == 'learner':
            lvl, why = learner_level(str(out.get('phase', '')), str(out.get('model_update', '')))
            reasons = why + reasons if lvl >= level else reasons + why  # worst first
            level = max(level, lvl)
        return level, summary(level, reasons), out


def _fmt(v) -> str:
    if isinstance(v, float):
        return f'{v:.6g}'
    return str(v)
