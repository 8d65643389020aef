"""A fleet whose plants are behind one OPC UA plant server: each unit's gateway (hosted in
a unit container) on a unit object of its own, giving each unit its offline numbers; two
units on one object, or an object the server lacks, refused before anything runs."""
from __future__ import annotations

import math
import subprocess
from pathlib import Path

import pytest
import yaml

from mlmpc_bringup.container import GATEWAY_CLASS, NODE_CLASSES, class_of
from mlmpc_bringup.fleet_campaign import plan_folders
from mlmpc_core.campaign import run_offline
from mlmpc_core.config import ConfigError, load_config
from mlmpc_core.fleet import plan_fleet
from mlmpc_core.summary import load_campaign
from support.opcua_site import PlantServer, build_site, gateway_settings, script

ROOT = Path(__file__).resolve().parent.parent
CONFIG = ROOT / 'config' / 'reactor_m1.yaml'
SHORT = ['batches=2', 'plant.batch_minutes=8.0', 'output.figures=false']


def fleet(out: Path, units: int, sets: list[str], timeout=600) -> subprocess.CompletedProcess:
    argv = [script('mlmpc-campaign'), '--fleet', str(units), '--config', str(CONFIG),
            '--out', str(out), *[a for s in sets for a in ('--set', s)]]
    return subprocess.run(argv, capture_output=True, text=True, timeout=timeout)


def test_a_hosted_plant_is_the_gateway_where_its_units_config_has_opcua(tmp_path):
    for interface, expected in (('opcua', GATEWAY_CLASS), ('ros', NODE_CLASSES['plant'])):
        path = tmp_path / f'{interface}.yaml'
        path.write_text(yaml.safe_dump({'plant': {'interface': interface},
                                        'opcua': {'security': 'None'}}))
        node = {'role': 'plant', 'ros_args': ['--params-file', 'plant.yaml',
                                              '-p', f'config_file:={path}']}
        assert class_of(node) == expected
    assert class_of({'role': 'mpc', 'ros_args': []}) == NODE_CLASSES['mpc']


def test_two_units_on_one_object_are_refused_naming_them(tmp_path):
    sets = [*SHORT, 'plant.interface=opcua', 'opcua.security=None']
    plans = plan_fleet(CONFIG, sets, 3, per_unit={'unit_03': {'opcua.unit': 1}})
    with pytest.raises(ConfigError, match='unit_01, unit_03 are all on unit object 1'):
        plan_folders(plans, tmp_path, resume=False, force=False)
    plans = plan_fleet(CONFIG, sets, 2, per_unit={'unit_01': {'opcua.unit': 2},
                                                  'unit_02': {'opcua.unit': 1}})
    folders = plan_folders(plans, tmp_path, resume=False, force=False)
    assert [folders[u].cfg.opcua.unit for u in ('unit_01', 'unit_02')] == [2, 1]


def test_a_fleet_of_two_through_one_server_equals_each_units_offline_run(tmp_path):
    site = build_site(tmp_path / 'site')
    # the server's units are the fleet's units (their drawn seed and scenario)
    plans = plan_fleet(CONFIG, SHORT, 2)
    unit_files = []
    for i, p in enumerate(plans, start=1):
        path = tmp_path / f'{p.name}.yaml'
        path.write_text(yaml.safe_dump(p.cfg.to_dict(), sort_keys=False))
        unit_files += ['--unit-config', f'{i}={path}']
    with PlantServer(site, CONFIG, '--units', '2', '--set', 'plant.batch_minutes=8.0',
                     *unit_files) as server:
        sets = [*SHORT, *gateway_settings(site, server.endpoint)]
        lacking = fleet(tmp_path / 'three', 3, sets, timeout=120)
        proc = fleet(tmp_path / 'fleet', 2, sets)
    assert lacking.returncode == 2, lacking.stdout + lacking.stderr
    assert 'fleet unit unit_03: unit object 3: OPC UA' in lacking.stderr, lacking.stderr
    assert not (tmp_path / 'three' / 'unit_01' / 'summary.json').exists()
    assert proc.returncode == 0, proc.stdout + proc.stderr
    norms = {}
    for i, p in enumerate(plans, start=1):
        unit_dir = tmp_path / 'fleet' / p.name
        cfg = load_config(unit_dir / 'config.yaml')
        assert cfg.opcua.unit == i
        batches = load_campaign(unit_dir, trajectories=False)['batches']
        offline = run_offline(cfg, tmp_path / 'offline' / p.name)
        assert len(batches) == len(offline) == 2
        for b, o in zip(batches, offline):
            assert math.isclose(b['error_norm'], o['error_norm'], rel_tol=1e-9), (b, o)
            assert b['missed_samples'] == 0 and not b['faults']
        norms[p.name] = [b['error_norm'] for b in batches]
    assert norms['unit_01'] != norms['unit_02']  # two plants, not one twice
    hosted = yaml.safe_load((tmp_path / 'fleet' / 'unit_01' / 'logs' / 'processes.json')
                            .read_text())
    assert hosted['plant']['process'] == 'plant_1'  # both gateways in one unit container
