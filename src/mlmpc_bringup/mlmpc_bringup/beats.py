"""The beats of the agents and the coordinator on the graph (mlmpc_core.coordination says
what they carry): signed with the campaign's key, checked on receipt."""
from __future__ import annotations

import os

from mlmpc_core.coordination import BEAT_S, BEAT_TOPIC, beat_detail, read_beat
from mlmpc_interfaces.msg import BatchEvent
from mlmpc_learner.coordinated import BEAT_QOS as QOS  # the learner hears the coordinator's

from .hosts import start_time


def own_identity() -> str:
    """This process, also across PID reuse: its PID and start time."""
    return f'{os.getpid()}:{start_time(os.getpid())}'


class Beats:
    def __init__(self, node, auth, host: str, on_beat, on_refused, more: dict | None = None):
        """on_beat(doc) for a beat of this campaign; on_refused(host named, why) for one
        that does not verify; more: what else every beat of this sender carries."""
        self.node, self.auth, self.host = node, auth, host
        self.more = more or {}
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
                        detail_json=beat_detail(self.host, self.identity, nodes, **self.more))
        ev.header.stamp = self.node.get_clock().now().to_msg()
        self.pub.publish(self.auth.sign(ev))
