"""Nodes on hosts: the deployment file, the hosts (network namespaces on this machine,
made and removed by the launcher), the three-host campaign against the one-host numbers,
and a host's link cut (`ip link set ... down`) mid-batch and between batches.

Needs root, as CI has: the hosts are real network namespaces on a bridge, DDS discovers
across them by multicast, over UDP only. Every namespace, veth and bridge a test makes is
gone when it ends, failed or not (the `runs` fixture checks it)."""
from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import rclpy  # noqa: F401  (no skip: a suite without ROS must fail, not pass)

from mlmpc_bringup import hosts as hosts_mod
from mlmpc_bringup.deployment import DeploymentError, parse
from mlmpc_core.campaign import run_offline
from mlmpc_core.config import load_config
from mlmpc_core.fleet import plan_fleet
from mlmpc_interfaces.msg import Measurement
from mlmpc_learner.bag import read_batch_log
from mlmpc_ros import names
from support.faults import SHORT, Campaign, summary_entries

ROOT = Path(__file__).resolve().parent.parent
THREE_HOSTS = str(ROOT / 'config' / 'deployments' / 'three_hosts.yaml')
FLEET_THREE_HOSTS = str(ROOT / 'config' / 'deployments' / 'fleet_three_hosts.yaml')
GRAPH = ['plant', 'mpc', 'learner']
PARAMS = {'plant': {'input_timeout_s': 1.0}}


@pytest.fixture
def runs():
    """The run ids of the hosts a test made: none of them is left when it ends, failed or
    not (what a failed test left, its processes gone, is taken down before the check)."""
    made: list[str] = []
    yield made
    left = {run_id: hosts_mod.existing(run_id) for run_id in made}
    left = {run_id: what for run_id, what in left.items() if what['netns'] or what['links']}
    if left:
        hosts_mod.remove_stale()
    assert not left, left


def _offline(out: Path, *sets: str) -> list[dict]:
    """The same campaign in one process, no ROS."""
    return run_offline(load_config(None, ['output.figures=false', *sets]), out)


def _hosts(out: Path, runs: list, timeout: float = 60.0) -> dict:
    """The run's logs/hosts.json, once the launcher wrote it; its run id goes to `runs`."""
    path = out / 'logs' / 'hosts.json'
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if path.is_file():
            doc = json.loads(path.read_text())  # written whole (renamed into place)
            runs.append(doc['run_id'])
            return doc
        time.sleep(0.05)
    raise AssertionError(f'no {path}')


def _wait_for(what: str, pred, run: Campaign, timeout: float = 90.0, poll: float = 0.005):
    deadline = time.monotonic() + timeout
    while not pred():
        run.check_running()
        if time.monotonic() > deadline:
            raise AssertionError(f'no {what} within {timeout:g} s:\n{run.output}')
        time.sleep(poll)


def _cut_for(veth: str, seconds: float) -> None:
    """The host's link down for `seconds`, then up again (also if the wait is cut short)."""
    subprocess.run(['ip', 'link', 'set', veth, 'down'], check=True)
    try:
        time.sleep(seconds)
    finally:
        subprocess.run(['ip', 'link', 'set', veth, 'up'], check=True)


# --- the file and the hosts alone ---------------------------------------------------------

@pytest.mark.parametrize('doc, message', [
    ({'hosts': {'a': ['plant', 'mpc']}}, 'learner placed on no host'),
    ({'hosts': {'a': ['plant'], 'b': ['plant', 'mpc', 'learner']}}, "'plant' is placed on"),
    ({'hosts': {'a': GRAPH}, 'discovery': 'dns'}, 'discovery must be one of'),
    ({'hosts': {'launcher': GRAPH}}, "not 'launcher'"),
    ({'hosts': {'a': ['plant', 'mpc', 'learner', 'hmi']}}, "unknown node 'hmi'"),
    ({'hosts': {'a': GRAPH}, 'ports': 1}, 'unknown key(s) ports'),
    ({'hosts': {'a': GRAPH, 'f': {'serves': 'modbus'}}}, 'serves must be one of opcua'),
    ({'hosts': {'a': GRAPH, 'f': {'serves': 'opcua', 'port': 0}}}, 'port must be an integer'),
    ({'hosts': {'a': GRAPH, 'f': {'serves': 'opcua', 'nodes': ['plant']}}},
     'unknown key(s) nodes'),
    ({'hosts': {'a': GRAPH, 'f': []}}, "host 'f': give a list of nodes, or {serves: opcua}"),
])
def test_a_bad_deployment_is_refused_by_name(doc, message):
    with pytest.raises(DeploymentError, match=message.replace('(', r'\(').replace(')', r'\)')):
        parse(doc, GRAPH)


def test_static_discovery_lists_every_host_and_no_multicast():
    d = parse({'hosts': {'a': ['plant'], 'b': ['mpc', 'learner']}, 'discovery': 'static'},
              GRAPH)
    env = d.ros_env({'a': '10.77.0.1', 'b': '10.77.0.2', 'launcher': '10.77.0.3'})
    assert env['ROS_STATIC_PEERS'] == '10.77.0.1;10.77.0.2;10.77.0.3'
    assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    assert d.host_of('learner') == 'b'


def test_a_serving_host_runs_no_node_has_the_first_address_and_no_dds():
    d = parse({'hosts': {'a': ['plant', 'mpc'], 'field': {'serves': 'opcua'}, 'b': ['learner']},
               'discovery': 'static'}, GRAPH)
    assert d.host_names() == ['field', 'a', 'b', 'launcher']  # field: 10.77.0.1
    assert d.serves['field'].port == 4840 and 'field' not in d.hosts
    env = d.ros_env({'field': '10.77.0.1', 'a': '10.77.0.2', 'b': '10.77.0.3',
                     'launcher': '10.77.0.4'})
    assert env['ROS_STATIC_PEERS'] == '10.77.0.2;10.77.0.3;10.77.0.4'


def test_hosts_of_a_killed_launcher_are_removed_by_the_next_run(runs):
    """A process makes two hosts and is SIGKILLed: they stay, recorded with its PID; the
    next Hosts.create (any run) takes them down."""
    code = ('import sys, time; from mlmpc_bringup.hosts import Hosts; '
            'h = Hosts.create(["a", "b"]); print(h.run_id, flush=True); time.sleep(60)')
    proc = subprocess.Popen([sys.executable, '-c', code], stdout=subprocess.PIPE, text=True)
    try:
        run_id = proc.stdout.readline().strip()
        runs.append(run_id)
        assert hosts_mod.existing(run_id)['netns'] == [f'mlmpc-{run_id}-a', f'mlmpc-{run_id}-b']
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
    assert len(hosts_mod.existing(run_id)['netns']) == 2  # nobody cleaned up
    with hosts_mod.Hosts.create(['c']) as fresh:
        runs.append(fresh.run_id)
        assert hosts_mod.existing(run_id) == {'netns': [], 'links': []}
        assert hosts_mod.existing(fresh.run_id)['netns'] == [f'mlmpc-{fresh.run_id}-c']
    assert not (hosts_mod.STATE_DIR / f'{run_id}.json').exists()


# --- campaigns across hosts ---------------------------------------------------------------

def test_three_hosts_give_the_one_host_numbers(tmp_path, runs):
    """Plant, MPC and learner each in its own namespace (and the launcher in a fourth):
    every number equals the offline loop's, which the one-host graph equals to 1e-9."""
    out = tmp_path / 'run'
    run = Campaign(out, '--deployment', THREE_HOSTS, batches=3)
    try:
        placed = _hosts(out, runs)
        pids = run.wait_for_nodes()
        where = {name: os.stat(f'/proc/{pid}/ns/net').st_ino for name, pid in pids.items()}
        for name, pid in pids.items():
            [host] = [h for h in placed['hosts'].values() if name in h['nodes']]
            assert where[name] == os.stat(f"/run/netns/{host['netns']}").st_ino, name
        assert len(set(where.values())) == 3
        assert os.stat('/proc/self/ns/net').st_ino not in where.values()
        assert run.wait(120) == 0, run.output
    finally:
        run.end()
    graph = summary_entries(out)
    offline = _offline(tmp_path / 'offline', 'batches=3', *SHORT)
    assert len(graph) == 3
    for g, o in zip(graph, offline):
        for key in ('error_norm', 'error_norm_true'):
            assert math.isclose(g[key], o[key], rel_tol=1e-9, abs_tol=0.0), (key, g, o)
        assert g['missed_samples'] == 0 and g['faults'] == []


def test_a_fleet_on_three_hosts_gives_each_units_own_numbers(tmp_path, runs):
    """Two units, the plants' container on the field host, the MPCs' on the control host,
    the learners' on the historian: each unit equals its own offline campaign to 1e-9."""
    out = tmp_path / 'fleet'
    run = Campaign(out, '--deployment', FLEET_THREE_HOSTS, '--fleet', '2', batches=2)
    try:
        placed = _hosts(out, runs)
        assert run.wait(120) == 0, run.output
        assert set(run.pids()) == {'plant_1', 'mpc_1', 'learner_1'}
    finally:
        run.end()
    assert {h['netns'] for h in placed['hosts'].values()} and len(placed['hosts']) == 4
    plans = plan_fleet(None, ['batches=2', *SHORT], 2, seed=0)
    for p in plans:
        graph = summary_entries(out / p.name)
        offline = run_offline(p.cfg, tmp_path / 'offline' / p.name)
        assert len(graph) == 2
        for g, o in zip(graph, offline):
            assert math.isclose(g['error_norm'], o['error_norm'], rel_tol=1e-9, abs_tol=0.0)
            assert g['missed_samples'] == 0


def test_the_mpc_host_cut_off_for_3_s_mid_batch(tmp_path, runs):
    """The MPC's link goes down for 3 s in batch 2: the plant holds its input and marks
    each such sample, the loop resumes by itself once the link is back, the log holds
    what the plant applied, and the campaign finishes."""
    out = tmp_path / 'run'
    # whole batches (400 samples): the cut lands mid-batch
    run = Campaign(out, '--deployment', THREE_HOSTS, batches=3, params=PARAMS,
                   sets=('plant.batch_minutes=80.0',))
    try:
        veth = _hosts(out, runs)['hosts']['control']['veth']
        _wait_for('batch 1 log', (out / 'batch_001.mcap').is_file, run, poll=0.05)
        time.sleep(0.3)
        _cut_for(veth, 3.0)
        assert run.wait(120) == 0, run.output
    finally:
        run.end()
    entries = summary_entries(out)
    assert [e['batch'] for e in entries] == [1, 2, 3]
    hit = [e for e in entries if e['missed_samples'] > 0]
    assert len(hit) == 1, [(e['batch'], e['missed_samples']) for e in entries]
    hit = hit[0]
    assert 1 <= hit['missed_samples'] <= 20 and hit['degraded']  # back within seconds
    [held] = [f for f in hit['faults'] if f['kind'] == 'held_samples']
    log = read_batch_log(out / f"batch_{hit['batch']:03d}.mcap")
    meas = [m for _, _, m in log['topics'][names.MEASUREMENT]['messages']]
    assert [m.sample for m in meas] == list(range(len(meas)))
    status = {m.sample - 1: m.input_status for m in meas[1:]}
    assert sorted(k for k, s in status.items() if s == Measurement.INPUT_HELD) == held['samples']
    for k in held['samples']:  # 'hold': the interval got the input of the one before
        assert list(meas[k + 1].u_applied) == list(meas[k].u_applied)
    assert max(held['samples']) < len(meas) - 2  # then fresh inputs again, to the end
    assert all(status[k] == Measurement.INPUT_FRESH for k in range(max(held['samples']) + 1,
                                                                   len(meas) - 1))
    before = [e for e in entries if e['batch'] < hit['batch']]
    for e, o in zip(before, _offline(tmp_path / 'offline', 'batches=3')):
        assert math.isclose(e['error_norm'], o['error_norm'], rel_tol=1e-9, abs_tol=0.0)


def test_the_learner_host_cut_off_between_batches(tmp_path, runs):
    """The learner's link goes down for 3 s as batch 1 ends (while it estimates and
    pushes the next model): the campaign finishes by itself, with the numbers of the
    undisturbed loop, nothing missed and every sample recorded once."""
    out = tmp_path / 'run'
    sets = ('plant.batch_minutes=40.0', 'learner.method=m2')
    run = Campaign(out, '--deployment', THREE_HOSTS, batches=2, params=PARAMS, sets=sets)
    try:
        veth = _hosts(out, runs)['hosts']['historian']['veth']
        plant_log = out / 'logs' / 'plant.log'
        _wait_for('the end of batch 1', lambda: plant_log.is_file()
                  and 'batch 1 attempt 1 done' in plant_log.read_text(), run)
        _cut_for(veth, 3.0)
        assert run.wait(120) == 0, run.output
    finally:
        run.end()
    entries = summary_entries(out)
    assert [e['batch'] for e in entries] == [1, 2]
    recorded = {}
    for e, o in zip(entries, _offline(tmp_path / 'offline', 'batches=2', *sets)):
        assert math.isclose(e['error_norm'], o['error_norm'], rel_tol=1e-9, abs_tol=0.0)
        assert (e['attempt'], e['missed_samples']) == (1, 0)
        log = read_batch_log(out / f"batch_{e['batch']:03d}.mcap")
        recorded[e['batch']] = log['topics'][names.MEASUREMENT]['messages']
        samples = [m.sample for _, _, m in recorded[e['batch']]]
        assert samples == list(range(len(samples))) and len(samples) == o['samples'] + 1
    # the cut fell between the batches: batch 2 began only once the link was back
    assert recorded[2][0][0] - recorded[1][-1][0] > 2.5e9
