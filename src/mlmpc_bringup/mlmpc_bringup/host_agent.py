"""A host agent (`mlmpc-host`): the nodes a deployment places on one host, started in this
process tree and supervised with the launcher's restart policy (host_nodes.HostNodes, as
the single launcher holds every host's).

The agent keeps its host's own folder (`--out`): the node logs, logs/pids.json and
logs/restarts.json, and, on the learner's host, the campaign's batch logs, trajectories
and summary.json. It joins the campaign of its key (run_folder.provisioned_id): it
beats on the graph (host_watch.py) and starts its nodes once it has heard a coordinator
of that campaign, so a host given another key never takes part; its learner is given the
coordinator's host timeout (from that beat), so it goes idle while the coordinator is
away (mlmpc_core.coordination). The nodes are managed:
the coordinator drives their lifecycle over DDS. A node that dies is restarted (bounded,
with a backoff, never after exit code 2) and the restart announced on /campaign/events,
signed, as the launcher does. A node that exits 0 was finalized by the coordinator; once
all have, the campaign is over here and the agent exits 0.

Started again on a folder that holds its campaign, the agent goes on with it: its nodes
come back (the learner's after the last finished batch) and are announced as replaced,
since the ones before died with the earlier agent. If the agent dies its nodes end with
it (parent death); SIGINT, SIGTERM and SIGHUP stop them cleanly.
"""
from __future__ import annotations

import json
import os
import time
from functools import partial
from pathlib import Path

from mlmpc_core.coordination import COORDINATOR
from mlmpc_ros.executors import spin_for

from .beats import Beats
from .deployment import Deployment
from .host_nodes import HostNodes, HostState, process_argv
from .layout import layout
from .ros_loop import LOOP_S, StopSignals, own_node
from .run_folder import provisioned_id
from .site_units import site_auth
from .supervise import BACKOFF_S, NotRestarted
from .unit_follower import GraphUnit, RestartReports, UnitFollower

# How long the nodes replaced at a rejoin wait to be announced for the plant's last START
# (it comes with discovery: the plant's events are transient-local).
ANNOUNCE_WAIT_S = 5.0


class AgentFailed(RuntimeError):
    def __init__(self, message: str, exit_code: int = 1):
        super().__init__(message)
        self.exit_code = exit_code


def run_agent(deployment: Deployment, host: str, units: list[GraphUnit], logs: Path,
              key_file, *, nodes_per_process: int = 1, node_params: dict | None = None,
              max_restarts: int = 3, backoff_s=BACKOFF_S, notify=print) -> int:
    """Run `host`'s nodes of these units (site_units: prepared, each in its folder on
    this host; logs: the host's own) until the coordinator has finalized them all (0) or
    a signal stops the agent (130, 128+N). AgentFailed: a node given up on (1; 2 if it
    exited with a bad config or parameter), a bad host or environment (2)."""
    if host not in deployment.hosts:
        raise AgentFailed(f'host {host!r} is not in the deployment (hosts: '
                          f"{', '.join(deployment.hosts)})", exit_code=2)
    by_name = {u.name: u for u in units}
    procs = [p for p in layout(list(by_name), nodes_per_process)
             if deployment.host_of(p.role) == host]
    resume = all(u.resume for u in units)
    earlier = _pids_left(logs / 'pids.json')  # nodes that died with an earlier agent
    os.environ.update(deployment.host_env(os.environ), ROS_LOG_DIR=str(logs / 'ros'))
    with StopSignals() as stop, own_node(f'mlmpc_host_{host}') as (node, executor):
        followers = {u.name: UnitFollower(u, node) for u in units}
        heard = {'coordinator': False, 'refused': set()}
        params = dict(node_params or {})

        def on_beat(doc):
            if doc['host'] == COORDINATOR and not heard['coordinator']:
                heard['coordinator'] = True
                params['learner'] = {'coordinator_timeout_s': float(doc.get('timeout_s', 0.0)),
                                     **params.get('learner', {})}
                notify('coordinator of this campaign heard')

        def on_refused(named, why):
            if named == COORDINATOR and why not in heard['refused']:
                heard['refused'].add(why)
                notify(f'refused a coordinator: {why}')

        beats = Beats(node, site_auth(key_file), host, on_beat, on_refused)
        notify(f'host {host}: processes {", ".join(p.name for p in procs)}; campaign '
               f'{provisioned_id(key_file)}; waiting for its coordinator')
        logs.mkdir(parents=True, exist_ok=True)
        with HostNodes(procs, logs, notify, RestartReports(followers, node),
                       max_restarts=max_restarts, backoff_s=backoff_s,
                       done_on_zero=True) as nodes:
            while nodes.state is not HostState.FINISHED:
                if stop:
                    return stop.interrupted().exit_code
                spin_for(executor, LOOP_S)
                now = time.monotonic()
                beats.poll(now, nodes.pids())
                if nodes.state is HostState.WAITING:
                    if not heard['coordinator']:
                        continue
                    nodes.start(partial(process_argv, units=by_name, params=params,
                                        logs=logs), resume=resume, word='joined')
                    joined = now
                if earlier and (all(f.current['batch'] for f in followers.values())
                                or now - joined > ANNOUNCE_WAIT_S):
                    nodes.replaced(earlier)  # in the batch the plant last started
                    earlier = {}
                try:
                    nodes.poll(now)
                except NotRestarted as exc:
                    raise AgentFailed(str(exc), 2 if exc.config_error else 1) from exc
            notify(f'host {host}: every node finalized; the campaign is over here')
            return 0


def _pids_left(path: Path) -> dict:
    try:
        return {str(k): int(v) for k, v in json.loads(path.read_text()).items()}
    except (OSError, ValueError, AttributeError):
        return {}
