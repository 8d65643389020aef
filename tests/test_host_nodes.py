"""The two sides that the single launcher, a host agent and the coordinator are made of:
a host's processes (HostNodes: started, supervised, restarts reported; real processes, no
ROS) and the campaign's driver (CampaignDriver: the lifecycle side, on a real rclpy node
of this process, with no node of the graph to bring up)."""
from __future__ import annotations

import json
import os
import signal
import sys
import time

import pytest

from mlmpc_bringup.host_nodes import HostNodes, HostState
from mlmpc_bringup.layout import GraphProcess
from mlmpc_bringup.supervise import NotRestarted

WAIT_S = 30.0  # for a process to end or come back; a bound, never a measured time
SLEEP = [sys.executable, '-c', 'import time; time.sleep(120)']


class Reports:
    """What HostNodes hands its restart records to (unit_follower.RestartReports on the
    graph): kept here to be read."""

    def __init__(self):
        self.records: list = []

    def at_death(self, proc):
        return {'in_progress': {u: {'batch': 3, 'attempt': 1} for u in proc.units}}

    def report(self, proc, record):
        self.records.append((proc.name, record))


def _procs(*roles):
    return [GraphProcess(role, role, ('',), container=False) for role in roles]


def _until(host, now_state=None, want=lambda r: r):
    """Poll until want(restarted) or the host reaches now_state; what the last poll gave."""
    deadline = time.monotonic() + WAIT_S
    while time.monotonic() < deadline:
        restarted, _others = host.poll(time.monotonic())
        if (now_state is not None and host.state is now_state) or \
                (now_state is None and want(restarted)):
            return restarted
        time.sleep(0.05)
    raise AssertionError(f'host still {host.state.name} after {WAIT_S:g} s')


def _gone(pid):
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    return False


def test_a_host_starts_its_processes_restarts_one_that_dies_and_stops_them(tmp_path):
    reports = Reports()
    with HostNodes(_procs('plant', 'mpc'), tmp_path / 'logs', print, reports,
                   backoff_s=(0.0,)) as host:
        assert host.state is HostState.WAITING
        assert host.poll(time.monotonic()) == ([], []) and host.pids() == {}
        host.start(lambda proc: SLEEP, resume=True, word='joined')
        assert host.state is HostState.RUNNING
        with pytest.raises(RuntimeError):
            host.start(lambda proc: SLEEP)
        pids = host.pids()
        assert set(pids) == {'plant', 'mpc'}
        assert json.loads((tmp_path / 'logs' / 'pids.json').read_text()) == pids
        assert (tmp_path / 'logs' / 'mpc.log').read_text().startswith('\n--- joined ')
        os.kill(pids['mpc'], signal.SIGKILL)
        restarted = _until(host)
        (name, record), = restarted
        assert name == 'mpc' and reports.records == restarted
        assert record['exit_code'] == -signal.SIGKILL and record['pid_old'] == pids['mpc']
        assert record['pid_new'] == host.pids()['mpc'] != pids['mpc']
        assert record['restart'] == 1 and record['in_progress'] == {'': {'batch': 3,
                                                                         'attempt': 1}}
        assert host.pids()['plant'] == pids['plant']
        assert '--- restart 1 at ' in host.log_of('mpc')
        live = host.pids()
        codes = host.stop()
    assert host.state is HostState.STOPPED
    assert set(codes) == {'plant', 'mpc'}
    assert all(_gone(pid) for pid in live.values())


def test_a_host_whose_processes_all_exit_0_is_finished_and_restarts_none(tmp_path):
    reports = Reports()
    with HostNodes(_procs('plant', 'mpc', 'learner'), tmp_path / 'logs', print, reports,
                   done_on_zero=True) as host:
        host.start(lambda proc: [sys.executable, '-c', 'pass'])
        _until(host, HostState.FINISHED)
        assert host.pids() == {} and reports.records == []


def test_a_process_given_up_on_is_raised_with_whether_its_config_is_bad(tmp_path):
    with HostNodes(_procs('plant'), tmp_path / 'a', print, Reports(), respawn=False) as host:
        host.start(lambda proc: SLEEP)
        os.kill(host.pids()['plant'], signal.SIGKILL)
        with pytest.raises(NotRestarted) as raised:
            _until(host, HostState.FINISHED)
        assert not raised.value.config_error
    with HostNodes(_procs('mpc'), tmp_path / 'b', print, Reports()) as host:
        host.start(lambda proc: [sys.executable, '-c', 'import sys; sys.exit(2)'])
        with pytest.raises(NotRestarted) as raised:
            _until(host, HostState.FINISHED)
        assert raised.value.config_error and 'not restarted' in str(raised.value)


def test_processes_that_replace_an_earlier_agents_are_reported_as_replaced(tmp_path):
    reports = Reports()
    with HostNodes(_procs('plant', 'mpc'), tmp_path / 'logs', print, reports) as host:
        host.start(lambda proc: SLEEP)
        host.replaced({'mpc': 4242, 'learner': 4343})  # the learner is not on this host
        (name, record), = reports.records
        assert name == 'mpc'
        assert {k: record[k] for k in ('exit_code', 'pid_old', 'pid_new', 'restart',
                                       'with_agent')} == {
            'exit_code': -1, 'pid_old': 4242, 'pid_new': host.pids()['mpc'], 'restart': 1,
            'with_agent': True}
        assert record['in_progress'] == {'': {'batch': 3, 'attempt': 1}}


# --- the driver ------------------------------------------------------------------------

def test_the_driver_brings_up_restarted_nodes_ends_with_the_learners_and_times_out(tmp_path):
    """A unit of a name of its own, so that no graph another test runs answers."""
    from mlmpc_bringup.campaign_driver import CampaignDriver, CampaignFailed, DriverState
    from mlmpc_bringup.lifecycle_plan import Stage
    from mlmpc_bringup.ros_loop import own_node
    from mlmpc_bringup.run_folder import plan_run, prepare
    from mlmpc_bringup.unit_follower import GraphUnit, UnitFollower
    from mlmpc_core.config import load_config
    from mlmpc_interfaces.msg import BatchEvent
    from mlmpc_ros.names import ROLES

    unit_name = f'drv{os.getpid()}'
    out = tmp_path / 'run'
    cfg = load_config(None, ['batches=2'])
    unit = GraphUnit(unit_name, cfg, out, prepare(plan_run(out, cfg)))
    procs = [GraphProcess(f'{role}_x', role, (unit_name,), container=False) for role in ROLES]
    lines: list[str] = []
    with own_node('driver_test') as (node, executor):
        followers = {unit_name: UnitFollower(unit, node)}
        driver = CampaignDriver(node, followers, procs, lines.append, started=0.0,
                                timeout_s=100.0, late=lambda: 'late here')
        assert driver.state is DriverState.BRINGING_UP
        assert driver.poll(10.0) is DriverState.BRINGING_UP
        plan = driver.lifecycle.plan
        assert plan.order == [f'{unit_name}/{role}' for role in ROLES]
        assert {plan.stage(n) for n in plan.order} == {Stage.WAITING}  # no services here

        driver.restarted(['mpc_x', 'mpc_x'])
        assert driver.lifecycle.replaced == {f'{unit_name}/mpc'}
        assert not plan.nodes[f'{unit_name}/mpc'].ordered  # brought up at once, alone

        with pytest.raises(CampaignFailed) as late:
            driver.poll(100.5)
        assert str(late.value) == 'campaign not done after 100 s; late here'
        assert late.value.exit_code == 1

        done = BatchEvent(event=BatchEvent.CAMPAIGN_DONE, batch=2, detail_json=json.dumps(
            {'out_dir': str(out), 'batches_done': 2}))
        followers[unit_name].on_learner_event(followers[unit_name].auth.sign(done))
        assert driver.state is DriverState.DONE
        assert driver.outcome() == {unit_name: {'out_dir': str(out), 'batches_done': 2,
                                                'restarts': []}}
        assert driver.shutdown(executor) == dict.fromkeys(reversed(plan.order), False)
        assert driver.state is DriverState.SHUT_DOWN
