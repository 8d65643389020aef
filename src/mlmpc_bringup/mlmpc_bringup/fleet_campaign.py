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
"""
from __future__ import annotations

from pathlib import Path

from mlmpc_core.atomic import write_json
from mlmpc_core.fleet import FLEET_FIGURE, FLEET_FILE, FLEET_SUMMARY, fleet_summary, plot_fleet
from mlmpc_core.summary import load_campaign

from .deployment import FleetSpec
from .layout import sample_phases
from .run_folder import RunFolderError, plan_run, prepare, remove_campaign


def plan_folders(plans, out: Path, *, resume: bool, force: bool) -> dict:
    """unit name -> its RunPlan; decided for every unit before anything is written."""
    folders = {}
    for p in plans:
        try:
            folders[p.name] = plan_run(out / p.name, p.cfg, resume=resume, force=force)
        except RunFolderError as exc:
            raise RunFolderError(f'fleet unit {p.name}: {exc}') from None
    return folders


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

