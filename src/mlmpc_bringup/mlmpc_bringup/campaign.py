"""Run a campaign through the node graph: plant, MPC and learner as three OS processes;
or a fleet of units, each with its own three nodes in its namespace, hosted in unit
containers (layout.py, container.py).

The single launcher is the mechanism of a campaign across hosts with every host local,
in one process: the host side of every host (host_nodes.HostNodes: the processes, in
their hosts' network namespaces where a deployment places them, supervised as a launch
file with `respawn=True` would, each restart announced on /campaign/events) and the
coordination side (campaign_driver.CampaignDriver: the nodes' lifecycle manager, which
configures and activates plant, MPC and learner, reports a node that refuses a
transition, brings a replacement node through the same transitions, and shuts every node
down through its lifecycle at the end). Where a host agent's restart reaches the
coordinator through its beats, here it is handed over directly. The launcher's own small
rclpy node listens to /learner/events for progress and the end of the campaign; it never
touches the control loop. SIGINT, SIGTERM or SIGHUP end every child by its PID (SIGINT,
wait, SIGKILL what is left); if the launcher is killed outright the kernel's
parent-death signal ends them. Finished MCAP files stay readable because each is renamed
into place only once complete.
"""
from __future__ import annotations

import time
from functools import partial
from pathlib import Path

from mlmpc_core.atomic import write_json
from mlmpc_core.summary import load_campaign
from mlmpc_ros.executors import spin_for

from .campaign_driver import CampaignDriver, CampaignFailed, DriverState
from .hmi import HmiChild
from .host_nodes import HostNodes, node_argv, node_ros_args, process_argv  # noqa: F401
from .hosts import HostsError
from .layout import GraphProcess, layout
from .placement import Placement
from .ros_loop import LOOP_S, Interrupted, StopSignals, own_node  # noqa: F401
from .run_folder import Campaign, plan_run, prepare, write_config  # noqa: F401
from .supervise import BACKOFF_S, NotRestarted
from .unit_follower import GraphUnit, RestartReports, UnitFollower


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
    campaign_driver.default_timeout_s."""
    notify = notify or (lambda line: print(line, flush=True))
    logs = Path(logs)
    by_name = {u.name: u for u in units}
    procs = layout([u.name for u in units], nodes_per_process)
    started = time.monotonic()
    placed = Placement(deployment, logs, notify)
    with StopSignals() as stop:
        try:
            try:
                placed.enter(lambda: bool(stop))  # the launcher's own node runs on its host
            except HostsError as exc:
                raise CampaignFailed(f'cannot make the hosts of the deployment: {exc}',
                                     exit_code=2) from exc
            if stop:
                raise stop.interrupted()
            with own_node('campaign_launcher') as (node, executor):
                followers = {u.name: UnitFollower(u, node) for u in units}
                logs.mkdir(parents=True, exist_ok=True)
                resume = all(u.resume for u in units)
                with HostNodes(procs, logs, notify, RestartReports(followers, node),
                               netns_of=placed.netns_of, respawn=respawn,
                               max_restarts=max_restarts, backoff_s=backoff_s) as host:
                    host.start(partial(process_argv, units=by_name,
                                       params=node_params or {}, logs=logs), resume=resume)
                    _write_hosted(units, procs, logs)
                    driver = CampaignDriver(node, followers, procs, notify, started=started,
                                            timeout_s=timeout_s,
                                            node_log=lambda n: ':\n' + host.log_of(n),
                                            late=lambda: f'node logs in {logs}')
                    hmi = None if hmi_port is None else HmiChild.launch(  # the operator screen
                        host.children, units[0].config_file, units[0].out_dir, hmi_port,
                        units[0].campaign, notify, append=resume,
                        params=(node_params or {}).get('hmi'))
                    codes = _drive(driver, host, hmi, executor, stop)
        finally:
            placed.leave()
    return {'units': driver.outcome(), 'wall_s': time.monotonic() - started,
            'exit_codes': codes}


def _drive(driver: CampaignDriver, host: HostNodes, hmi, executor, stop) -> dict:
    """Both sides of the campaign in one loop: a process restarted on the host side is
    brought up again by the driver. Returns every process's exit code."""
    while driver.state is not DriverState.DONE:
        if stop:
            raise stop.interrupted()
        spin_for(executor, LOOP_S)
        now = time.monotonic()
        try:
            restarted, others = host.poll(now)
        except NotRestarted as exc:
            raise CampaignFailed(str(exc)) from exc
        for _name, pid, code in others:  # the screen: not the campaign's success
            hmi.on_exit(pid, code, now)
        driver.restarted([name for name, _record in restarted])
        if hmi is not None:
            hmi.poll(now)
        driver.poll(now)
    driver.shutdown(executor)
    return host.stop()


def _write_hosted(units: list[GraphUnit], procs: list[GraphProcess], logs: Path) -> None:
    """Where a fleet unit's node logs are: its processes' logs."""
    for unit in units:
        hosted = {p.role: {'process': p.name, 'log': str(logs / f'{p.name}.log')}
                  for p in procs if p.container and unit.name in p.units}
        if hosted:
            (unit.out_dir / 'logs').mkdir(exist_ok=True)
            write_json(unit.out_dir / 'logs' / 'processes.json', hosted)
