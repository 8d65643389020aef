"""A fleet through the graph: units in their own namespaces, their nodes hosted K to a
process (unit containers), each unit's numbers equal to its own offline campaign, and a
container killed mid-batch taking only its own units' nodes with it."""
from __future__ import annotations

import json
import math
import os
import signal
import time
from pathlib import Path

import rclpy  # noqa: F401  (no skip: a suite without ROS must fail, not pass)

from mlmpc_core.campaign import run_offline
from mlmpc_core.fleet import plan_fleet
from mlmpc_learner.bag import read_batch_log
from mlmpc_ros import names
from support.faults import SHORT, Campaign, pid_alive, summary_entries

BATCHES = 3
UNITS = ['unit_01', 'unit_02', 'unit_03', 'unit_04']


def _fleet(out: Path, *options: str) -> Campaign:
    return Campaign(out, '--fleet', str(len(UNITS)), '--nodes-per-process', '2',
                    '--fleet-seed', '7',
                    *options, batches=BATCHES, params={'plant': {'input_timeout_s': 1.0}})


def _offline(tmp: Path) -> dict:
    """Each unit's campaign alone, in one process, no ROS (the same plan)."""
    plans = plan_fleet(None, [f'batches={BATCHES}', *SHORT], len(UNITS), seed=7)
    return {p.name: run_offline(p.cfg, tmp / 'offline' / p.name) for p in plans}


def _same(graph: list[dict], offline: list[dict]) -> None:
    assert len(graph) == len(offline) == BATCHES
    for g, o in zip(graph, offline):
        for key in ('error_norm', 'error_norm_true'):
            assert math.isclose(g[key], o[key], rel_tol=1e-9, abs_tol=0.0), (key, g, o)


def _wait_pids(run: Campaign, want: set, timeout: float = 60.0) -> dict:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        pids = run.pids()
        if set(pids) >= want:
            return pids
        run.check_running()
        time.sleep(0.05)
    raise AssertionError(f'no processes {want} within {timeout:g} s:\n{run.output}')


def test_a_fleet_gives_each_units_own_numbers(tmp_path):
    out = tmp_path / 'fleet'
    run = _fleet(out)
    try:
        pids = _wait_pids(run, {'plant_1', 'plant_2', 'mpc_1', 'mpc_2', 'learner_1',
                                'learner_2'})
        assert len(pids) == 6  # 12 nodes, 2 to a process
        assert run.wait(180) == 0, run.output
    finally:
        run.end()
    offline = _offline(tmp_path)
    plan = json.loads((out / 'fleet.json').read_text())
    assert sorted(plan['units']) == UNITS and plan['nodes_per_process'] == 2
    for unit in UNITS:
        graph = summary_entries(out / unit)
        _same(graph, offline[unit])
        assert all(e['missed_samples'] == 0 and e['faults'] == [] for e in graph)
        # the unit's log holds its own campaign, under the canonical names
        campaign_id = json.loads((out / unit / 'campaign.json').read_text())['campaign_id']
        log = read_batch_log(out / unit / 'batch_002.mcap')
        meas = log['topics'][names.MEASUREMENT]['messages']
        assert len(meas) == 41 and {m.campaign for _, _, m in meas} == {campaign_id}
        hosted = json.loads((out / unit / 'logs' / 'processes.json').read_text())
        assert set(hosted) == {'plant', 'mpc', 'learner'}
    assert len({summary_entries(out / u)[0]['error_norm'] for u in UNITS}) == len(UNITS)
    summary = json.loads((out / 'fleet_summary.json').read_text())
    assert sorted(summary['units']) == UNITS and summary['failed_units'] == {}
    for row in summary['across_units']:
        norms = [offline[u][row['batch'] - 1]['error_norm'] for u in UNITS]
        assert math.isclose(row['error_norm_max'], max(norms), rel_tol=1e-9)
        assert row['latency_p99_ms_max'] is not None and row['missed_samples'] == 0
    assert (out / 'fleet.png').stat().st_size > 10_000


def test_a_killed_container_takes_only_its_units_nodes(tmp_path):
    """The process hosting the MPCs of units 1 and 2 is killed once unit 1's first batch
    log is written (unit 2 wherever its own batches stand: late in batch 1, or between
    batches): it is started again, both its units record the restart and finish; units 3
    and 4, whose MPCs run in another process, never notice and give their offline numbers
    to 1e-9."""
    out = tmp_path / 'fleet'
    run = _fleet(out)
    try:
        pids = _wait_pids(run, {'mpc_1', 'mpc_2'})
        deadline = time.monotonic() + 120
        while not (out / 'unit_01' / 'batch_001.mcap').exists():
            run.check_running()
            assert time.monotonic() < deadline, run.output
            time.sleep(0.01)
        os.kill(pids['mpc_1'], signal.SIGKILL)
        assert run.wait(240) == 0, run.output
        assert not pid_alive(pids['mpc_1'])
    finally:
        run.end()
    offline = _offline(tmp_path)
    for unit in ('unit_01', 'unit_02'):
        restarts = json.loads((out / unit / 'logs' / 'restarts.json').read_text())
        assert [(r['node'], r['process'], r['pid_old']) for r in restarts] == [
            ('mpc', 'mpc_1', pids['mpc_1'])]
        assert len(summary_entries(out / unit)) == BATCHES
    for unit in ('unit_03', 'unit_04'):
        assert not (out / unit / 'logs' / 'restarts.json').exists()
        _same(summary_entries(out / unit), offline[unit])
    summary = json.loads((out / 'fleet_summary.json').read_text())
    assert sorted(summary['restarts']) == UNITS and summary['restarts']['unit_03'] == []
    assert summary['restarts']['unit_04'] == []


def test_a_node_of_a_container_that_refuses_to_configure_is_named_with_its_reason(tmp_path):
    """A plant parameter that fails its check, in every unit: the launcher names the
    hosted node and its reason and stops the fleet (exit 2) before any batch."""
    out = tmp_path / 'fleet'
    run = Campaign(out, '--fleet', '2', '--nodes-per-process', '2', batches=1,
                   params={'plant': {'input_timeout_s': -1.0}})
    try:
        code = run.wait(120)
        assert code == 2, run.output
        assert ("/plant': configure failed: parameter input_timeout_s: must be > 0"
                in run.output), run.output
        assert not list(out.glob('unit_*/batch_001.mcap'))
    finally:
        run.end()
