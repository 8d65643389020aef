"""A campaign across hosts that share nothing but the network: each host's agent
(`mlmpc-host`) is a command of its own, started in its host's network namespace with
`ip netns exec`, with its own folder; the coordinator (`mlmpc-campaign --coordinate`)
runs on a host of its own and starts nothing. The numbers equal the offline loop's (which
the single launcher's equal, tests/test_deployment.py) to 1e-9; each fault between the
machines is survived; a host with another key is refused, counted and changes nothing.

Needs root, as CI has. The `site` fixture checks that every agent, coordinator, node and
namespace of a test is gone when it ends, failed or not."""
from __future__ import annotations

import json
import math
import os
import shutil
import signal
import subprocess
import time
from pathlib import Path

import pytest

import rclpy  # noqa: F401  (no skip: a suite without ROS must fail, not pass)

from mlmpc_bringup.deployment import LAUNCHER_HOST, load
from mlmpc_bringup.hosts import Hosts, existing
from mlmpc_core.campaign import run_offline
from mlmpc_core.config import load_config
from mlmpc_core.fleet import plan_fleet
from mlmpc_ros.auth import create_key_file
from mlmpc_ros.names import ROLES
from support.faults import SHORT, kill_alive, pid_alive, summary_entries

ROOT = Path(__file__).resolve().parent.parent
THREE_HOSTS = str(ROOT / 'config' / 'deployments' / 'three_hosts.yaml')
STRANGER = 'stranger'  # a namespace on the same bridge, for a host with another key


class Site:
    """The hosts of three_hosts.yaml (and the coordinator's, and a stranger's) as network
    namespaces; each process started on one with `ip netns exec`, its folder and output
    under tmp/<name>."""

    def __init__(self, tmp: Path, deployment: str = THREE_HOSTS):
        self.tmp = tmp
        self.file = deployment
        self.deployment = load(deployment, list(ROLES))
        self.hosts = Hosts.create([*self.deployment.host_names(), STRANGER])
        self.procs: dict[str, subprocess.Popen] = {}
        self.node_pids: set[int] = set()
        self.keys = tmp / 'keys'
        self.key = self.keys / 'campaign.key'
        subprocess.run(['mlmpc-campaign-key', 'new', str(self.key)], check=True,
                       capture_output=True)

    def folder(self, name: str) -> Path:
        return self.tmp / name

    def key_of(self, host: str, key: Path | None = None) -> Path:
        """The key as provisioned to one host: its own copy, mode 0600."""
        copy = self.keys / f'{host}.key'
        shutil.copyfile(key or self.key, copy)
        copy.chmod(0o600)
        return copy

    def start(self, name: str, on: str, argv: list[str]) -> subprocess.Popen:
        out = self.folder(name)
        out.mkdir(parents=True, exist_ok=True)
        with open(out / 'stdout.txt', 'ab') as log:
            proc = subprocess.Popen(['ip', 'netns', 'exec', self.hosts.hosts[on].netns, *argv],
                                    stdout=log, stderr=subprocess.STDOUT)
        self.procs[name] = proc
        return proc

    def agent(self, host: str, *sets: str, name: str | None = None, on: str | None = None,
              key: Path | None = None) -> subprocess.Popen:
        name = name or host
        return self.start(name, on or host, [
            'mlmpc-host', '--deployment', self.file, '--host', host,
            '--out', str(self.folder(name)), '--key-file', str(key or self.key_of(name)),
            '--param', 'plant.input_timeout_s=1.0', *_sets(sets)])

    def coordinator(self, *options: str) -> subprocess.Popen:
        return self.start('coordinator', LAUNCHER_HOST, [
            'mlmpc-campaign', '--deployment', self.file, '--coordinate',
            '--key-file', str(self.key_of('coordinator')),
            '--out', str(self.folder('coordinator')), *options])

    def output(self, name: str) -> str:
        return (self.folder(name) / 'stdout.txt').read_text(errors='replace')

    def pids(self, name: str) -> dict:
        try:
            doc = json.loads((self.folder(name) / 'logs' / 'pids.json').read_text())
        except (FileNotFoundError, json.JSONDecodeError):
            return {}
        self.node_pids.update(doc.values())
        return doc

    def wait(self, name: str, timeout: float = 150.0) -> int:
        try:
            return self.procs[name].wait(timeout)
        except subprocess.TimeoutExpired:
            raise AssertionError(f'{name} did not end within {timeout:g} s:\n'
                                 + self.output(name)) from None

    def wait_for(self, what: str, pred, timeout: float = 90.0) -> None:
        deadline = time.monotonic() + timeout
        while not pred():
            for name, proc in self.procs.items():
                if proc.poll() not in (None, 0):
                    raise AssertionError(f'{name} ended ({proc.returncode}):\n'
                                         + self.output(name))
            if time.monotonic() > deadline:
                raise AssertionError(f'no {what} within {timeout:g} s')
            time.sleep(0.05)

    def end(self) -> list[str]:
        """Every process still running: SIGINT, SIGKILL 20 s on; then any node left.
        What was still alive afterwards."""
        for name in self.procs:
            self.pids(name)
        for proc in self.procs.values():
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
        for proc in self.procs.values():
            try:
                proc.wait(20)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(10)
        time.sleep(0.5)  # the parent-death signal of a killed agent's nodes
        left = [str(p) for p in self.node_pids if pid_alive(p)]
        kill_alive(self.node_pids)
        return left


def _sets(sets) -> list[str]:
    return [a for s in ('batches=3', *SHORT, *sets) for a in ('--set', s)]


@pytest.fixture
def site(tmp_path, request):
    """The site of the test's deployment (parametrize `deployment` indirectly; default
    three_hosts.yaml)."""
    s = Site(tmp_path, getattr(request, 'param', THREE_HOSTS))
    try:
        yield s
    finally:
        alive = s.end()
        run_id = s.hosts.run_id
        s.hosts.remove()
        assert not alive, f'nodes left alive: {alive}'
        assert existing(run_id) == {'netns': [], 'links': []}


def _offline(tmp: Path, *sets: str) -> list[dict]:
    return run_offline(load_config(None, ['batches=3', *SHORT, *sets]), tmp / 'offline')


def _same_numbers(entries: list[dict], offline: list[dict]) -> None:
    assert [e['batch'] for e in entries] == [o['batch'] for o in offline]
    for e, o in zip(entries, offline):
        for key in ('error_norm', 'error_norm_true'):
            assert math.isclose(e[key], o[key], rel_tol=1e-9, abs_tol=0.0), (key, e, o)


# Batches of 800 samples, so a fault timed from a batch's start lands inside it: a
# lockstep batch of 400 samples took 0.45 s on the fastest computer this ran on.
LONG_BATCH = 'plant.batch_minutes=160.0'


def _start_site(site: Site, *sets: str, host_timeout: str | None = None) -> None:
    for host in site.deployment.hosts:
        site.agent(host, *sets)
    site.coordinator(*(('--host-timeout', host_timeout) if host_timeout else ()), *_sets(sets))


def _in_batch_2(site: Site) -> None:
    """Once batch 2 runs: the learner RESETs the plant after the MPC took the batch's
    model (the estimate after batch 1 can take a while on a busy computer), then STARTs
    it, one service call later."""
    plant_log = site.folder('field') / 'logs' / 'plant.log'
    site.wait_for('batch 2 started', lambda: plant_log.is_file() and 'RESET by learner at '
                  'batch 1 ' in plant_log.read_text(errors='replace'))
    time.sleep(0.2)


def _kill_coordinator(site: Site) -> None:  # SIGKILL: its -9 is no failure of the site
    killed = site.procs.pop('coordinator')
    killed.send_signal(signal.SIGKILL)
    killed.wait(10)


def _resume_to_the_end(site: Site) -> None:
    """Agents and nodes live on, idle; `--coordinate --resume` ends it, and them."""
    for host in site.deployment.hosts:
        assert site.procs[host].poll() is None, site.output(host)
        assert all(pid_alive(p) for p in site.pids(host).values()), host
    site.coordinator('--resume')
    assert site.wait('coordinator') == 0, site.output('coordinator')
    for host in site.deployment.hosts:
        assert site.wait(host, 30) == 0, site.output(host)
        assert site.pids(host) == {}, host


# --- the campaign ---------------------------------------------------------------------

def test_three_agents_give_the_one_host_numbers_each_in_its_own_folder(site, tmp_path):
    """Three agents, each its own command on its own host, and the coordinator on a
    fourth: every error_norm equals the offline loop's; each host wrote only into its
    folder: node logs and PIDs everywhere, the batch logs and summary on the learner's
    host, the summary from the graph's events on the coordinator's."""
    _start_site(site)
    assert site.wait('coordinator') == 0, site.output('coordinator')
    for host in site.deployment.hosts:
        assert site.wait(host, 30) == 0, site.output(host)  # finalized: the agent ends
    offline = _offline(tmp_path)
    historian = site.folder('historian')
    _same_numbers(summary_entries(historian), offline)
    _same_numbers(summary_entries(site.folder('coordinator')), offline)
    for host, nodes in site.deployment.hosts.items():
        logs = site.folder(host) / 'logs'
        assert sorted(p.stem for p in logs.glob('*.log')) == sorted(nodes), host
        assert json.loads((logs / 'pids.json').read_text()) == {}  # every node ended
    assert sorted(p.name for p in historian.glob('batch_*.mcap')) == \
        [f'batch_00{b}.mcap' for b in (1, 2, 3)]
    for host in ('field', 'control', 'coordinator'):
        assert not list(site.folder(host).glob('batch_*')), host
    made = {p.relative_to(tmp_path).parts[0] for p in tmp_path.rglob('*') if p.is_file()}
    assert made == {'keys', 'offline', 'coordinator', *site.deployment.hosts}
    assert json.loads((site.folder('coordinator') / 'hosts.json').read_text())['refused'] == {}


def test_a_host_with_another_key_is_refused_and_changes_no_number(site, tmp_path):
    """A fourth agent that calls itself the control host but holds another key: the
    coordinator refuses and counts its beats, it never hears a coordinator of its own
    campaign so it starts no node, and the campaign's numbers are the offline loop's."""
    other = create_key_file(site.keys / 'other.key')
    site.agent('control', name=STRANGER, on=STRANGER, key=site.key_of(STRANGER, other))
    _start_site(site)
    assert site.wait('coordinator') == 0, site.output('coordinator')
    doc = json.loads((site.folder('coordinator') / 'hosts.json').read_text())
    # counted: how many beats fell in the campaign depends on how long it ran
    assert doc['refused'].get('control', 0) >= 1, doc['refused']
    assert 'refused the beats of a host calling itself' in site.output('coordinator')
    assert site.procs[STRANGER].poll() is None  # still waiting, nothing started
    assert site.pids(STRANGER) == {}
    assert 'refused a coordinator' in site.output(STRANGER)
    _same_numbers(summary_entries(site.folder('historian')), _offline(tmp_path))


# --- faults between the machines ----------------------------------------------------------

def test_the_control_agent_killed_mid_batch_and_started_again(site, tmp_path):
    """The control host's agent is SIGKILLed in batch 2 (its MPC ends with it) and started
    again 5 s later: the coordinator reports the host lost, the learner aborts the cut
    attempt, the new MPC is brought up and the batch runs again, as after a node's death:
    the campaign completes, the cut batch is recorded with its faults, and every batch,
    the one run again too, has the offline loop's numbers."""
    sets = (LONG_BATCH,)  # the kill lands mid-batch
    _start_site(site, *sets, host_timeout='3')
    _in_batch_2(site)
    [mpc] = site.pids('control').values()
    site.procs['control'].send_signal(signal.SIGKILL)
    site.procs['control'].wait(10)
    time.sleep(1.0)
    assert not pid_alive(mpc)  # ended with its agent
    time.sleep(4.0)
    site.agent('control', *sets)
    assert site.wait('coordinator', 240) == 0, site.output('coordinator')
    coordinator = site.output('coordinator')
    assert "host 'control' lost" in coordinator and 'replaced' in coordinator
    entries = summary_entries(site.folder('historian'))
    assert [e['batch'] for e in entries] == [1, 2, 3]
    restarts = json.loads((site.folder('control') / 'logs' / 'restarts.json').read_text())
    assert [(r['node'], r['pid_old'], r['with_agent']) for r in restarts] == [('mpc', mpc, True)]
    # the batch the kill cut (a restarted agent may know only an earlier one as it starts)
    [cut] = [e for e in entries if e['attempt'] > 1]
    assert cut['batch'] == 2 and restarts[0]['batch'] <= 2, (cut, restarts)
    assert any(f['kind'] == 'node_restart' for f in cut['faults']), cut['faults']
    [aborted] = [f for f in cut['faults'] if f['kind'] == 'aborted_attempt']
    assert aborted['reason'] == "host 'control' lost: no beat for 3 s", aborted
    assert cut['attempt'] == aborted['attempt'] + 1
    assert (site.folder('historian') / aborted['log']).is_file()
    assert f"batch {cut['batch']} attempt {aborted['attempt']} cut" in coordinator
    _same_numbers(entries, _offline(tmp_path, *sets))


def test_the_control_host_cut_off_for_3_s_mid_batch(site, tmp_path):
    """The control host's link down for 3 s in batch 2: no host is lost (the beats come
    back within host_timeout_s), the plant holds its input and marks those samples, and
    the campaign completes with the undisturbed numbers before the cut."""
    sets = (LONG_BATCH,)  # the cut lands mid-batch
    _start_site(site, *sets)
    _in_batch_2(site)
    veth = site.hosts.hosts['control'].veth
    subprocess.run(['ip', 'link', 'set', veth, 'down'], check=True)
    try:
        time.sleep(3.0)
    finally:
        subprocess.run(['ip', 'link', 'set', veth, 'up'], check=True)
    assert site.wait('coordinator', 240) == 0, site.output('coordinator')
    assert 'lost' not in site.output('coordinator')
    entries = summary_entries(site.folder('historian'))
    assert [e['batch'] for e in entries] == [1, 2, 3]
    [hit] = [e for e in entries if e['missed_samples'] > 0]
    assert 1 <= hit['missed_samples'] <= 20 and hit['degraded']
    _same_numbers([e for e in entries if e['batch'] < hit['batch']],
                  _offline(tmp_path, *sets)[:hit['batch'] - 1])


def test_a_killed_coordinator_leaves_the_nodes_alive_and_resume_completes(site, tmp_path):
    """The coordinator SIGKILLed after batch 1: every agent and node lives on, idle: the
    learner finishes the batch it runs but begins no new one once no beat of the
    coordinator has been heard for the host timeout; `--coordinate --resume` on the
    coordinator's folder (its config) sees the campaign to its end and shuts every node
    down: the summary from the graph's events has every batch, with the numbers of the
    offline loop."""
    # 8 batches: more of the campaign is left after the kill than the host timeout (on a
    # fast computer the learner may begin a batch or two before it times out)
    sets = ('batches=8', 'plant.batch_minutes=80.0')
    _start_site(site, *sets, host_timeout='1')
    summary = site.folder('coordinator') / 'summary.json'
    site.wait_for('batch 1 in the coordinator\'s summary',
                  lambda: summary.is_file() and json.loads(summary.read_text())['batches'])
    _kill_coordinator(site)
    historian = site.folder('historian')
    at_kill = len(summary_entries(historian))
    learner_log = historian / 'logs' / 'learner.log'
    site.wait_for('the learner idle', lambda: 'no new run until one is heard'
                  in learner_log.read_text(errors='replace'), timeout=60)
    idle = len(summary_entries(historian))
    assert at_kill <= idle < 8, (at_kill, idle)  # it did not run on to the end alone
    time.sleep(3.0)
    assert len(summary_entries(historian)) == idle
    assert not (historian / f'batch_00{idle + 1}.mcap.tmp').exists()  # none begun
    _resume_to_the_end(site)
    offline = _offline(tmp_path, *sets)
    _same_numbers(summary_entries(site.folder('coordinator')), offline)
    _same_numbers(summary_entries(historian), offline)


def test_a_stop_signal_ends_the_agents_nodes_cleanly(site):
    """SIGTERM to an agent whose nodes run: they are stopped (SIGINT, a clean shutdown),
    none is restarted, and the agent exits 128+15."""
    _start_site(site, 'batches=20')
    site.wait_for('the MPC', lambda: site.pids('control'))
    [mpc] = site.pids('control').values()
    site.procs['control'].send_signal(signal.SIGTERM)
    assert site.wait('control', 30) == 128 + signal.SIGTERM
    assert not pid_alive(mpc)
    assert 'restarting' not in site.output('control')


FLEET_ON_HOSTS = ROOT / 'tests' / 'support' / 'fleet_two_units_three_hosts.yaml'


def test_a_fleet_across_the_agents_gives_each_units_own_numbers(site, tmp_path):
    """Two units, one container per role and host, unit_01 of one batch and unit_02 of
    five; the coordinator SIGKILLed once unit_01's batch is in its summary. `--coordinate
    --resume` goes on with both, the complete unit_01 not run again: each equals its own
    offline campaign to 1e-9 on the learner's and the coordinator's host, no batch past
    its end or again."""
    fleet = tmp_path / 'fleet.yaml'  # on the site's hosts: the same names
    # unit_02 of 5 batches: more of it is left after the kill than the host timeout
    fleet.write_text(FLEET_ON_HOSTS.read_text() + '  unit_config:\n    unit_01: {batches: 1}\n'
                     '    unit_02: {batches: 5}\n')
    site.file, site.deployment = str(fleet), load(str(fleet), list(ROLES))
    sets = (LONG_BATCH,)
    _start_site(site, *sets, host_timeout='1')
    spec = site.deployment.fleet
    plans = plan_fleet(None, ['batches=3', *SHORT, *sets], spec.units, seed=spec.seed,
                       per_unit=spec.per_unit)
    heard = [site.folder('coordinator') / p.name / 'summary.json' for p in plans]
    site.wait_for("unit_01's batch in the coordinator's summary", lambda: heard[0].is_file()
                  and json.loads(heard[0].read_text())['batches'])
    _kill_coordinator(site)
    log = site.folder('historian') / 'logs' / 'learner_1.log'  # both learners' container
    site.wait_for("unit_02's learner idle", lambda: '[unit_02.learner]: no beat of the '
                  'coordinator' in log.read_text(errors='replace'), 60)
    _resume_to_the_end(site)
    for host, (role,) in site.deployment.hosts.items():
        assert [p.stem for p in (site.folder(host) / 'logs').glob('*.log')] == [f'{role}_1']
    for p, summary in zip(plans, heard):
        unit, offline = site.folder('historian') / p.name, run_offline(p.cfg, tmp_path / p.name)
        _same_numbers(summary_entries(unit), offline)  # unit_01: batch 1, unit_02: 1-5
        assert {e['attempt'] for e in summary_entries(unit)} == {1}  # none again
        assert sorted(f.name for f in unit.glob('batch_*')) == \
            [f'batch_00{o["batch"]}.mcap' for o in offline]  # none cut, none past its end
        _same_numbers(summary_entries(summary.parent), offline)
        assert 'done' in json.loads(summary.read_text())


def test_a_node_killed_under_its_agent_is_restarted_by_it(site, tmp_path):
    """The MPC SIGKILLed mid-batch: its agent restarts it (the launcher's policy),
    announces it, records it in its own folder, and the coordinator brings the new MPC
    up from the PID change in the agent's beat; the campaign completes."""
    sets = ('plant.batch_minutes=80.0',)
    _start_site(site, *sets)
    site.wait_for('batch 1 log', (site.folder('historian') / 'batch_001.mcap').is_file)
    time.sleep(0.5)
    [mpc] = site.pids('control').values()
    os.kill(mpc, signal.SIGKILL)
    assert site.wait('coordinator', 240) == 0, site.output('coordinator')
    assert 'restarting in 0.5 s (restart 1 of 3)' in site.output('control')
    assert 'replaced' in site.output('coordinator') and 'lost' not in site.output('coordinator')
    [record] = json.loads((site.folder('control') / 'logs' / 'restarts.json').read_text())
    assert (record['node'], record['pid_old'], record['exit_code']) == ('mpc', mpc, -9)
    entries = summary_entries(site.folder('historian'))
    assert [e['batch'] for e in entries] == [1, 2, 3]
    # in the entry of the run it cut; a kill as a lockstep batch ends lands in the next run
    hit = [e['batch'] for e in entries if any(f['kind'] == 'node_restart' for f in e['faults'])]
    assert hit and hit[0] in (record['batch'], record['batch'] + 1), (record, entries)
