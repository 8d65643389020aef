"""/diagnostics on the real graph: every node reports about once a second; a missed sample
(the MPC stopped with SIGSTOP) turns the plant's status to WARN; the batch logs hold
/diagnostics. Also: the operator screen started with --hmi is respawned outside the
campaign's records."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import rclpy  # noqa: E402  (no skip: a suite without ROS must fail, not pass)
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from rclpy.node import Node  # noqa: E402

from mlmpc_core.health import OK, WARN  # noqa: E402
from mlmpc_core.summary import load_campaign  # noqa: E402
from mlmpc_learner.bag import read_batch_log  # noqa: E402
from mlmpc_ros.diagnostics import QOS, TOPIC, TYPE_NAME, level_of_status, \
    status_values  # noqa: E402
from support.faults import free_port, stop_by_pid  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
RUN_CAMPAIGN = str(ROOT / 'scripts' / 'run_campaign.py')
KEYS = {
    'plant': {'batch', 'sample', 'missed_samples', 'held_inputs', 'late_inputs', 'pid'},
    'mpc': {'qp_solve_median_us', 'qp_solve_p99_us', 'fallbacks', 'rejected_measurements',
            'rejected_updates', 'dropped', 'model_batch'},
    'learner': {'phase', 'log', 'log_bytes', 'last_estimate_batch', 'model_update'},
}


def test_missed_sample_turns_the_plant_warn_and_logs_hold_diagnostics(tmp_path):
    out = tmp_path / 'run'
    # realtime, 10 samples a wall second: a batch of 40 samples lasts 4 s, so the MPC can
    # be stopped mid-batch (lockstep runs a batch in a fraction of a second); the plant
    # then applies its safe input at every tick, a missed sample each. The plant's ERROR
    # bound on missed samples is off here: at the default (10) the WARN would last about
    # one second, one 1 Hz status, and a status that comes late is already an ERROR.
    argv = [sys.executable, RUN_CAMPAIGN, '--out', str(out), '--set', 'batches=2',
            '--set', 'plant.batch_minutes=8.0', '--set', 'output.figures=false',
            '--timing', 'realtime', '--rate-factor', '120',
            '--param', 'plant.input_timeout_s=1.0',
            '--param', 'plant.diag.missed_samples.error=0.0',
            '--hmi', '--hmi-port', str(free_port())]
    with open(tmp_path / 'launcher.txt', 'wb') as log:
        launcher = subprocess.Popen(argv, stdout=log, stderr=subprocess.STDOUT,
                                    start_new_session=True)
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = Node('diagnostics_reader', context=ctx)
    seen: list[tuple[float, str, int, str, dict]] = []
    node.create_subscription(DiagnosticArray, TOPIC, lambda m: seen.extend(
        (time.monotonic(), status_values(s).get('node', ''), level_of_status(s), s.message,
         status_values(s)) for s in m.status), QOS)
    executor = rclpy.executors.SingleThreadedExecutor(context=ctx)
    executor.add_node(node)

    def wait_for(pred, timeout, what):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
            hit = next((s for s in reversed(seen) if pred(s)), None)
            if hit is not None:
                return hit
            assert launcher.poll() is None, (tmp_path / 'launcher.txt').read_text()
        raise AssertionError(f'no {what} within {timeout} s; last statuses: {seen[-6:]}')

    stopped = None
    try:
        ok = wait_for(lambda s: s[1] == 'plant' and s[2] == OK and s[4].get('running') == 'true'
                      and 3 <= int(s[4]['sample']) <= 20, 60, 'plant status mid-batch')
        mpc_pid = json.loads((out / 'logs' / 'pids.json').read_text())['mpc']
        os.kill(mpc_pid, signal.SIGSTOP)
        stopped, t_stop = mpc_pid, time.monotonic()
        warn = wait_for(lambda s: s[0] > t_stop and s[1] == 'plant' and s[2] == WARN, 5,
                        'plant WARN after SIGSTOP of the MPC')
        os.kill(mpc_pid, signal.SIGCONT)
        stopped = None
        # the operator screen (--hmi) is no part of the campaign: killed, it is started
        # again, and the campaign neither fails nor counts it as a fault
        os.kill(json.loads((out / 'logs' / 'pids.json').read_text())['hmi'], signal.SIGKILL)
        deadline = time.monotonic() + 90
        while launcher.poll() is None and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.1)
        assert launcher.poll() == 0, (tmp_path / 'launcher.txt').read_text()
        assert 'HMI restarted (pid' in (tmp_path / 'launcher.txt').read_text()
    finally:
        if stopped is not None:
            os.kill(stopped, signal.SIGCONT)
        stop_by_pid(launcher)
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()
        rclpy.shutdown(context=ctx)

    # the WARN: a missed sample of the batch in progress, and why, in the status
    values = warn[4]
    assert int(values['missed_samples']) >= 1 and int(values['held_inputs']) >= 1
    assert 'missed_samples' in warn[3] and '>= 1' in warn[3]
    assert values['batch'] == ok[4]['batch'] and values['running'] == 'true'
    # every node reported, with its keys, about once a second (per pid: a node's statuses)
    for role, keys in KEYS.items():
        mine = [s for s in seen if s[1] == role]
        assert mine, f'no status from {role}'
        assert keys <= set(mine[-1][4]), (role, sorted(mine[-1][4]))
        times = [s[0] for s in mine]
        gaps = sorted(b - a for a, b in zip(times, times[1:]))
        assert 0.5 < gaps[len(gaps) // 2] < 1.5, (role, gaps)
    # (a node's statuses before it is configured hold only its lifecycle state)
    assert any(s[1] == 'mpc' and s[4].get('qp_solve_p99_us', '') not in ('', 'nan')
               for s in seen)
    assert any(s[1] == 'learner' and s[4].get('log', '').endswith('.mcap.tmp')
               and int(s[4]['log_bytes']) > 0 for s in seen)
    # the batch that lost samples says so in its summary entry; the screen's restart is
    # in no record
    entries = {e['batch']: e for e in load_campaign(out, False)['batches']}
    assert entries[int(values['batch'])]['missed_samples'] >= 1
    assert not any(f['kind'] == 'node_restart' for e in entries.values() for f in e['faults'])
    restarts = out / 'logs' / 'restarts.json'
    assert not restarts.exists() or json.loads(restarts.read_text()) == []
    # and the batch logs hold /diagnostics, the plant's WARN among them
    logged = []
    for b in (1, 2):
        topics = read_batch_log(out / f'batch_{b:03d}.mcap')['topics']
        assert topics[TOPIC]['type'] == TYPE_NAME
        logged += [st for _, _, m in topics[TOPIC]['messages'] for st in m.status]
    assert {status_values(st)['node'] for st in logged} == {'plant', 'mpc', 'learner'}
    assert any(status_values(st)['node'] == 'plant' and level_of_status(st) == WARN
               for st in logged)
