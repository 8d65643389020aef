"""The live learner of a campaign whose hosts' agents run the nodes under a coordinator
(mlmpc_core.coordination): it hears the coordinator's beats and begins no new run while
they are away, and aborts the run a lost host cut, on the coordinator's word."""
from __future__ import annotations

import json
import time

from rclpy.qos import QoSProfile, ReliabilityPolicy

from mlmpc_core.coordination import BEAT_TOPIC, COORDINATOR, CoordinatorGate, read_beat
from mlmpc_interfaces.msg import BatchEvent
from mlmpc_interfaces.srv import PlantCommand
from mlmpc_ros.auth import CampaignAuth
from mlmpc_ros.params import declare

# Best effort, so a beat after a cut link is delivered at once (a reliable reader holds
# it back until the lost ones are repaired, measured: more than 5 s after a 3 s cut), and
# a late joiner gets none from before it came. Every host beats on the one topic, and a
# reader takes one beat per wake-up: a depth of 1 let one host's beat overwrite another's
# not yet taken, and a busy coordinator took two such losses in a row for a host lost
# (seen with a 1 s host timeout). 64 holds every host's beats between two takes.
BEAT_QOS = QoSProfile(depth=64, reliability=ReliabilityPolicy.BEST_EFFORT)


def declare_coordinator(node) -> dict:
    """Declares coordinator_timeout_s (an agent gives it the coordinator's host timeout);
    its check."""
    declare(node, 'coordinator_timeout_s', 0.0, 'under a coordinator (its host timeout): no '
            'new run while its beats are away; 0: no coordinator', read_only=True)
    return {'coordinator_timeout_s': (lambda v: v >= 0, 'must be >= 0')}


class Coordinated:
    def __init__(self, node, do, plant_command):
        """do(actions): the node carries out the supervisor's actions; plant_command: the
        learner's client of /plant/command (run_start's, which RESETs the plant)."""
        self.node, self.do, self.plant_command = node, do, plant_command
        timeout_s = float(node.get_parameter('coordinator_timeout_s').value)
        self.gate = CoordinatorGate(timeout_s, time.monotonic())
        self.held = None  # the supervisor's step to the next run, while the coordinator is away
        # the site's beats carry the site's campaign id, a fleet unit's learner has its
        # unit's: the key alone tells a beat of this campaign
        self.beat_auth = CampaignAuth('', node.auth.key)
        if timeout_s > 0:
            node.create_subscription(BatchEvent, BEAT_TOPIC, self._beat, BEAT_QOS)

    def activated(self) -> None:
        """The coordinator (or a launcher) has just activated the learner."""
        self.held = None
        self.gate.heard(time.monotonic())

    def next_run(self, step) -> None:
        """step(now) -> actions: the supervisor's move to the next run (learned, aborted);
        now, or once the coordinator is heard again."""
        if self.gate.open(time.monotonic()):
            self.do(step(time.monotonic()))
            return
        self.held = step
        self.node.get_logger().warn(f'no beat of the coordinator for {self.gate.timeout_s:g} '
                                    's: no new run until one is heard')

    def _beat(self, ev: BatchEvent) -> None:
        doc = read_beat(ev.detail_json)
        if doc is None or doc['host'] != COORDINATOR or self.beat_auth.rejection(ev):
            return
        self.gate.heard(time.monotonic())
        if self.held is not None and self.node.active:
            step, self.held = self.held, None
            self.node.get_logger().info('the coordinator is heard again: the campaign goes on')
            self.do(step(time.monotonic()))

    def host_cut(self, ev: BatchEvent, run, recording: bool) -> str:
        """The reason, if `ev` (/campaign/events) is the coordinator's word that a lost host
        cut the run being recorded; then the plant's run is ABORTed too: on its own it would
        go on with held inputs to its last sample, and the batch could not run again
        before. '' for any other event."""
        if ev.event != BatchEvent.ABORTED or not recording or (ev.batch, ev.attempt) != \
                tuple(run) or self.node.auth.rejection(ev):
            return ''
        if self.plant_command.ready():
            self.plant_command.call(self.node.auth.sign(PlantCommand.Request(
                command='ABORT', who='learner', batch=run[0], attempt=run[1],
                sequence=time.time_ns())), lambda _future: None)
        return json.loads(ev.detail_json or '{}').get('reason', 'a host was lost')
