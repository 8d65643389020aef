"""Run a campaign through the node graph: plant, MPC and learner as three OS processes;
or a fleet of units, each with its own three nodes in its namespace, hosted in unit
containers (layout.py, container.py).

The launcher is a small rclpy node of its own: it listens to /learner/events for progress
and the end of the campaign, and publishes on /campaign/events when it restarts a node;
it never touches the control loop. It is the nodes' lifecycle manager (lifecycle.py):
it configures and activates plant, MPC and learner, reports a node that refuses a
transition, brings a replacement node through the same transitions, and shuts every node
down through its lifecycle at the end. It supervises its nodes as a launch file with
`respawn=True` would (bounded restarts with a backoff, respawn.RestartPolicy). SIGINT,
SIGTERM or SIGHUP end every child by its PID (SIGINT, wait, SIGKILL what is left); if
the launcher is killed outright the kernel's parent-death signal ends them. Finished MCAP
files stay readable because each is renamed into place only once complete.
"""
from __future__ import annotations

import json
import signal
import sys
import time
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path

import rclpy
from ament_index_python.packages import get_package_share_directory
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from mlmpc_core.atomic import write_json
from mlmpc_core.summary import load_campaign
from mlmpc_interfaces.msg import BatchEvent
from mlmpc_ros import names, qos
from mlmpc_ros.executors import make_executor, spin_for
from mlmpc_ros.auth import CampaignAuth

from .hmi import HmiChild
from .hosts import HostsError
from .layout import GraphProcess, layout
from .lifecycle import LifecycleManager, TransitionFailed
from .lifecycle_plan import UnitsInTurn
from .nodes import GRAPH, executable, graph_node
from .placement import Placement
from .processes import ChildCrashed, Children  # noqa: F401  (ChildCrashed: for callers)
from .run_folder import Campaign, plan_run, prepare, write_config  # noqa: F401
from .supervise import BACKOFF_S, NotRestarted, Supervisor, wall_iso

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
LOOP_S = 0.05


class CampaignFailed(RuntimeError):
    """exit_code: 1, or 2 when a node refused a lifecycle transition (its config, key
    or parameters are wrong: running again unchanged would only repeat it)."""

    def __init__(self, message: str, exit_code: int = 1):
        super().__init__(message)
        self.exit_code = exit_code


class Interrupted(KeyboardInterrupt):
    """The launcher was asked to stop by a signal; every node has been stopped."""

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = int(signum)

    @property
    def signal_name(self) -> str:
        return signal.Signals(self.signum).name

    @property
    def exit_code(self) -> int:
        return 130 if self.signum == signal.SIGINT else 128 + self.signum


def _yaml_str(value) -> str:
    """A -p value the ROS argument parser keeps a string (an id like '0123' or '1e5'
    would otherwise become a number)."""
    return "'" + str(value).replace("'", "''") + "'"


def node_ros_args(name: str, config_file: Path, out_dir: Path, params: dict,
                  campaign: Campaign | None = None, managed: bool = False) -> list[str]:
    """The arguments of node `name` after --ros-args. managed: a lifecycle manager (the
    launcher) drives the node's transitions; otherwise it configures and activates
    itself (`autostart`)."""
    package, _exe = GRAPH[name]
    args = ['--params-file', str(Path(get_package_share_directory(package)) / 'config'
                                 / f'{name}.yaml'),
            '-p', f'config_file:={config_file}',
            '-p', f'autostart:={str(not managed).lower()}']
    if name == 'learner':
        args += ['-p', f'out_dir:={out_dir}']
        if campaign is not None:  # this launcher reports restarts on /campaign/events
            args += ['-p', 'launcher_events:=true']
    if campaign is not None:
        args += ['-p', f'campaign_id:={_yaml_str(campaign.campaign_id)}',
                 '-p', f'auth_key_file:={_yaml_str(campaign.key_file)}']
    for key, value in params.get(name, {}).items():
        args += ['-p', f'{key}:={value}']
    return args


def node_argv(name: str, config_file: Path, out_dir: Path, params: dict,
              campaign: Campaign | None = None, managed: bool = False) -> list[str]:
    """The command line of node `name` as a process of its own (node_ros_args)."""
    return [executable(*GRAPH[name]), '--ros-args',
            *node_ros_args(name, config_file, out_dir, params, campaign, managed)]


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


def run_ros(cfg, out_dir, *, node_params: dict | None = None, progress=None,
            timeout_s: float | None = None, campaign: Campaign | None = None,
            resume: bool = False, respawn: bool = True, max_restarts: int = 3,
            backoff_s=BACKOFF_S, notify=None, hmi_port: int | None = None,
            deployment=None) -> dict:
    """Run cfg.batches batches through the graph; returns the campaign (load_campaign).

    node_params: {'plant': {'timing_mode': 'realtime', ...}, ...} extra node parameters.
    progress(batch, n_batches, entry) is called as each batch is learned.
    campaign: the folder's identity, made by run_folder.prepare (None: a fresh folder is
    prepared here, and one that holds a campaign refused). resume: the folder holds the
    campaign to continue (node logs are appended to).
    respawn: restart a node that dies, at most max_restarts times each, after backoff_s;
    False: a dead node ends the campaign. notify(line): supervision messages (default
    stdout). hmi_port: also run the operator screen there (mlmpc_bringup.hmi: respawned,
    never part of the campaign's success). deployment: the host each node runs on
    (deployment.Deployment; None: all here); this process then runs on the launcher's
    host, so it must not have used DDS before (run it as a process of its own). Raises
    Interrupted on SIGINT/SIGTERM/SIGHUP, after stopping every node."""
    out_dir = Path(out_dir).resolve()
    if campaign is None:
        campaign = prepare(plan_run(out_dir, cfg))
    if deployment is not None and hmi_port is not None:
        raise CampaignFailed('--hmi with --deployment is not supported: the screen serves '
                             "on this host's loopback, the graph runs on other hosts",
                             exit_code=2)
    unit = GraphUnit('', cfg, out_dir, campaign, resume, progress)
    result = run_graph([unit], out_dir / 'logs', node_params=node_params, timeout_s=timeout_s,
                       respawn=respawn, max_restarts=max_restarts, backoff_s=backoff_s,
                       notify=notify, hmi_port=hmi_port, deployment=deployment)
    done = result['units']['']
    if 'error' in done:
        raise CampaignFailed(f'learner stopped the campaign: {done["error"]}')
    doc = load_campaign(out_dir)
    doc.update(wall_s=result['wall_s'], exit_codes=result['exit_codes'],
               failures=done.get('failures', []), restarts=done['restarts'])
    return doc


def run_graph(units: list[GraphUnit], logs: Path, *, nodes_per_process: int = 1,
              node_params: dict | None = None, timeout_s: float | None = None,
              respawn: bool = True,
              max_restarts: int = 3, backoff_s=BACKOFF_S, notify=None,
              hmi_port: int | None = None, deployment=None) -> dict:
    """Run the units' campaigns through one graph (layout.layout: the processes, and the
    nodes each hosts); returns {'units': {unit name: its learner's CAMPAIGN_DONE detail
    plus 'restarts'}, 'wall_s', 'exit_codes'} once every unit is done. A unit whose
    learner gave up has 'error' in its detail; the other units go on. timeout_s: None,
    2 min plus 1 min per batch, times half the units (lockstep units share the cores)."""
    notify = notify or (lambda line: print(line, flush=True))
    if timeout_s is None:
        timeout_s = 120.0 + 60.0 * max(int(u.cfg.batches) for u in units) \
            * max(1.0, len(units) / 2)
    logs = Path(logs)
    by_name = {u.name: u for u in units}
    procs = layout([u.name for u in units], nodes_per_process)
    proc_named = {p.name: p for p in procs}
    # The launcher's own signal handling: rclpy's would turn SIGTERM into an
    # ExternalShutdownException out of spin. A signal only sets a flag; the loop acts on
    # it, so a stop in progress is never cut short by a second signal.
    stop: list[int] = []
    previous = {sig: signal.signal(sig, lambda signum, _frame: stop.append(signum))
                for sig in STOP_SIGNALS}
    node = executor = None
    started = time.monotonic()
    placed = Placement(deployment, logs, notify)
    try:
        try:
            placed.enter(lambda: bool(stop))  # the launcher's own node runs on its host
        except HostsError as exc:
            raise CampaignFailed(f'cannot make the hosts of the deployment: {exc}',
                                 exit_code=2) from exc
        if stop:
            raise Interrupted(stop[0])
        rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
        node = Node('campaign_launcher')
        executor = make_executor()  # the nodes' own (mlmpc_ros.executors)
        executor.add_node(node)
        followers = {u.name: UnitFollower(u, node) for u in units}
        logs.mkdir(parents=True, exist_ok=True)
        resume = all(u.resume for u in units)
        with Children(logs, pids_file=logs / 'pids.json') as children:
            supervisor = Supervisor(children, proc_named, notify, respawn=respawn,
                                    max_restarts=max_restarts, backoff_s=backoff_s)
            banner = f'resumed {wall_iso(time.time())}' if resume else None
            for proc in procs:
                children.start(proc.name, process_argv(proc, by_name, node_params or {}, logs),
                               append=resume, banner=banner, netns=placed.netns_of(proc.role))
            for unit in units:  # where a fleet unit's node logs are: its processes' logs
                hosted = {p.role: {'process': p.name, 'log': str(logs / f'{p.name}.log')}
                          for p in procs if p.container and unit.name in p.units}
                if hosted:
                    (unit.out_dir / 'logs').mkdir(exist_ok=True)
                    write_json(unit.out_dir / 'logs' / 'processes.json', hosted)
            order = [i for role in names.ROLES for p in procs if p.role == role
                     for i in p.node_ids()]
            in_turn = UnitsInTurn([u.name for u in units],
                                  lambda u: bool(followers[u].current['batch']
                                                 or followers[u].done))
            lifecycle = LifecycleManager(
                node, order, notify, gate=in_turn,
                hosted_by={i: p.name for p in procs if p.container for i in p.node_ids()})
            hmi = None if hmi_port is None else HmiChild.launch(  # the operator screen
                children, units[0].config_file, units[0].out_dir, hmi_port, units[0].campaign,
                notify, append=resume, params=(node_params or {}).get('hmi'))
            while not all(f.done for f in followers.values()):
                if stop:
                    raise Interrupted(stop[0])
                spin_for(executor, LOOP_S)
                try:
                    lifecycle.poll()
                except TransitionFailed as exc:
                    raise CampaignFailed(f'{exc}; the campaign is stopped:\n'
                                         f'{children.log(_process_of(procs, exc.node), tail=20)}',
                                         exit_code=2) from exc
                now = time.monotonic()
                try:
                    restarted, others = supervisor.poll(
                        now, lambda name: in_progress(followers, proc_named[name]))
                except NotRestarted as exc:
                    raise CampaignFailed(str(exc)) from exc
                for _name, pid, code in others:  # the screen: not the campaign's success
                    hmi.on_exit(pid, code, now)
                for name, record in restarted:
                    lifecycle.restarted(proc_named[name].node_ids())
                    report_restart(followers, node, proc_named[name], record)
                if hmi is not None:
                    hmi.poll(now)
                if time.monotonic() - started > timeout_s:
                    raise CampaignFailed(f'campaign not done after {timeout_s:.0f} s; node logs '
                                         f'in {logs}')
            lifecycle.shutdown(executor)
            codes = children.stop_all()
    finally:
        if executor is not None:
            executor.shutdown(timeout_sec=1.0)
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
        placed.leave()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    return {'units': {name: {**f.done, 'restarts': f.restarts[f.earlier:]}
                      for name, f in followers.items()},
            'wall_s': time.monotonic() - started, 'exit_codes': codes}


def in_progress(followers: dict, proc: GraphProcess) -> dict:
    """What a restart record of `proc` keeps from the moment it died: the batch each of
    its units was in."""
    return {'in_progress': {u: followers[u].batch_in_progress() for u in proc.units}}


def report_restart(followers: dict, node: Node, proc: GraphProcess, record: dict) -> None:
    """A restart of `proc` (supervise.Supervisor's record) announced and recorded for
    each unit whose node it hosts."""
    batches = record.pop('in_progress')
    record['node'] = proc.role
    if proc.container:
        record['process'] = proc.name
    for unit in proc.units:
        followers[unit].report_restart(node, {**record, **batches[unit]})


def process_argv(proc: GraphProcess, units: dict, params: dict, logs: Path) -> list[str]:
    """A node's own executable; or a unit container with a spec of the nodes it hosts."""
    def ros_args(unit: GraphUnit) -> list[str]:
        own = {proc.role: {**params.get(proc.role, {}), **unit.node_params.get(proc.role, {})}}
        return node_ros_args(proc.role, unit.config_file, unit.out_dir, own, unit.campaign,
                             managed=True)
    if not proc.container:
        (unit_name,) = proc.units
        unit = units[unit_name]
        return [executable(*graph_node(proc.role, unit.cfg)), '--ros-args', *ros_args(unit)]
    spec = logs / f'{proc.name}.spec.json'
    write_json(spec, {'process': proc.name,
                      'nodes': [{'role': proc.role, 'unit': u, 'ros_args': ros_args(units[u])}
                                for u in proc.units]})
    return [executable('mlmpc_bringup', 'unit_container'), '--spec', str(spec)]


def _process_of(procs: list[GraphProcess], node_name: str) -> str:
    return next(p.name for p in procs if node_name in p.node_ids())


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
