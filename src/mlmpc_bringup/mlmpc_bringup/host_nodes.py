"""The processes of the graph placed on one host (HostNodes): their command lines, started
in this process tree (in the host's network namespace where the host is one on this
computer), each supervised with the restart policy (supervise.py), each restart recorded
and reported for the units it hosts. A host agent (host_agent.py) holds its own host's;
the single launcher (campaign.run_graph) holds those of every host of its deployment, or
of the one local host without one: on one computer every host is local, and the
mechanism is the same."""
from __future__ import annotations

import time
from enum import Enum
from pathlib import Path
from typing import TYPE_CHECKING

from ament_index_python.packages import get_package_share_directory

from mlmpc_core.atomic import write_json

from .layout import GraphProcess
from .nodes import GRAPH, executable, graph_node
from .processes import Children
from .run_folder import Campaign
from .supervise import BACKOFF_S, Supervisor, wall_iso

if TYPE_CHECKING:  # its module imports rclpy; this one is used without it
    from .unit_follower import GraphUnit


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


class HostState(Enum):
    WAITING = 'waiting'    # nothing started yet (an agent waits to hear its coordinator)
    RUNNING = 'running'
    FINISHED = 'finished'  # every process exited 0: its lifecycle manager finalized its nodes
    STOPPED = 'stopped'    # every process ended from here (the end, an error or a signal)


class HostNodes:
    """Context manager: every process is ended on exit (SIGINT, wait, SIGKILL what is
    left), also on error. logs/pids.json always holds the live ones."""

    def __init__(self, procs: list[GraphProcess], logs: Path, notify, reports, *,
                 netns_of=None, respawn: bool = True, max_restarts: int = 3,
                 backoff_s=BACKOFF_S, done_on_zero: bool = False):
        """reports: at_death(proc) -> what a restart record keeps from the death;
        report(proc, record) announces a restart (unit_follower.RestartReports).
        netns_of(role): the network namespace of the host that runs the role (None: this
        process's own). respawn: False, a process that dies is not started again.
        done_on_zero: a process that exits 0 is done (its nodes were finalized), and the
        host FINISHED once all are."""
        logs = Path(logs)
        self.procs = {p.name: p for p in procs}
        self.reports, self.done_on_zero = reports, done_on_zero
        self.netns_of = netns_of or (lambda _role: None)
        self.children = Children(logs, pids_file=logs / 'pids.json')
        self.supervisor = Supervisor(self.children, list(self.procs), notify,
                                     respawn=respawn, max_restarts=max_restarts,
                                     backoff_s=backoff_s, done_on_zero=done_on_zero)
        self.state = HostState.WAITING
        self.codes: dict[str, int] = {}  # every process's exit code, once stopped

    def start(self, argv_of, *, resume: bool = False, word: str = 'resumed') -> None:
        """Every process, argv_of(proc) its command line. resume: their logs go on, after
        a line `<word> <time>`."""
        if self.state is not HostState.WAITING:
            raise RuntimeError(f'start in state {self.state.name}: started already')
        banner = f'{word} {wall_iso(time.time())}' if resume else None
        for proc in self.procs.values():
            self.children.start(proc.name, argv_of(proc), append=resume, banner=banner,
                                netns=self.netns_of(proc.role))
        self.state = HostState.RUNNING

    def poll(self, now: float) -> tuple[list, list]:
        """Act on the processes that ended and the restarts now due, each restart
        reported. Returns (restarted, others) as supervise.Supervisor.poll: others are
        the ends of children started here besides the graph's (the operator screen).
        Raises supervise.NotRestarted for a process given up on."""
        if self.state is not HostState.RUNNING:
            return [], []
        restarted, others = self.supervisor.poll(
            now, lambda name: self.reports.at_death(self.procs[name]))
        for name, record in restarted:
            self.reports.report(self.procs[name], record)
        if self.done_on_zero and self.supervisor.all_finished():
            self.state = HostState.FINISHED
        return restarted, others

    def replaced(self, earlier: dict) -> None:
        """Report the processes started here in place of those an earlier agent ran
        ({name: its PID}), which died with it: their exit codes are not known (-1)."""
        for name, proc in self.procs.items():
            child = self.children.procs.get(name)
            if name in earlier and child is not None:
                now = time.time()
                self.reports.report(proc, {
                    'exit_code': -1, 'pid_old': earlier[name], 'pid_new': child.pid,
                    'restart': 1, 'died_at_wall': now, 'restarted_at_wall': now,
                    'with_agent': True, **self.reports.at_death(proc)})

    def pids(self) -> dict[str, int]:
        """The live processes, {name: pid} (what a host agent's beat carries)."""
        return {name: child.pid for name, child in self.children.procs.items()}

    def log_of(self, node: str, tail: int = 20) -> str:
        """The end of the log of the process that hosts `node` (a node id)."""
        return self.children.log(next(name for name, p in self.procs.items()
                                      if node in p.node_ids()), tail=tail)

    def stop(self) -> dict[str, int]:
        """End every process; their exit codes (a second call, as on leaving the context
        after a stop, returns the first's)."""
        if self.state is not HostState.STOPPED:
            self.codes = self.children.stop_all()
            self.state = HostState.STOPPED
        return self.codes

    def __enter__(self) -> 'HostNodes':
        return self

    def __exit__(self, *exc) -> bool:
        self.stop()
        return False
