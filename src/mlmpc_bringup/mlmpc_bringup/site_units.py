"""The campaign units of a site whose hosts run their own nodes (host_agent.py) and one
coordinator (coordinator.py): the single campaign, or a fleet's units; each prepared in
its folder under this host's `--out`, its campaign id derived from the provisioned key
(run_folder.provisioned_id), so every host names every unit alike with no word
exchanged. Which units the coordinator's `--resume` goes on with is decided here too
(`resumed`, no ROS)."""
from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

from mlmpc_core.fleet import plan_fleet
from mlmpc_ros.auth import CampaignAuth

from .deployment import Deployment
from .fleet_campaign import plan_folders
from .run_folder import SUMMARY, RunFolderError, holds_campaign, prepare, provisioned_id


def site_auth(key_file) -> CampaignAuth:
    """What the agents' and the coordinator's beats are signed with: the site's key."""
    return CampaignAuth.from_files(provisioned_id(key_file), str(key_file))


def seen_to_end(out_dir) -> bool:
    """The coordinator's folder of a unit holds a campaign it saw to the end (it shut the
    nodes down)."""
    try:
        return 'done' in json.loads((Path(out_dir) / SUMMARY).read_text())
    except (OSError, ValueError):
        return False


def resumed(folders: dict) -> dict | None:
    """The coordinator's --resume, from its folders (unit name -> RunPlan; '': the single
    campaign). None: it saw the campaign to its end, nothing is left to do. Else every unit
    goes on, a complete one too, as 'resume': its nodes live on in the agents' processes
    (a fleet's containers host several units) and are shut down with the others' at the
    end; its learner has every batch in its summary and begins none."""
    if any(seen_to_end(plan.out_dir) for plan in folders.values()):
        return None
    return {name: replace(plan, mode='resume') if plan.mode == 'complete' else plan
            for name, plan in folders.items()}


def fleet_units(deployment: Deployment, config, sets, out: Path, key_file, *,
                force: bool = False, rejoin: bool = True,
                resume: bool = False) -> list | None:
    """The fleet of the deployment (GraphUnits), every unit's folder under `out` prepared
    (fleet.json is the launcher's: not written here). rejoin: folders that hold the units'
    campaigns are gone on with (an agent started again), and one complete already is
    refused. resume: the coordinator's --resume (`resumed`; with neither config nor sets,
    each unit's folder's config); None if it saw the fleet to its end."""
    spec = deployment.fleet
    plans = plan_fleet(config, sets, spec.units, seed=spec.seed, draw=spec.draw,
                       per_unit=spec.per_unit, warm_start=spec.warm_start)
    if resume and not config and not sets:
        plans = [replace(p, cfg=None) for p in plans]
    held = resume or (rejoin and not force and any(holds_campaign(out / p.name)
                                                   for p in plans))
    folders = plan_folders(plans, out, resume=held, force=force)
    done = [n for n, f in folders.items() if f.mode == 'complete']
    if done and not resume:
        raise RunFolderError(f'fleet units {", ".join(done)} are complete already: an agent '
                             'started again goes on only with every unit still running')
    if resume and (folders := resumed(folders)) is None:
        return None
    return [_unit(p.name, folders[p.name], key_file) for p in plans]


def single_unit(plan, key_file):
    """The single campaign, in the folder of `plan` (run_folder.plan_run)."""
    return _unit('', plan, key_file)


def _unit(name: str, plan, key_file):
    from .campaign import GraphUnit  # rclpy: `resumed` and the plans are tested without it
    return GraphUnit(name, plan.cfg, plan.out_dir,
                     prepare(plan, key_file, provisioned_id(key_file, name)), plan.resume)
