"""ISA-88 phase commands on the real graph (lockstep, 40-sample batches, 2 batches): an
operator's HOLD for 10 s then RESTART, a STOP and an ABORT mid-batch, each sent through
/plant/command signed with the campaign key, as mlmpc-command sends them."""
from __future__ import annotations

import json
import subprocess
import sys
import time
from types import SimpleNamespace

import numpy as np
import pytest
import rclpy  # noqa: F401  (no skip: a suite without ROS must fail, not pass)

from mlmpc_core.answers import AnswerStatus
from mlmpc_core.config import load_config
from mlmpc_interfaces.msg import Measurement
from mlmpc_learner.bag import read_batch_log
from mlmpc_learner.log_tools import batch_from_log
from mlmpc_ros import names
from mlmpc_ros.auth import CampaignAuth
from mlmpc_ros.plant_command import PlantCommander
from support.faults import Campaign, Watcher, campaign_id, summary_entries
from support.resimulate import assert_resimulated

B = 2
PARAMS = {'plant': {'input_timeout_s': 1.0, 'min_measurement_subscribers': 3,
                    'held_sample_s': 0.5}}
HIT_SAMPLE = 10
# Batches of 200 samples: a command is timed by the measurements this process hears, which
# lag the plant by several samples, and a lockstep batch of 40 samples took under 40 ms on
# the fastest computer this ran on (a HOLD meant for sample 10 came at sample 20).
K = 200
SETS = ('plant.batch_minutes=40.0',)


@pytest.fixture(scope='module')
def watcher():
    w = Watcher('phase_watcher')
    yield w
    w.close()


def _send(watcher, commander, command: str, timeout: float = 10.0):
    def wait(future):
        deadline = time.monotonic() + timeout
        while not future.done() and time.monotonic() < deadline:
            time.sleep(0.01)
        return future.result() if future.done() else None
    deadline = time.monotonic() + timeout
    while not commander.ready() and time.monotonic() < deadline:
        time.sleep(0.05)
    res = commander.send(command, 'tester', wait)
    assert res is not None, f'no answer to {command}'
    return res


def _cli(out, command: str):
    """The command as an operator sends it from a shell: mlmpc-command."""
    done = subprocess.run([sys.executable, '-m', 'mlmpc_cli.command', '--out', str(out),
                           '--who', 'tester', command], capture_output=True, text=True,
                          timeout=60)
    assert done.stdout, done.stderr
    doc = json.loads(done.stdout)
    assert done.returncode == (0 if doc['status'] == 'ACCEPTED' else 1), done.stderr
    return SimpleNamespace(**{**doc, 'status': AnswerStatus[doc['status']]})


def _commanded_run(watcher, out, commands):
    """A campaign into `out`; at batch 1 sample HIT_SAMPLE, each (command, seconds to wait
    after it[, 'cli': through mlmpc-command]) in turn. Returns the run and the answers."""
    run = Campaign(out, batches=B, params=PARAMS, sets=SETS)
    answers = []
    try:
        cid = campaign_id(out)
        commander = PlantCommander(watcher.node, CampaignAuth.from_files(
            cid, str(out / 'campaign.key')))
        watcher.at(cid, 1, HIT_SAMPLE, campaign=run)
        for command, pause, *how in commands:
            answers.append(_cli(out, command) if how == ['cli']
                           else _send(watcher, commander, command))
            time.sleep(pause)
        code = run.wait(180)
    finally:
        run.end()
    assert code == 0, run.output
    return run, answers


def _entry_faults(entry, kind):
    return [f for f in entry['faults'] if f['kind'] == kind]


def test_hold_then_restart_completes_and_marks_the_held_samples(watcher, tmp_path):
    out = tmp_path / 'run'
    _, answers = _commanded_run(watcher, out, [('HOLD', 10.0), ('RESTART', 0.0)])
    assert [(a.status, a.state_before, a.state) for a in answers] == [
        (0, 'RUNNING', 'HELD'), (0, 'HELD', 'RESTARTING')], [a.reason for a in answers]
    entries = summary_entries(out)
    assert [(e['batch'], e['attempt']) for e in entries] == [(1, 1), (2, 1)]
    hit = entries[0]
    [held] = _entry_faults(hit, 'operator_hold')
    held_k = held['samples']
    # 10 s at 0.5 s a held sample, contiguous, from the hold on
    assert 15 <= len(held_k) <= 22 and held_k == list(range(held_k[0], held_k[-1] + 1))
    assert hit['fallback_count'] == 0 and hit['missed_samples'] == 0
    assert hit['degraded'] is True  # learned from, marked (docs/LEARNING.md)
    assert not _entry_faults(hit, 'held_samples') and not _entry_faults(hit, 'late_inputs')
    changes = [(c['before'], c['after'], c['command'], c['who']) for c in hit['phase_changes']]
    assert changes == [
        ('IDLE', 'RUNNING', 'START', 'learner'), ('RUNNING', 'HOLDING', 'HOLD', 'tester'),
        ('HOLDING', 'HELD', None, 'plant'), ('HELD', 'RESTARTING', 'RESTART', 'tester'),
        ('RESTARTING', 'RUNNING', None, 'plant'), ('RUNNING', 'COMPLETING', None, 'plant'),
        ('COMPLETING', 'COMPLETE', None, 'plant')]
    assert hit['phase_changes'][1]['sample'] == held_k[0]
    assert entries[1]['degraded'] is False
    # the summary has every change of an ordinary run too
    assert [(c['after'], c['who']) for c in entries[1]['phase_changes']][-3:] == [
        ('RUNNING', 'learner'), ('COMPLETING', 'plant'), ('COMPLETE', 'plant')]

    cfg = load_config(out / 'config.yaml')
    log = read_batch_log(out / 'batch_001.mcap')
    meas = sorted((m for _, _, m in log['topics'][names.MEASUREMENT]['messages']),
                  key=lambda m: m.sample)
    status = [m.input_status for m in meas[1:]]
    assert [k for k, s in enumerate(status) if s == Measurement.INPUT_OPERATOR_HOLD] == held_k
    # each measurement carries the state of the interval from it: the hold came while the
    # plant waited at held_k[0] (published RUNNING); the restart ends the interval it
    # comes in, and the MPC rejoins at the sample after
    assert [meas[k].phase for k in held_k[1:]] == ['HELD'] * (len(held_k) - 1)
    assert meas[held_k[-1] + 1].phase == 'RUNNING'
    # the plant simulated again with the logged inputs gives every logged measurement
    applied = np.array([m.u_applied[0] for m in meas[1:]])
    assert_resimulated(cfg, 1, meas, applied[:K])
    _, results, _ = batch_from_log(log, cfg, 1)
    assert [k for k, r in enumerate(results) if r.status == 'operator_hold'] == held_k
    assert not any(r.fallback for r in results)


@pytest.mark.parametrize('command', ['STOP', 'ABORT'])
def test_stop_and_abort_keep_the_record_and_never_learn_from_it(watcher, tmp_path, command):
    """ABORT through the service while RUNNING; STOP with mlmpc-command while HELD (a
    lockstep batch is over before a new process has found the plant)."""
    out = tmp_path / 'run'
    if command == 'STOP':
        _, answers = _commanded_run(watcher, out, [('HOLD', 0.0), ('STOP', 0.0, 'cli')])
        assert answers[0].state == 'HELD'
    else:
        _, answers = _commanded_run(watcher, out, [('ABORT', 0.0)])
    end = 'STOPPED' if command == 'STOP' else 'ABORTED'
    before = 'HELD' if command == 'STOP' else 'RUNNING'
    assert (answers[-1].status, answers[-1].state_before, answers[-1].state) == (
        0, before, end), answers[-1].reason
    entries = summary_entries(out)
    # the cut attempt is set aside, the batch ran again and is the one learned from
    assert [(e['batch'], e['attempt']) for e in entries] == [(1, 2), (2, 1)]
    kind = 'stopped_attempt' if command == 'STOP' else 'aborted_attempt'
    [cut] = _entry_faults(entries[0], kind)
    assert cut['attempt'] == 1 and cut['reason'].startswith(
        f'{"stopped" if command == "STOP" else "aborted"} by tester')
    kept = out / cut['log']
    assert kept.is_file()
    meas = [m for _, _, m in read_batch_log(kept)['topics'][names.MEASUREMENT]['messages']]
    assert 0 < len(meas) < K + 1  # truncated, kept
    # never learned from: batch 2 ran on the model learned from batch 1 attempt 2
    assert entries[0]['degraded'] is False


def test_a_fleets_units_are_commanded_one_by_one():
    assert names.in_unit(names.PLANT_COMMAND, 'unit_01') == '/unit_01/plant/command'
    assert names.in_unit(names.PLANT_COMMAND, '') == '/plant/command'
