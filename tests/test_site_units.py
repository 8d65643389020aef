"""Which units the coordinator's --resume goes on with (site_units.resumed), no graph:
every unit not seen to its end, a complete one too (its nodes share the agents'
containers and are shut down with the rest), nothing once the coordinator saw the end;
an agent started again still refuses a unit complete already."""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from mlmpc_bringup.deployment import load
from mlmpc_bringup.run_folder import SUMMARY, RunFolderError, plan_run
from mlmpc_bringup.site_units import fleet_units, resumed
from mlmpc_core.config import load_config
from mlmpc_ros.auth import create_key_file
from mlmpc_ros.names import ROLES

FLEET = Path(__file__).resolve().parent / 'support' / 'fleet_two_units_three_hosts.yaml'
SETS = ['batches=3', 'output.figures=false']


def _summary(folder: Path, batches, **more) -> None:
    doc = json.loads((folder / SUMMARY).read_text()) if (folder / SUMMARY).is_file() else {}
    doc.update(more, batches=[{'batch': b, 'error_norm': 1.0 / b} for b in batches])
    (folder / SUMMARY).write_text(json.dumps(doc))


def _folder(tmp: Path, name: str, batches) -> Path:
    out = tmp / name
    out.mkdir()
    (out / 'config.yaml').write_text('batches: 3\n')
    _summary(out, batches)
    return out


def test_every_unit_goes_on_a_complete_one_as_resumed_without_its_batches_again(tmp_path):
    folders = {n: plan_run(_folder(tmp_path, n, b), None, resume=True)
               for n, b in (('unit_01', [1, 2, 3]), ('unit_02', [1]), ('unit_03', []))}
    assert [f.mode for f in folders.values()] == ['complete', 'resume', 'resume']
    plans = resumed(folders)
    assert {n: (p.mode, p.done) for n, p in plans.items()} == {
        'unit_01': ('resume', (1, 2, 3)), 'unit_02': ('resume', (1,)),
        'unit_03': ('resume', ())}
    assert all(p.resume for p in plans.values())


def test_nothing_to_do_once_the_coordinator_saw_the_end(tmp_path):
    folders = {n: plan_run(_folder(tmp_path, n, [1, 2, 3]), None, resume=True)
               for n in ('unit_01', 'unit_02')}
    _summary(tmp_path / 'unit_02', [1, 2, 3], done={'batches': 3})
    assert resumed(folders) is None
    single = plan_run(_folder(tmp_path, 'single', [1, 2]), None, resume=True)
    assert resumed({'': single})[''].mode == 'resume'
    _summary(tmp_path / 'single', [1, 2], done={'error': 'gave up'})  # ended, failed
    assert resumed({'': single}) is None


def test_the_coordinators_fleet_resumed_and_an_agent_refused_with_a_unit_complete(tmp_path):
    deployment = load(str(FLEET), list(ROLES))
    key = create_key_file(tmp_path / 'campaign.key')
    out = tmp_path / 'coordinator'
    fresh = fleet_units(deployment, None, SETS, out, key, rejoin=False)
    assert [(u.name, u.resume) for u in fresh] == [('unit_01', False), ('unit_02', False)]
    _summary(out / 'unit_01', [1, 2, 3])
    _summary(out / 'unit_02', [1])
    # the folders' config (3 batches), not the defaults, when none is given
    units = fleet_units(deployment, None, [], out, key, rejoin=False, resume=True)
    assert [(u.name, u.resume, u.cfg.batches) for u in units] == [('unit_01', True, 3),
                                                                  ('unit_02', True, 3)]
    assert [u.campaign.campaign_id for u in units] == [u.campaign.campaign_id for u in fresh]
    with pytest.raises(RunFolderError, match='differs'):
        fleet_units(deployment, None, ['batches=4', 'output.figures=false'], out, key,
                    rejoin=False, resume=True)
    with pytest.raises(RunFolderError, match='unit_01 are complete already'):
        fleet_units(deployment, None, SETS, out, key)  # an agent's rejoin
    _summary(out / 'unit_01', [1, 2, 3], done={'batches': 3})
    assert fleet_units(deployment, None, [], out, key, rejoin=False, resume=True) is None
    assert load_config(out / 'unit_02' / 'config.yaml').batches == 3
