"""The coordinator (`mlmpc-campaign --deployment FILE --coordinate`): the lifecycle manager
of a campaign whose nodes the hosts' agents start (host_agent.py). It starts nothing and
reads no other host's files: it waits for the agents' beats and nodes, brings every node
to active over DDS and a replaced node up again (campaign_driver.CampaignDriver, as the
single launcher does; here a replaced node is a PID that changed in its agent's beat),
reports a host whose beats stop for `host_timeout_s`, counts the beats refused (another
key, or none), and at the end shuts every node down through its lifecycle.

Its own folder gets the campaign's summary from the graph's events: summary.json with
the learner's entry of each batch (from its signed END events; a fleet: one per unit
folder), and hosts.json, the hosts' record (lost, back, new agents, refused beats).
A host lost while a run is in progress cuts that run (mlmpc_core.coordination.cut_runs):
the coordinator says so on /campaign/events (ABORTED, signed), the learner aborts the
attempt and the batch runs again once the host's nodes are back. Killed, it leaves the
nodes alive and idle: its beats carry its host timeout, and a learner that hears none for
that long begins no new run. Started again with `--resume` it goes on with the same
folder (site_units.resumed: a fleet's units complete by then are followed to the end, not
run again).
"""
from __future__ import annotations

import json
import os
import time
from dataclasses import replace
from functools import partial
from pathlib import Path

from mlmpc_core.atomic import write_json
from mlmpc_core.coordination import COORDINATOR, cut_runs
from mlmpc_interfaces.msg import BatchEvent
from mlmpc_ros.executors import spin_for

from .beats import Beats
from .campaign_driver import CampaignDriver, CampaignFailed, DriverState
from .deployment import Deployment
from .host_watch import HostWatch
from .layout import layout
from .ros_loop import LOOP_S, StopSignals, own_node
from .run_folder import SUMMARY, provisioned_id
from .site_units import site_auth
from .unit_follower import GraphUnit, UnitFollower

HOST_TIMEOUT_S = 5.0
HOSTS = 'hosts.json'  # the hosts' record: lost, back, new agents, refused beats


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


def _cut(node, followers: dict, host: str, units: list[str], reason: str, notify) -> None:
    """The runs the lost host cut, announced: each unit's learner aborts its own."""
    started = {u: (f.current['batch'], f.current['attempt']) for u, f in followers.items()}
    for unit, (batch, attempt) in cut_runs(units, started,
                                           {u for u, f in followers.items() if f.done}).items():
        ev = BatchEvent(event=BatchEvent.ABORTED, batch=batch, attempt=attempt,
                        detail_json=json.dumps({'reason': reason, 'host': host}))
        ev.header.stamp = node.get_clock().now().to_msg()
        followers[unit].supervisor.publish(followers[unit].auth.sign(ev))
        notify(f'batch {batch} attempt {attempt}{f" of {unit}" if unit else ""} cut: it '
               'runs again once the host\'s nodes are back')


def coordinate(deployment: Deployment, units: list[GraphUnit], out, key_file, *,
               nodes_per_process: int = 1, progress=None,
               host_timeout_s: float = HOST_TIMEOUT_S, timeout_s: float | None = None,
               notify=print) -> dict:
    """Run the units' campaigns (site_units: prepared in this host's folder `out`) over
    the agents' nodes; returns the hosts' record (also in <out>/hosts.json).
    progress(unit, batch, n_batches, entry) as each batch is learned. Raises
    CampaignFailed (exit code 2: a node refused a transition), Interrupted on a stop
    signal."""
    out = Path(out)
    os.environ.update(deployment.host_env(os.environ), ROS_LOG_DIR=str(out / 'logs' / 'ros'))
    summaries = {u.name: _Summary(u.out_dir, u.campaign.campaign_id, u.resume) for u in units}

    def learned(unit, batch, n_batches, entry):
        summaries[unit].add(entry)
        if progress is not None:
            progress(unit, batch, n_batches, entry)

    procs = layout([u.name for u in units], nodes_per_process)
    watch = HostWatch({h: [p.name for p in procs if p.role in on]
                       for h, on in deployment.hosts.items()}, host_timeout_s)
    try:
        with StopSignals() as stop, own_node('campaign_coordinator') as (node, executor):
            started = time.monotonic()
            followers = {u.name: UnitFollower(replace(u, progress=partial(learned, u.name)),
                                              node, learner_here=False) for u in units}
            replaced: list[str] = []

            def on_refused(host, why):
                if watch.refuse(host) == 1:
                    notify(f'refused the beats of a host calling itself {host!r}: {why}')

            beats = Beats(node, site_auth(key_file), COORDINATOR,
                          lambda doc: replaced.extend(watch.beat(doc, time.monotonic(),
                                                                 time.time())), on_refused,
                          more={'timeout_s': host_timeout_s})
            notify(f'coordinating campaign {provisioned_id(key_file)} over hosts '
                   f"{', '.join(deployment.hosts)}")
            driver = CampaignDriver(
                node, followers, procs, notify, started=started, timeout_s=timeout_s,
                node_log=lambda _n: " (the node's log is on its host)",
                late=lambda: f'hosts not heard: {watch.missing() or "none"}')
            while driver.state is not DriverState.DONE:
                if stop:
                    raise stop.interrupted()
                spin_for(executor, LOOP_S)
                now = time.monotonic()
                beats.poll(now, {})
                if replaced:
                    notify(f"process(es) {', '.join(replaced)} replaced: bringing them up again")
                    driver.restarted(replaced)
                    replaced.clear()
                for host in watch.lost(now, time.time()):
                    why = f'host {host!r} lost: no beat for {host_timeout_s:g} s'
                    notify(why)
                    _cut(node, followers, host, [u for p in procs if p.role in
                                                 deployment.hosts[host] for u in p.units],
                         why, notify)
                driver.poll(now)
            driver.shutdown(executor)
            for name, f in followers.items():
                summaries[name].write(done={k: v for k, v in f.done.items() if k != 'entry'})
            failed = {n: f.done['error'] for n, f in followers.items() if 'error' in f.done}
            if failed:
                raise CampaignFailed(f'learner(s) stopped the campaign: {failed}')
            return watch.report()
    finally:
        write_json(out / HOSTS, watch.report())  # also what was heard before a stop
