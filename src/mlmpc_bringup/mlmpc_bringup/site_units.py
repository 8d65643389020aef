"""The campaign units of a site whose hosts run their own nodes (host_agent.py) and one
coordinator (coordinator.py): the single campaign, or a fleet's units; each prepared in
its folder under this host's `--out`, its campaign id derived from the provisioned key
(run_folder.provisioned_id), so every host names every unit alike with no word
exchanged."""
from __future__ import annotations

from pathlib import Path

from mlmpc_core.fleet import plan_fleet
from mlmpc_ros.auth import CampaignAuth

from .campaign import GraphUnit
from .deployment import Deployment
from .fleet_campaign import plan_folders
from .run_folder import RunFolderError, holds_campaign, prepare, provisioned_id


def site_auth(key_file) -> CampaignAuth:
    """What the agents' and the coordinator's beats are signed with: the site's key."""
    return CampaignAuth.from_files(provisioned_id(key_file), str(key_file))


def fleet_units(deployment: Deployment, config, sets, out: Path, key_file, *,
                force: bool = False, rejoin: bool = True) -> list[GraphUnit]:
    """The fleet of the deployment, every unit's folder under `out` prepared (fleet.json
    is the launcher's: not written here). rejoin: folders that hold the units' campaigns
    are gone on with (an agent started again); a resumed fleet with units already
    complete is not supported here."""
    spec = deployment.fleet
    plans = plan_fleet(config, sets, spec.units, seed=spec.seed, draw=spec.draw,
                       per_unit=spec.per_unit, warm_start=spec.warm_start)
    held = rejoin and not force and any(holds_campaign(out / p.name) for p in plans)
    folders = plan_folders(plans, out, resume=held, force=force)
    done = [n for n, f in folders.items() if f.mode == 'complete']
    if done:
        raise RunFolderError(f'fleet units {", ".join(done)} are complete already: a fleet '
                             'across hosts goes on only with every unit still running')
    return [GraphUnit(p.name, folders[p.name].cfg, folders[p.name].out_dir,
                      prepare(folders[p.name], key_file, provisioned_id(key_file, p.name)),
                      folders[p.name].resume)
            for p in plans]


def single_unit(plan, key_file) -> GraphUnit:
    """The single campaign, in the folder of `plan` (run_folder.plan_run)."""
    return GraphUnit('', plan.cfg, plan.out_dir,
                     prepare(plan, key_file, provisioned_id(key_file)), plan.resume)
