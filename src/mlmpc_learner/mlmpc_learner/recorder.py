"""What a learner records of a batch: every topic the graph speaks on during it, each with
the QoS its publishers offer, into one MCAP file per batch (bag.BatchLogWriter).

The live and the passive learner share it; each decides what of what it hears is written
(`heard`), and when a batch's log opens and closes.
"""
from __future__ import annotations

import time
from pathlib import Path

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock as ClockMsg

from mlmpc_interfaces.msg import BatchEvent, ControlInput, Measurement, ModelUpdate
from mlmpc_learner.bag import BatchLogWriter
from mlmpc_ros import diagnostics, names, qos
from mlmpc_ros.convert import stamp_ns

# topic -> (message class, ROS type name, QoS): everything the graph says during a batch
RECORDED = {
    names.MEASUREMENT: (Measurement, 'mlmpc_interfaces/msg/Measurement', qos.SAMPLE),
    names.CONTROL_INPUT: (ControlInput, 'mlmpc_interfaces/msg/ControlInput', qos.SAMPLE),
    names.BATCH_EVENT: (BatchEvent, 'mlmpc_interfaces/msg/BatchEvent', qos.EVENT),
    names.MODEL: (ModelUpdate, 'mlmpc_interfaces/msg/ModelUpdate', qos.EVENT),
    names.LEARNER_EVENT: (BatchEvent, 'mlmpc_interfaces/msg/BatchEvent', qos.EVENT),
    names.MPC_EVENT: (BatchEvent, 'mlmpc_interfaces/msg/BatchEvent', qos.EVENT),
    names.SUPERVISOR_EVENT: (BatchEvent, 'mlmpc_interfaces/msg/BatchEvent', qos.EVENT),
    names.CLOCK: (ClockMsg, 'rosgraph_msgs/msg/Clock', qos.CLOCK_PUB),
    diagnostics.TOPIC: (DiagnosticArray, diagnostics.TYPE_NAME, diagnostics.QOS),  # unsigned
}


class BatchRecorder:
    """The subscriptions of every recorded topic (raw, so the log keeps the bytes as sent)
    and the open batch log. heard(topic, msg, raw, log_ns, pub_ns) gets each message
    while the node is active; the node writes what belongs to the batch."""

    def __init__(self, node, heard):
        self.node, self.heard = node, heard
        self.writer: BatchLogWriter | None = None
        self.held: list[bytes] = []
        for topic, (cls, _, profile) in RECORDED.items():
            node.create_subscription(cls, topic, lambda raw, topic=topic: self.receive(topic, raw),
                                     profile, raw=True)

    def receive(self, topic: str, raw: bytes) -> None:
        if not self.node.active:
            # the launcher's restart reports come once, as transient-local history when
            # this subscription is made (at configure): kept for when the node takes part
            if topic == names.SUPERVISOR_EVENT and self.node.configured:
                self.held.append(raw)
            return
        log_ns = time.time_ns()
        msg = deserialize_message(raw, RECORDED[topic][0])
        header = getattr(msg, 'header', None)
        pub_ns = stamp_ns(header.stamp) if header is not None else log_ns
        self.heard(topic, msg, raw, log_ns, pub_ns)

    def release_held(self) -> None:
        """What came while the node was not active is heard now, as if just sent."""
        held, self.held = self.held, []
        for raw in held:
            self.receive(names.SUPERVISOR_EVENT, raw)

    # --- the batch's log ---------------------------------------------------------------
    def open(self, path: Path, batch: int, custom_data: dict | None = None) -> None:
        """The log of `batch`: `path` once closed, `path`.tmp while it is written."""
        self.writer = BatchLogWriter(path, batch=batch, custom_data=custom_data)
        for topic, (_, type_name, profile) in RECORDED.items():
            self.writer.add_topic(topic, type_name, qos.describe(profile))

    @property
    def is_open(self) -> bool:
        return self.writer is not None

    @property
    def tmp_path(self) -> str:
        return str(self.writer.tmp_path) if self.writer is not None else ''

    def write(self, topic: str, raw: bytes, log_ns: int, pub_ns: int) -> None:
        if self.writer is not None:
            self.writer.write(topic, raw, log_ns, pub_ns)

    def close(self) -> Path:
        """The batch's log, complete, under its final name."""
        path, self.writer = self.writer.close(), None
        return path

    def close_incomplete(self, reason: str) -> Path | None:
        """A batch cut short: its log is finished under the .tmp name, marked incomplete,
        so nothing recorded is lost and every batch_NNN.mcap stays a whole batch."""
        if self.writer is None:
            return None
        tmp, self.writer = self.writer.close_incomplete(reason), None
        return tmp
