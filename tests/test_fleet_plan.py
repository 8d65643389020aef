"""A fleet's plan without ROS: each unit's config and scenario, the process layout, the
fleet section of a deployment file and the fleet summary."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from mlmpc_bringup.deployment import DeploymentError, parse
from mlmpc_bringup.deployment import parse_fleet
from mlmpc_bringup.layout import layout, sample_phases
from mlmpc_core.campaign import run_offline
from mlmpc_core.config import ConfigError
from mlmpc_core.fleet import (fleet_summary, plan_fleet, plot_fleet, scenario_distance,
                              unit_name)
from mlmpc_core.summary import load_campaign

SHORT = ['plant.batch_minutes=8.0', 'output.figures=false', 'batches=2']
RUN_CAMPAIGN = Path(__file__).resolve().parent.parent / 'scripts' / 'run_campaign.py'


def test_units_are_drawn_from_the_fleet_seed_and_differ():
    a = plan_fleet(None, SHORT, 4, seed=3)
    b = plan_fleet(None, SHORT, 4, seed=3)
    assert [u.overrides for u in a] == [u.overrides for u in b]  # the same fleet again
    assert [u.name for u in a] == ['unit_01', 'unit_02', 'unit_03', 'unit_04']
    seeds = {u.cfg.seed for u in a}
    schedules = {tuple(u.cfg.reactor.theta_schedule.items()) for u in a}
    assert len(seeds) == 4 and len(schedules) == 4
    for u in a:
        (first, theta1), (fouled_from, fouled) = u.cfg.reactor.theta_schedule.items()
        assert first == 1 and 4 <= fouled_from <= 8
        assert 0.9 * 0.09 - 1e-9 <= theta1 <= 1.1 * 0.09 + 1e-9
        assert 0.5 * theta1 - 1e-4 <= fouled <= 0.7 * theta1 + 1e-4
    other = plan_fleet(None, SHORT, 4, seed=4)
    assert [u.overrides for u in other] != [u.overrides for u in a]


def test_a_unit_given_by_name_gets_its_own_values_last():
    units = plan_fleet(None, SHORT, 2, seed=0, per_unit={'unit_02': {
        'seed': 11, 'reactor.theta_schedule': {1: 0.08, 5: 0.05}}})
    assert units[1].cfg.seed == 11
    assert units[1].cfg.reactor.theta_schedule == {1: 0.08, 5: 0.05}
    undrawn = plan_fleet(None, SHORT, 2, draw=False)
    assert undrawn[0].cfg == undrawn[1].cfg and undrawn[0].overrides == {}


@pytest.mark.parametrize('kwargs, message', [
    ({'per_unit': {'unit_09': {'seed': 1}}}, 'unit_09 are not among unit_01..unit_02'),
    ({'per_unit': {'unit_02': {'mpc.horizon': -3}}}, 'fleet unit unit_02: '),
])
def test_a_bad_unit_is_refused_by_name(kwargs, message):
    with pytest.raises(ConfigError, match=message):
        plan_fleet(None, SHORT, 2, **kwargs)


def test_the_layout_puts_k_nodes_of_a_role_in_one_process():
    single = layout([''])
    assert [(p.name, p.container) for p in single] == [
        ('plant', False), ('mpc', False), ('learner', False)]
    units = [unit_name(i) for i in range(1, 6)]
    procs = layout(units, 2)
    assert [p.name for p in procs] == ['plant_1', 'plant_2', 'plant_3', 'mpc_1', 'mpc_2',
                                       'mpc_3', 'learner_1', 'learner_2', 'learner_3']
    assert procs[0].node_ids() == ['unit_01/plant', 'unit_02/plant']
    assert procs[2].units == ('unit_05',)
    hosted = sorted(i for p in procs for i in p.node_ids())
    assert len(hosted) == 15 == len(set(hosted))
    assert [len(p.units) for p in layout(units, 16)] == [5, 5, 5]


def test_units_sample_evenly_spread_and_in_turn_over_the_containers():
    units = [unit_name(i) for i in range(1, 7)]
    assert sample_phases(units, 1) == {u: i / 6 for i, u in enumerate(units)}
    phases = sample_phases(units, 2)  # containers (1, 2), (3, 4), (5, 6)
    order = sorted(units, key=phases.get)
    assert order == ['unit_01', 'unit_03', 'unit_05', 'unit_02', 'unit_04', 'unit_06']
    assert sorted(phases.values()) == [i / 6 for i in range(6)]
    units = [unit_name(i) for i in range(1, 65)]
    phases = sample_phases(units, 16)
    order = sorted(units, key=phases.get)
    container = {u: i // 16 for i, u in enumerate(units)}
    assert all(container[a] != container[b] for a, b in zip(order, order[1:]))
    assert sorted(phases.values()) == [i / 64 for i in range(64)]
    # a last container with fewer units: still every phase once
    assert sorted(sample_phases(units[:5], 4).values()) == [i / 5 for i in range(5)]


@pytest.mark.parametrize('doc, message', [
    ({'units': 0}, 'fleet.units must be an integer >= 1'),
    ({'units': 2, 'nodes_per_process': 0}, 'fleet.nodes_per_process must be'),
    ({'units': 2, 'colour': 'red'}, 'unknown key'),
    ({'units': 2, 'unit_config': {'unit_01': 3}}, 'unit_config maps'),
])
def test_a_bad_fleet_section_is_refused(doc, message):
    with pytest.raises(ValueError, match=message):
        parse_fleet(doc)
    with pytest.raises(DeploymentError, match=message):
        parse({'fleet': doc}, ['plant', 'mpc', 'learner'])


def test_a_fleet_section_alone_places_nothing():
    d = parse({'fleet': {'units': 3, 'seed': 2}}, ['plant', 'mpc', 'learner'])
    assert not d.placed and d.fleet.units == 3 and d.fleet.seed == 2
    d = parse({'fleet': {'units': 3}, 'hosts': {'field': ['plant'], 'control': ['mpc'],
                                                'historian': ['learner']}},
              ['plant', 'mpc', 'learner'])
    assert d.placed and d.host_of('mpc') == 'control' and d.fleet.nodes_per_process == 8


def test_the_fleet_summary_is_what_the_units_wrote(tmp_path):
    units = plan_fleet(None, SHORT, 2, seed=1)
    docs = {}
    for u in units:
        run_offline(u.cfg, tmp_path / u.name)
        docs[u.name] = load_campaign(tmp_path / u.name, trajectories=False)
    summary = fleet_summary(docs)
    for name, doc in docs.items():
        assert [r['error_norm'] for r in summary['units'][name]] == \
            [e['error_norm'] for e in doc['batches']]
    for row in summary['across_units']:
        norms = [docs[n]['batches'][row['batch'] - 1]['error_norm'] for n in docs]
        assert row['units'] == 2
        assert row['error_norm_min'] == min(norms) and row['error_norm_max'] == max(norms)
        assert row['error_norm_median'] == pytest.approx(sum(norms) / 2, rel=1e-12)
    json.dumps(summary, allow_nan=False)
    assert plot_fleet(summary, tmp_path / 'fleet.png').stat().st_size > 10_000


def _fleet_offline(tmp_path: Path, out: Path, fleet: dict, *options: str) -> None:
    spec = tmp_path / f'{out.name}.yaml'
    spec.write_text(yaml.safe_dump({'fleet': fleet}))
    proc = subprocess.run([sys.executable, str(RUN_CAMPAIGN), '--offline', '--deployment',
                           str(spec), '--out', str(out), '--set', 'output.figures=false',
                           '--set', 'batches=3', *options], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout + proc.stderr


def test_a_new_unit_starts_from_the_closest_unit_of_an_earlier_fleet(tmp_path):
    """Fleet A: a unit on theta 0.09 and one on 0.06. A new unit on 0.062 started from
    fleet A's folder takes unit_02 (the closer plant): its batch 1 is at most 10 % of
    its cold batch 1. From unit_01's folder it takes that unit, and does worse."""
    source = tmp_path / 'fleet_a'
    _fleet_offline(tmp_path, source, {'units': 2, 'draw': False, 'unit_config': {
        'unit_01': {'reactor.theta_schedule': {1: 0.09}},
        'unit_02': {'reactor.theta_schedule': {1: 0.06}}}})
    new_unit = {'reactor.theta_schedule': {1: 0.062}, 'seed': 5}
    cold = run_offline(plan_fleet(None, ['output.figures=false', 'batches=1'], 1,
                                  draw=False, per_unit={'unit_01': new_unit})[0].cfg,
                       tmp_path / 'cold')[0]['error_norm']
    warm = {}
    for warm_from, chosen in ((source, 'unit_02'), (source / 'unit_01', 'unit_01')):
        out = tmp_path / f'new_from_{warm_from.name}'
        _fleet_offline(tmp_path, out, {'units': 1, 'draw': False, 'warm_start': str(warm_from),
                                       'unit_config': {'unit_01': new_unit}},
                       '--set', 'batches=1')
        record = json.loads((out / 'fleet.json').read_text())['warm_start']['unit_01']
        assert record['unit'] == chosen and record['batch'] == 3
        entry = json.loads((out / 'unit_01' / 'summary.json').read_text())['batches'][0]
        assert entry['warm_start']['dir'] == str(source / chosen)
        warm[chosen] = entry['error_norm']
    assert warm['unit_02'] <= 0.10 * cold, (warm, cold)
    assert warm['unit_02'] < warm['unit_01'] < cold, (warm, cold)
    far = {'theta': 0.062, 'CA0': 0.9}
    assert scenario_distance(far, {'theta': 0.06, 'CA0': 0.9}) < \
        scenario_distance(far, {'theta': 0.09, 'CA0': 0.9})
