"""The beats of the agents and the coordinator on the graph (host_watch.py says what they
carry): signed with the campaign's key, checked on receipt."""
from __future__ import annotations

import os

from rclpy.qos import QoSProfile, ReliabilityPolicy

from mlmpc_interfaces.msg import BatchEvent

from .host_watch import BEAT_S, BEAT_TOPIC, beat_detail, read_beat
from .hosts import start_time

# Only the latest beat matters: best effort, so a beat after a cut link is delivered at
# once (a reliable reader holds it back until the lost ones are repaired, measured: more
# than 5 s after a 3 s cut), and a late joiner gets none from before it came.
QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)


def own_identity() -> str:
    """This process, also across PID reuse: its PID and start time."""
    return f'{os.getpid()}:{start_time(os.getpid())}'


class Beats:
    def __init__(self, node, auth, host: str, on_beat, on_refused):
        """on_beat(doc) for a beat of this campaign; on_refused(host named, why) for one
        that does not verify."""
        self.node, self.auth, self.host = node, auth, host
        self.identity = own_identity()
        self.on_beat, self.on_refused = on_beat, on_refused
        self.pub = node.create_publisher(BatchEvent, BEAT_TOPIC, QOS)
        node.create_subscription(BatchEvent, BEAT_TOPIC, self._heard, QOS)
        self.next_at = 0.0

    def _heard(self, ev: BatchEvent) -> None:
        doc = read_beat(ev.detail_json)
        if doc is None or (doc['host'] == self.host and doc.get('agent') == self.identity):
            return
        why = self.auth.rejection(ev)
        if why:
            self.on_refused(doc['host'], why)
        else:
            self.on_beat(doc)

    def poll(self, now: float, nodes: dict[str, int]) -> None:
        """Beat, if one is due: the node processes running here now, {name: pid}."""
        if now < self.next_at:
            return
        self.next_at = now + BEAT_S
        ev = BatchEvent(event=BatchEvent.REPORT,
                        detail_json=beat_detail(self.host, self.identity, nodes))
        ev.header.stamp = self.node.get_clock().now().to_msg()
        self.pub.publish(self.auth.sign(ev))
