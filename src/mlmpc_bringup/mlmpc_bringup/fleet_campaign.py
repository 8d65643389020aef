"""Run a fleet: every unit's campaign in its own folder, offline or through one graph, and
the fleet's summary and figure.

    <out>/fleet.json           the plan: units, what each unit was given, the layout
    <out>/unit_01/ ...         each unit's folder, as a single campaign writes it
    <out>/logs/                the graph's processes (unit containers) and their PIDs
    <out>/fleet_summary.json   per unit and across units (mlmpc_core.fleet.fleet_summary)
    <out>/fleet.png            error_norm per batch of every unit

The folder rules of a single campaign apply to each unit (run_folder.plan_run): a unit
folder that holds a campaign is refused unless --resume or --force; on --resume the
units already complete are not run again.

A fleet whose plant is behind OPC UA (plant.interface: opcua) points each unit's gateway
at a unit object of its own: unit_NN at the object of its position (Site/Unit_NN, or unit
NN of a tag map) unless its unit_config sets opcua.unit. Two units on one object are
refused before anything is written; an object the server lacks, before any unit starts.
"""
from __future__ import annotations

from pathlib import Path

from mlmpc_core.atomic import write_json
from mlmpc_core.config import ConfigError, override
from mlmpc_core.fleet import FLEET_FIGURE, FLEET_FILE, FLEET_SUMMARY, fleet_summary, plot_fleet
from mlmpc_core.summary import load_campaign

from .deployment import FleetSpec
from .layout import sample_phases
from .run_folder import RunFolderError, plan_run, prepare, remove_campaign


def plan_folders(plans, out: Path, *, resume: bool, force: bool) -> dict:
    """unit name -> its RunPlan; decided for every unit before anything is written."""
    folders = {}
    for position, p in enumerate(plans, start=1):
        try:
            folders[p.name] = plan_run(out / p.name, on_unit_object(p, position),
                                       resume=resume, force=force)
        except RunFolderError as exc:
            raise RunFolderError(f'fleet unit {p.name}: {exc}') from None
    check_unit_objects(folders)
    return folders


def on_unit_object(p, position: int):
    """The unit's config with its OPC UA unit object: its own opcua.unit, or its
    position in the fleet. None (resumed on its folder's config, which holds its unit
    object already) stays None."""
    if p.cfg is None:
        return None
    own = 'opcua.unit' in p.overrides or 'unit' in (p.overrides.get('opcua') or {})
    if p.cfg.plant.interface != 'opcua' or own:
        return p.cfg
    return override(p.cfg, {'opcua.unit': position})


def check_unit_objects(folders: dict) -> None:
    """ConfigError if two units' gateways would share a unit object of one server."""
    on: dict = {}
    for name, plan in folders.items():
        o = plan.cfg.opcua
        if plan.cfg.plant.interface == 'opcua':
            on.setdefault((o.endpoint, o.map, o.unit), []).append(name)
    for (endpoint, _map, unit), units in on.items():
        if len(units) > 1:
            raise ConfigError(f"fleet units {', '.join(units)} are all on unit object "
                              f'{unit} (opcua.unit) of {endpoint}: each unit needs its own; '
                              'a unit takes its position unless its unit_config sets '
                              'opcua.unit')


def check_servers(units: dict) -> None:
    """CampaignFailed (exit 2) naming the first unit whose plant server refuses its
    gateway or lacks its unit object; units: name -> config."""
    from mlmpc_opcua.client import refusal
    from .campaign import CampaignFailed
    for name, cfg in units.items():
        if cfg.plant.interface == 'opcua':
            reason = refusal(cfg.opcua)
            if reason:
                raise CampaignFailed(f'fleet unit {name}: unit object {cfg.opcua.unit}: '
                                     f'{reason}', exit_code=2)


def write_plan(out: Path, spec: FleetSpec, plans) -> None:
    write_json(out / FLEET_FILE, {
        'units': {p.name: p.overrides for p in plans}, 'seed': spec.seed, 'draw': spec.draw,
        'nodes_per_process': spec.nodes_per_process,
        'warm_start': {p.name: p.warm_source for p in plans if p.warm_source}})


def run_fleet_offline(plans, folders: dict, progress) -> None:
    from mlmpc_core.campaign import run_offline
    for p in plans:
        plan = folders[p.name]
        if plan.mode == 'complete':
            continue
        if plan.mode == 'force':
            remove_campaign(plan.out_dir)
        plan.out_dir.mkdir(parents=True, exist_ok=True)
        run_offline(p.cfg, plan.out_dir,
                    progress=lambda b, n, e, name=p.name: progress(name, b, n, e))


def run_fleet_ros(plans, folders: dict, out: Path, spec: FleetSpec, progress, **graph) -> dict:
    """Every unit not complete yet through one graph (campaign.run_graph); returns its
    result. graph: run_graph's options (node_params, respawn, deployment, ...)."""
    from .campaign import GraphUnit, run_graph
    plant = (graph.get('node_params') or {}).get('plant', {})
    # on the wall clock the units sample at their own phases of the period: a host's
    # work is spread over the period instead of arriving from every unit at once
    spread = plant.get('timing_mode') == 'realtime' and 'sample_phase' not in plant
    to_run = [p for p in plans if folders[p.name].mode != 'complete']
    check_servers({p.name: folders[p.name].cfg for p in to_run})
    phases = sample_phases([p.name for p in to_run], spec.nodes_per_process)
    units = []
    for p in to_run:
        plan = folders[p.name]
        own = {'plant': {'sample_phase': phases[p.name]}} if spread else {}
        units.append(GraphUnit(p.name, plan.cfg, plan.out_dir, prepare(plan), plan.resume,
                               lambda b, n, e, name=p.name: progress(name, b, n, e), own))
    if not units:
        return {'units': {}, 'wall_s': 0.0, 'exit_codes': {}}
    return run_graph(units, out / 'logs', nodes_per_process=spec.nodes_per_process, **graph)


def summarise(out: Path, plans, extra: dict) -> dict:
    """fleet_summary.json and fleet.png from the units' folders."""
    docs = {p.name: load_campaign(out / p.name, trajectories=False) for p in plans
            if (out / p.name / 'summary.json').is_file()}
    summary = {**fleet_summary(docs), **extra}
    write_json(out / FLEET_SUMMARY, summary)
    if docs:
        plot_fleet(summary, out / FLEET_FIGURE)
    return summary

