"""Replay of batch logs onto the graph: the recorded CDR bytes, with the recorded types and
QoS, in log-time order, including /clock (so nodes on sim time follow the log).

Pacing: the recorded pace (log time, the receive time as rosbag2 plays it) times a rate
factor, or ``rate=None``: as fast as the subscribers take it with nothing dropped. Then
every publisher is reliable keep-all and, every ``window`` messages, waits until each
matched subscriber has acknowledged them (``wait_for_all_acked``), so a reader never
falls more than a window behind in its DDS history. Keep the window below the readers'
history depth (the graph's smallest is the events' 50, mlmpc_ros.qos; default window 8).
"""
from __future__ import annotations

import importlib
import time
from dataclasses import dataclass
from pathlib import Path

from rclpy.duration import Duration
from rclpy.qos import DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile, \
    ReliabilityPolicy

from mcap.reader import make_reader

from mlmpc_learner.bag import BatchLogError, parse_qos_metadata, read_batch_log

__all__ = ['ReplayError', 'ReplayTopic', 'Replayer', 'message_class', 'qos_from_profiles',
           'load_messages']

_INFINITE_SEC = 9223372036


# Fast DDS acknowledges a reliable sample when the writer's next heartbeat asks for it;
# the default period is 3 s, which would make every wait_for_all_acked of --fast last
# seconds. The replay's own writers heartbeat every 5 ms (this process only).
_FASTDDS_PROFILE = """<?xml version="1.0" encoding="UTF-8"?>
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <data_writer profile_name="mlmpc_replay_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod><sec>0</sec><nanosec>5000000</nanosec></heartbeatPeriod>
    </times>
  </data_writer>
</profiles>
"""


def use_fast_heartbeat(workdir) -> None:
    """Point Fast DDS at a profile with a 5 ms writer heartbeat; call before rclpy.init.
    A profile file the user set already is left alone."""
    import os
    if os.environ.get('FASTRTPS_DEFAULT_PROFILES_FILE') or \
            os.environ.get('FASTDDS_DEFAULT_PROFILES_FILE'):
        return
    path = Path(workdir) / 'mlmpc_replay_fastdds.xml'
    path.write_text(_FASTDDS_PROFILE)
    os.environ['FASTRTPS_DEFAULT_PROFILES_FILE'] = str(path)


class ReplayError(RuntimeError):
    """The replay cannot go on; the message says why (no subscriber, no ack, bad log)."""


def message_class(type_name: str):
    """'pkg/msg/Name' -> the generated Python class (importlib of pkg.msg)."""
    parts = type_name.split('/')
    if len(parts) == 2:
        parts = [parts[0], 'msg', parts[1]]
    if len(parts) != 3:
        raise ReplayError(f'invalid ROS type name {type_name!r}')
    try:
        return getattr(importlib.import_module(f'{parts[0]}.{parts[1]}'), parts[2])
    except (ImportError, AttributeError) as exc:
        raise ReplayError(f'type {type_name} is not installed ({exc}); source the '
                          'workspace that defines it') from None


def _duration(d: dict):
    # infinite / unset durations keep rclpy's default (infinite, what was offered)
    if d['sec'] >= _INFINITE_SEC or (d['sec'] == 0 and d['nsec'] == 0):
        return None
    return Duration(seconds=d['sec'], nanoseconds=d['nsec'])


def qos_from_profiles(profiles: list) -> QoSProfile:
    """The rclpy profile to re-offer recorded ``offered_qos_profiles`` with (one per
    recorded publisher). As rosbag2 play adapts: reliable / transient-local only if every
    recorded publisher offered it; the deepest keep-last depth."""
    if not profiles:
        return QoSProfile(depth=10)
    rel = all(p['reliability'] == 'reliable' for p in profiles)
    tl = all(p['durability'] == 'transient_local' for p in profiles)
    p0 = profiles[0]
    keep_all = any(p['history'] == 'keep_all' for p in profiles)
    qos = QoSProfile(
        history=HistoryPolicy.KEEP_ALL if keep_all else HistoryPolicy.KEEP_LAST,
        depth=max(1, max(int(p['depth']) for p in profiles)),
        reliability=ReliabilityPolicy.RELIABLE if rel else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if tl else DurabilityPolicy.VOLATILE)
    for key in ('deadline', 'lifespan', 'liveliness_lease_duration'):
        d = _duration(p0[key])
        if d is not None:
            setattr(qos, key, d)
    if p0['liveliness'] in ('manual_by_topic',):
        qos.liveliness = LivelinessPolicy.MANUAL_BY_TOPIC
    return qos


@dataclass
class ReplayTopic:
    topic: str            # as recorded
    out: str              # as published (after remapping)
    type_name: str
    qos: QoSProfile
    count: int = 0        # messages of this topic to replay


def load_messages(paths, topics=None, exclude=(), remap=None):
    """(ReplayTopic by recorded name, [(path, [(log_time, topic, cdr)])]): one list per
    file, in the order given, each in log-time order.

    Each file is checked with read_batch_log first, so a damaged log is refused with its
    BatchLogError message instead of being replayed in part.
    """
    remap = dict(remap or {})
    want = set(topics) if topics else None
    plan, files = {}, []
    for path in paths:
        path = Path(path)
        read_batch_log(path)   # complete and consistent, or BatchLogError
        with open(path, 'rb') as fh:
            reader = make_reader(fh, validate_crcs=True)
            summary = reader.get_summary()
            for ch in summary.channels.values():
                if (want is not None and ch.topic not in want) or ch.topic in exclude:
                    continue
                type_name = summary.schemas[ch.schema_id].name
                try:
                    profiles = parse_qos_metadata(ch.metadata.get('offered_qos_profiles', ''))
                except ValueError as exc:
                    raise BatchLogError(f'{path}: {ch.topic}: {exc}') from None
                known = plan.get(ch.topic)
                if known is None:
                    plan[ch.topic] = ReplayTopic(ch.topic, remap.get(ch.topic, ch.topic),
                                                 type_name, qos_from_profiles(profiles))
                elif known.type_name != type_name:
                    raise BatchLogError(f'{path}: {ch.topic} is {type_name} here, '
                                        f'{known.type_name} in an earlier log')
            messages = []
            for _, channel, message in reader.iter_messages(log_time_order=True):
                if channel.topic in plan:
                    messages.append((message.log_time, channel.topic, message.data))
                    plan[channel.topic].count += 1
            files.append((path, messages))
    if want is not None:
        missing = sorted(want - set(plan))
        if missing:
            raise ReplayError(f'topics not in the logs: {", ".join(missing)}')
    return plan, files


class Replayer:
    """Publishes loaded messages from ``node`` (an rclpy Node the caller spins or not)."""

    def __init__(self, node, plan: dict, *, fast: bool, window: int = 8,
                 ack_timeout_s: float = 10.0):
        self.node, self.plan, self.fast = node, plan, fast
        self.window = max(1, int(window))
        self.ack_timeout = Duration(seconds=float(ack_timeout_s))
        self.pubs, self.pending = {}, {}
        for t in plan.values():
            qos = t.qos
            if fast:
                # no drop at the publisher: keep every unacknowledged sample; reliable
                # (a best-effort reader still matches a reliable writer)
                qos = QoSProfile(history=HistoryPolicy.KEEP_ALL, depth=t.qos.depth,
                                 reliability=ReliabilityPolicy.RELIABLE,
                                 durability=t.qos.durability)
            self.pubs[t.topic] = node.create_publisher(message_class(t.type_name), t.out, qos)
            self.pending[t.topic] = 0

    def wait_for_subscribers(self, minimum: int, timeout_s: float, spin=None) -> list:
        """Topics (published names) with fewer than ``minimum`` matched readers at the
        end of the wait; [] when all have them."""
        deadline = time.monotonic() + timeout_s
        while True:
            short = [self.plan[t].out for t, p in self.pubs.items()
                     if p.get_subscription_count() < minimum]
            if not short or time.monotonic() > deadline:
                return short
            (spin or time.sleep)(0.05)

    def _acked(self, topic: str) -> None:
        if not self.pubs[topic].wait_for_all_acked(self.ack_timeout):
            raise ReplayError(f'{self.plan[topic].out}: a subscriber did not acknowledge '
                              f'within {self.ack_timeout.nanoseconds / 1e9:.0f} s')
        self.pending[topic] = 0

    def flush(self) -> None:
        """Wait until every reader has acknowledged everything published (fast mode)."""
        for topic, n in self.pending.items():
            if n:
                self._acked(topic)

    def play(self, messages, rate: float | None = None, clock0=None) -> dict:
        """Publish ``messages`` ([(log_time, topic, cdr)]); ``rate`` None = fast.
        ``clock0`` (log_time, monotonic) anchors the pace, so several files played one
        after the other keep the recorded gaps. Returns {'messages', 'wall_s', 'per_topic'}."""
        if not messages:
            return {'messages': 0, 'wall_s': 0.0, 'per_topic': {}}
        t0 = time.monotonic()
        t0_log, t0_wall = clock0 or (messages[0][0], t0)
        per_topic = {}
        for log_time, topic, data in messages:
            if rate is not None:
                due = t0_wall + (log_time - t0_log) / 1e9 / rate
                delay = due - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
            self.pubs[topic].publish(data)   # raw CDR bytes: no re-serialisation
            per_topic[topic] = per_topic.get(topic, 0) + 1
            if self.fast:
                self.pending[topic] += 1
                if self.pending[topic] >= self.window:
                    self._acked(topic)
        if self.fast:
            self.flush()
        return {'messages': len(messages), 'wall_s': time.monotonic() - t0,
                'per_topic': per_topic}


def parse_remaps(items) -> dict:
    """['/a:=/b', ...] -> {'/a': '/b'} (names absolute, as the graph's are)."""
    out = {}
    for item in items or ():
        src, sep, dst = item.partition(':=')
        if not sep or not src.startswith('/') or not dst.startswith('/'):
            raise ReplayError(f'remap {item!r}: want /from:=/to')
        out[src] = dst
    return out

