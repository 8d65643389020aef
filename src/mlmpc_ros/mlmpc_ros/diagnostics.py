"""/diagnostics of a node, the ROS convention (diagnostic_msgs/DiagnosticArray, about 1 Hz),
built directly: diagnostic_updater is not in the pip ROS.

A node makes one `DiagnosticsPublisher(node, role, status)`: `status()` returns the node's
counters as a dict (read from the node's own attributes, where they live); every
`diag.period_s` of wall time (a steady-clock timer: the nodes run on sim time, which
stands still between batches) the publisher turns them into one DiagnosticStatus:

- level OK / WARN / ERROR from mlmpc_core.health (thresholds `diag.<key>.warn` and
  `diag.<key>.error`, node parameters whose defaults are health.DEFAULT_LIMITS; 0 = off),
- message 'OK' or the reasons ('missed_samples 2 >= 1'),
- name '<node>: health', hardware_id the campaign id (the unit the node belongs to),
- values: every counter as a KeyValue (numbers as text), plus 'node' (the role), 'pid'
  and the '<key>_recent' counts the levels look at.

A status callback that raises gives an ERROR status that says so; the node goes on.
`alarm()`, if given, returns None or a (level, message) that overrides a lower level:
a managed node's lifecycle (not active: WARN; a transition failed: ERROR, with why).

QoS (QOS): reliable, volatile, keep last 10, as diagnostic_updater publishes: a status
is only meaningful now, and a reader that joins late waits one period for the next.
"""
from __future__ import annotations

import math
import os
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from mlmpc_core import health
from mlmpc_ros import names
from mlmpc_ros.params import declare

TOPIC = names.DIAGNOSTICS
TYPE_NAME = 'diagnostic_msgs/msg/DiagnosticArray'
QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                 reliability=ReliabilityPolicy.RELIABLE,
                 durability=DurabilityPolicy.VOLATILE)

__all__ = ['DiagnosticsPublisher', 'QOS', 'TOPIC', 'TYPE_NAME', 'controller_values', 'file_bytes',
           'key_values', 'status_values', 'level_of_status']


def file_bytes(path) -> int:
    """Size of a file being written, 0 if it is not there (renamed, not opened yet)."""
    try:
        return os.path.getsize(path) if path else 0
    except OSError:
        return 0


def controller_values(stats: dict) -> dict:
    """The MPC's key-values from its controller's stats() (empty before the first batch)."""
    qp = stats.get('qp_solve_us') or {}
    return {'qp_solve_median_us': qp.get('median'), 'qp_solve_p99_us': qp.get('p99'),
            'fallbacks': int(stats.get('fallback_count', 0))}


def _text(value) -> str:
    if value is None:
        return ''
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, float):
        return 'nan' if math.isnan(value) else f'{value:.6g}'
    return str(value)


def key_values(values: dict) -> list[KeyValue]:
    return [KeyValue(key=str(k), value=_text(v)) for k, v in values.items()]


def status_values(status: DiagnosticStatus) -> dict:
    """A received status's key-values as {key: text}."""
    return {kv.key: kv.value for kv in status.values}


def level_of_status(status: DiagnosticStatus) -> int:
    """The level byte of a status as an int (rclpy gives b'\\x01')."""
    lvl = status.level
    return lvl[0] if isinstance(lvl, (bytes, bytearray)) else int(lvl)


class DiagnosticsPublisher:
    """Publishes `node`'s health on /diagnostics on a wall-clock timer (see the module)."""

    def __init__(self, node, role: str, status, alarm=None):
        self.node, self.role, self.status, self.alarm = node, role, status, alarm
        declare(node, 'diag.period_s', health.DEFAULT_PERIOD_S,
                '/diagnostics: wall seconds between two statuses', read_only=True)
        declare(node, 'diag.window_s', health.DEFAULT_WINDOW_S,
                '/diagnostics: counters that only grow warn while they grew in this many '
                'wall seconds (the *_recent values)', read_only=True)
        self.limit_params = {}
        for key, limit in health.DEFAULT_LIMITS[role].items():
            for bound in ('warn', 'error'):
                name = f'diag.{key}.{bound}'
                default = getattr(limit, bound)
                declare(node, name, float(default or 0.0),
                        f'/diagnostics: {key} at or above this gives {bound.upper()} '
                        '(0 = off)')
                self.limit_params[name] = (key, bound)
        period = float(node.get_parameter('diag.period_s').value)
        window = float(node.get_parameter('diag.window_s').value)
        if not period > 0 or not window > 0:
            raise SystemExit(f'{node.get_name()}: parameters diag.period_s and diag.window_s '
                             'must be > 0')
        self.health = health.NodeHealth(role, self._limits(), window)
        self.hardware_id = (node.get_parameter('campaign_id').value
                            if node.has_parameter('campaign_id') else '')
        # 'plant: health', or 'unit_01/plant: health' in a fleet
        self.name = f'{node.get_fully_qualified_name().lstrip("/")}: health'
        self.pub = node.create_publisher(DiagnosticArray, TOPIC, QOS)
        self.timer = node.create_timer(period, self.publish,
                                       clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _limits(self) -> dict:
        bounds: dict = {}
        for name, (key, bound) in self.limit_params.items():
            bounds.setdefault(key, {})[bound] = float(self.node.get_parameter(name).value)
        return {key: health.Limit(**b) for key, b in bounds.items()}

    def make_status(self) -> DiagnosticStatus:
        try:
            self.health.limits = self._limits()  # the parameters may have been set since
            level, message, values = self.health.evaluate(self.status(), time.monotonic())
        except Exception as exc:  # a status that cannot be read is itself an alarm
            level, message, values = health.ERROR, f'status not available: {exc!r}', {}
        alarm = self.alarm() if self.alarm is not None else None
        if alarm is not None and alarm[0] > level:
            level, message = alarm
        values = {'node': self.role, 'pid': os.getpid(), **values}
        return DiagnosticStatus(level=bytes([level]), name=self.name, message=message,
                                hardware_id=self.hardware_id, values=key_values(values))

    def publish(self) -> None:
        msg = DiagnosticArray(status=[self.make_status()])
        msg.header.stamp = self.node.get_clock().now().to_msg()
        self.pub.publish(msg)
