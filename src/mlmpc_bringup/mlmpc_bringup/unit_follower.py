"""What a launcher, a host agent or the coordinator follows of each batch unit it runs:
the unit itself (GraphUnit), its learner's progress and end and its plant's last START
(UnitFollower), and the restart records of the processes that host its nodes, announced
on its /campaign/events, signed (RestartReports)."""
from __future__ import annotations

import json
import sys
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path

from rclpy.node import Node

from mlmpc_core.atomic import write_json
from mlmpc_interfaces.msg import BatchEvent
from mlmpc_ros import names, qos
from mlmpc_ros.auth import CampaignAuth

from .layout import GraphProcess
from .run_folder import Campaign


@dataclass
class GraphUnit:
    """One batch unit the launcher runs: its name ('' : the single campaign, at the root
    namespace; else its namespace, e.g. 'unit_01'), config, folder and identity.
    progress(batch, n_batches, entry) is called as each of its batches is learned;
    node_params: this unit's own node parameters, over the graph's."""
    name: str
    cfg: object  # its Settings
    out_dir: Path
    campaign: Campaign
    resume: bool = False
    progress: object = None
    node_params: dict = field(default_factory=dict)

    @property
    def config_file(self) -> Path:
        return self.out_dir / 'config.yaml'


class UnitFollower:
    """What the launcher hears from one unit: its learner's progress and end, the
    plant's last START (for the restart records); and its channel for restart reports."""

    def __init__(self, unit: GraphUnit, node: Node, learner_here: bool = True):
        """learner_here: the unit's learner writes to unit.out_dir (events naming another
        folder are another campaign's); False: the learner keeps a folder of its own on
        its host, and the campaign is told by its id and key alone."""
        self.unit = unit
        self.learner_here = learner_here
        self.auth = CampaignAuth.from_files(unit.campaign.campaign_id,
                                            str(unit.campaign.key_file))
        self.n_batches = int(unit.cfg.batches)
        self.done: dict = {}
        self.current = {'batch': 0, 'attempt': 0}
        self.warned: set = set()
        self.restarts: list[dict] = []
        self.earlier = 0  # a resumed campaign's restarts.json goes on
        restarts = self.restarts_file
        if unit.resume and restarts.is_file():
            self.restarts = json.loads(restarts.read_text())
            self.earlier = len(self.restarts)
        topic = partial(names.in_unit, unit=unit.name)
        node.create_subscription(BatchEvent, topic(names.LEARNER_EVENT), self.on_learner_event,
                                 qos.EVENT)
        node.create_subscription(BatchEvent, topic(names.BATCH_EVENT), self.on_plant_event,
                                 qos.EVENT)
        self.supervisor = node.create_publisher(BatchEvent, topic(names.SUPERVISOR_EVENT),
                                                qos.EVENT)

    @property
    def restarts_file(self) -> Path:
        return self.unit.out_dir / 'logs' / 'restarts.json'

    def on_learner_event(self, ev: BatchEvent) -> None:
        detail = json.loads(ev.detail_json) if ev.detail_json else {}
        if self.learner_here and detail.get('out_dir') != str(self.unit.out_dir):
            return  # another campaign's learner on this domain
        why = self.auth.rejection(ev)
        if why:
            if why not in self.warned:  # say it once: a learner that does not sign never ends
                self.warned.add(why)
                topic = names.in_unit(names.LEARNER_EVENT, self.unit.name)
                print(f'launcher: ignoring events on {topic} that name this folder: {why}',
                      file=sys.stderr, flush=True)
            return
        if ev.event in (BatchEvent.END, BatchEvent.CAMPAIGN_DONE) and 'entry' in detail \
                and self.unit.progress is not None:
            self.unit.progress(ev.batch, self.n_batches, detail['entry'])
        if ev.event == BatchEvent.CAMPAIGN_DONE:
            self.done.update(detail)

    def on_plant_event(self, ev: BatchEvent) -> None:
        if ev.event == BatchEvent.START and not self.auth.rejection(ev):
            self.current.update(batch=int(ev.batch), attempt=int(ev.attempt))

    def batch_in_progress(self) -> dict:
        return _batch_in_progress(self.unit.out_dir, self.current)

    def report_restart(self, node: Node, record: dict) -> None:
        """Announce a restart of this unit's node (signed) and add it to the record."""
        self.supervisor.publish(self.auth.sign(_restart_event(node, record)))
        self.restarts.append(record)
        write_json(self.restarts_file, self.restarts)


class RestartReports:
    """The restarts of processes, for the units whose nodes each hosts: what a record keeps
    from the moment a process died (`at_death`: the batch each of its units was in), and
    the record announced and kept by each of those units (`report`)."""

    def __init__(self, followers: dict, node: Node):
        self.followers, self.node = followers, node

    def at_death(self, proc: GraphProcess) -> dict:
        return {'in_progress': {u: self.followers[u].batch_in_progress() for u in proc.units}}

    def report(self, proc: GraphProcess, record: dict) -> None:
        """A restart of `proc` (supervise.Supervisor's record, with at_death's part)."""
        batches = record.pop('in_progress')
        record['node'] = proc.role
        if proc.container:
            record['process'] = proc.name
        for unit in proc.units:
            self.followers[unit].report_restart(self.node, {**record, **batches[unit]})


def _batch_in_progress(out_dir: Path, current: dict) -> dict:
    """The batch (and attempt) a restart falls in: the plant's last START; before the
    launcher has heard one (discovery takes a second or two), the batch after the last
    finished log (attempt 0: not known)."""
    finished = [int(p.name[6:9]) for p in out_dir.glob('batch_[0-9][0-9][0-9].mcap')]
    after_finished = max(finished, default=0) + 1
    if current['batch'] >= after_finished:
        return dict(current)
    return {'batch': after_finished, 'attempt': 0}


def _restart_event(node: Node, record: dict) -> BatchEvent:
    ev = BatchEvent(event=BatchEvent.NODE_RESTARTED, batch=record['batch'],
                    attempt=record['attempt'],
                    detail_json=json.dumps({k: record[k] for k in (
                        'node', 'exit_code', 'pid_old', 'pid_new', 'restart', 'died_at_wall',
                        'restarted_at_wall')}))
    ev.header.stamp = node.get_clock().now().to_msg()
    return ev
