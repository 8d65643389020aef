"""The coordinator (`mlmpc-campaign --deployment FILE --coordinate`): the lifecycle manager
of a campaign whose nodes the hosts' agents start (host_agent.py). It starts nothing and
reads no other host's files: it waits for the agents' beats and nodes, brings every node
to active over DDS (lifecycle.py, as the launcher does), brings a replaced node up again
(a PID that changed in its agent's beat), reports a host whose beats stop for
`host_timeout_s`, counts the beats refused (another key, or none), and at the end shuts
every node down through its lifecycle.

Its own folder gets the campaign's summary from the graph's events: summary.json with
the learner's entry of each batch (from its signed END events), and the hosts' record
(lost, back, new agents, refused beats). Killed, it leaves the nodes alive and active;
started again with `--resume` it goes on with the same folder.
"""
from __future__ import annotations

import json
import os
import signal
import time

import rclpy
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from mlmpc_core.atomic import write_json
from mlmpc_ros.executors import make_executor, spin_for

from .beats import Beats
from .campaign import (LOOP_S, STOP_SIGNALS, CampaignFailed, GraphUnit, Interrupted,
                       UnitFollower)
from .deployment import Deployment
from .host_watch import COORDINATOR, HostWatch
from .layout import layout
from .lifecycle import LifecycleManager, TransitionFailed
from .run_folder import SUMMARY, RunPlan, prepare, provisioned_id

HOST_TIMEOUT_S = 5.0


class _Summary:
    """summary.json of the coordinator's folder: each batch's entry as the learner
    published it, kept across a resume."""

    def __init__(self, out_dir, campaign_id: str, resume: bool):
        self.path = out_dir / SUMMARY
        self.doc = {'campaign_id': campaign_id, 'from': 'the learner\'s signed events',
                    'batches': []}
        if resume and self.path.is_file():
            self.doc.update(json.loads(self.path.read_text()))
        self.entries = {int(e['batch']): e for e in self.doc['batches']}

    def add(self, entry: dict) -> None:
        self.entries[int(entry['batch'])] = entry
        self.write()

    def write(self, **more) -> None:
        self.doc.update(more, batches=[self.entries[b] for b in sorted(self.entries)])
        write_json(self.path, self.doc)


def finished(out_dir) -> bool:
    """The coordinator's folder holds a campaign it saw to the end (the nodes shut down)."""
    try:
        return 'done' in json.loads((out_dir / SUMMARY).read_text())
    except (OSError, ValueError):
        return False


def coordinate(deployment: Deployment, plan: RunPlan, key_file, *, progress=None,
               host_timeout_s: float = HOST_TIMEOUT_S, timeout_s: float | None = None,
               notify=print) -> dict:
    """Run the campaign of the key over the agents' nodes; returns the summary written.
    progress(batch, n_batches, entry) as each batch is learned. Raises CampaignFailed
    (exit code 2: a node refused a transition), Interrupted on a stop signal."""
    cfg = plan.cfg
    campaign = prepare(plan, key_file, campaign_id=provisioned_id(key_file))
    out = plan.out_dir
    os.environ.update(deployment.host_env(os.environ), ROS_LOG_DIR=str(out / 'logs' / 'ros'))
    timeout_s = 120.0 + 60.0 * int(cfg.batches) if timeout_s is None else timeout_s
    summary = _Summary(out, campaign.campaign_id, plan.resume)

    def learned(batch, n_batches, entry):
        summary.add(entry)
        if progress is not None:
            progress(batch, n_batches, entry)

    procs = layout([''])
    watch = HostWatch({h: [p.name for p in procs if p.role in on]
                       for h, on in deployment.hosts.items()}, host_timeout_s)
    stop: list[int] = []
    previous = {sig: signal.signal(sig, lambda signum, _frame: stop.append(signum))
                for sig in STOP_SIGNALS}
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = Node('campaign_coordinator')
    executor = make_executor()
    executor.add_node(node)
    started = time.monotonic()
    follower = None
    try:
        unit = GraphUnit('', cfg, out, campaign, plan.resume, learned)
        follower = UnitFollower(unit, node, learner_here=False)
        replaced: list[str] = []

        def on_refused(host, why):
            if watch.refuse(host) == 1:
                notify(f'refused the beats of a host calling itself {host!r}: {why}')

        beats = Beats(node, follower.auth, COORDINATOR,
                      lambda doc: replaced.extend(watch.beat(doc, time.monotonic(),
                                                             time.time())), on_refused)
        notify(f'coordinating campaign {campaign.campaign_id} over hosts '
               f"{', '.join(deployment.hosts)}")
        lifecycle = LifecycleManager(node, [n for p in procs for n in p.node_ids()], notify)
        while not follower.done:
            if stop:
                raise Interrupted(stop[0])
            spin_for(executor, LOOP_S)
            now = time.monotonic()
            beats.poll(now, {})
            if replaced:
                notify(f"node(s) {', '.join(replaced)} replaced: bringing them up again")
                lifecycle.restarted(list(dict.fromkeys(replaced)))
                replaced.clear()
            for host in watch.lost(now, time.time()):
                notify(f'host {host!r} lost: no beat for {host_timeout_s:g} s')
            try:
                lifecycle.poll()
            except TransitionFailed as exc:
                raise CampaignFailed(f'{exc}; the campaign is stopped (the node\'s log is on '
                                     f'its host)', exit_code=2) from exc
            if now - started > timeout_s:
                raise CampaignFailed(f'campaign not done after {timeout_s:.0f} s; still '
                                     f'not heard: {watch.missing() or "none"}')
        lifecycle.shutdown(executor)
        done = dict(follower.done)
        summary.write(done={k: v for k, v in done.items() if k != 'entry'},
                      **watch.report())
        if 'error' in done:
            raise CampaignFailed(f'learner stopped the campaign: {done["error"]}')
        return summary.doc
    finally:
        if follower is not None and not follower.done:  # what was heard, for a resume
            summary.write(**watch.report())
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()
        rclpy.try_shutdown()
        for sig, handler in previous.items():
            signal.signal(sig, handler)

