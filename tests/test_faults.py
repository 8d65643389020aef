"""Fault injection with real node processes and real signals.

Each test runs short lockstep campaigns (8 min = 40 samples per batch) through the real
launcher (mlmpc-campaign, node parameters by its --param), and hits one
node mid-batch: SIGKILL (with and without respawn, then --resume), SIGSTOP, or a foreign
process (tests/support/stray_peer.py) sending stray messages and calls; or every file write
fails past a size (a full disk). The numbers are compared with one undisturbed run of the
same seed, the record with what the plant did.

Node parameters of these runs (PARAMS): the plant holds its input after 1 s without one
(`input_timeout_s`, default 5 s), and starts a batch only once 3 readers are matched on
/plant/measurement: the MPC, the learner and this process's Watcher (4 with the stray
peer), so what the test listens to is wired before sample 0 (discovery can lag by seconds
on a busy machine).

The launcher itself (SIGHUP / SIGTERM / SIGKILL of it, re-runs, resume with another
config) is tests/test_launcher_signals.py and tests/test_launcher.py. Every process a test
starts is ended by its PID in a `finally`, also when the test fails.

One file over 400 lines: the tests of one subject, sharing its helpers and fixtures.
"""
from __future__ import annotations

import json
import math
import os
import re
import signal
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

import rclpy  # noqa: F401  (no skip: a suite without ROS must fail, not pass)

from mlmpc_core.campaign import run_offline
from mlmpc_core.config import load_config
from mlmpc_interfaces.msg import ControlInput, Measurement
from mlmpc_learner.bag import read_batch_log
from mlmpc_learner.log_tools import batch_from_log
from mlmpc_ros import names
from mlmpc_ros.auth import CampaignAuth

from support.faults import (K, RUN_CAMPAIGN, SHORT, STRAY_PEER, Campaign, Watcher,
                            campaign_id, finished_files, kill_node_at, pid_alive,
                            summary_entries)
from support.resimulate import assert_resimulated

B = 3  # batches of the fault runs; the hit batch is 2
B_STRAYS = 5  # the stray peer strikes around the first batch after it is wired
HIT_BATCH, HIT_SAMPLE = 2, 10  # what this process hears may lag the plant on a busy machine
PARAMS = {'plant': {'input_timeout_s': 1.0, 'min_measurement_subscribers': 3}}
# The runs a fault hits mid-batch have batches of 200 samples: the fault is timed by the
# measurements this process hears, which lag the plant by several samples, and a lockstep
# batch of 40 samples took under 40 ms on the fastest computer this ran on.
K_HIT = 200
HIT_SETS = ('plant.batch_minutes=40.0',)


@pytest.fixture(scope='module')
def watcher():
    w = Watcher()
    yield w
    w.close()


@pytest.fixture(scope='module')
def baseline(tmp_path_factory, watcher):
    """The undisturbed run: B_STRAYS batches, same seed, same node parameters."""
    out = tmp_path_factory.mktemp('baseline') / 'run'
    _run_to_end(Campaign(out, batches=B_STRAYS, params=PARAMS))
    entries = summary_entries(out)
    assert [e['batch'] for e in entries] == list(range(1, B_STRAYS + 1))
    for e in entries:  # nothing happened, and the record says so
        assert (e['attempt'], e['faults'], e['degraded'], e['dropped'], e['missed_samples']) \
            == (1, [], False, {}, 0), e
    return {e['batch']: e['error_norm'] for e in entries}


@pytest.fixture(scope='module')
def hit_baseline(tmp_path_factory):
    """The undisturbed numbers of the fault runs' length (HIT_SETS), B batches: the offline
    loop's, which an undisturbed lockstep graph run equals to 1e-9
    (tests/test_ros_graph.py)."""
    cfg = load_config(None, [f'batches={B}', *SHORT, *HIT_SETS])
    return {e['batch']: e['error_norm']
            for e in run_offline(cfg, tmp_path_factory.mktemp('hit_baseline'))}


def _same_error_norms(entries, baseline, batches):
    for e in entries:
        if e['batch'] in batches:
            assert math.isclose(e['error_norm'], baseline[e['batch']], rel_tol=1e-9,
                                abs_tol=0.0), (e['batch'], e['error_norm'], baseline[e['batch']])


def _measurements(path: Path) -> list:
    log = read_batch_log(path)
    return [m for _, _, m in log['topics'][names.MEASUREMENT]['messages']]


def _signed_messages(path: Path, topic: str, cls) -> list:
    """The messages of `topic` in a log, as rclpy messages from their recorded CDR bytes
    (so their MACs can be checked)."""
    from mcap.reader import make_reader
    from rclpy.serialization import deserialize_message
    with open(path, 'rb') as fh:
        return [deserialize_message(message.data, cls) for _, _, message in
                make_reader(fh).iter_messages(topics=[topic])]


def _assert_complete_logs(out: Path, batches: int, k: int = K) -> None:
    """Every batch_NNN.mcap holds one measurement per sample 0..k of the run its summary
    entry names, each signed with the campaign key, and no batch log is left unfinished."""
    cid = campaign_id(out)
    auth = CampaignAuth.from_files(cid, str(out / 'campaign.key'))
    entries = {e['batch']: e for e in summary_entries(out)}
    for b in range(1, batches + 1):
        meas = _signed_messages(out / f'batch_{b:03d}.mcap', names.MEASUREMENT, Measurement)
        assert [m.sample for m in meas] == list(range(k + 1)), b
        assert {(m.batch, m.attempt) for m in meas} == {(b, entries[b]['attempt'])}, b
        assert [auth.rejection(m) for m in meas] == [''] * (k + 1), b
    assert not list(out.glob('batch_[0-9][0-9][0-9].mcap.tmp')), sorted(
        p.name for p in out.iterdir())


def _faults(entry, kind) -> list[dict]:
    return [f for f in entry['faults'] if f['kind'] == kind]


def _run_to_end(run: Campaign, wait_s: float = 120) -> None:
    """Waits for a campaign that must complete (exit 0), its launcher ended either way."""
    try:
        code = run.wait(wait_s)
    finally:
        run.end()
    assert code == 0, run.output


def _killed_run(watcher, out, node: str, wait_s: float, *options):
    """A campaign into `out` whose `node` is SIGKILLed at HIT_BATCH, HIT_SAMPLE: (the run,
    the killed PID, the sample heard as it died, the launcher's exit code)."""
    run = Campaign(out, *options, batches=B, params=PARAMS, sets=HIT_SETS)
    try:
        pid, heard, _ = kill_node_at(watcher, run, node, HIT_BATCH, HIT_SAMPLE)
        code = run.wait(wait_s)
    finally:
        run.end()
    return run, pid, heard, code


def _no_node_left(run: Campaign) -> None:
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline and any(pid_alive(p) for p in run.node_pids):
        time.sleep(0.1)
    assert not [p for p in run.node_pids if pid_alive(p)]


# --- 1. SIGKILL of each node mid-batch, with respawn ----------------------------------------

@pytest.mark.parametrize('node', ['mpc', 'plant', 'learner'])
def test_sigkill_mid_batch_is_survived_with_respawn(node, watcher, hit_baseline, tmp_path):
    """The campaign completes (rc 0, every batch with a complete log); the hit batch's entry
    records the restart and is marked degraded; the batches before and after are clean.

    MPC: the plant held its input until the new MPC joined, and the batch went on
    (attempt 1). Plant or learner: attempt 1 is set aside as an incomplete log and the
    batch runs again from the same model and memory, so every error_norm is the
    undisturbed run's."""
    out = tmp_path / 'run'
    run, pid, heard, code = _killed_run(watcher, out, node, 120)
    assert code == 0, run.output
    assert f"node '{node}' (pid {pid}) exited with code -9: restarting in 0.5 s" in run.output
    _no_node_left(run)
    _assert_complete_logs(out, B, K_HIT)
    first, hit, last = summary_entries(out)
    for clean in (first, last):
        assert (clean['attempt'], clean['faults'], clean['degraded']) == (1, [], False), clean
    restarts = _faults(hit, 'node_restart')
    assert len(restarts) == 1, (hit, (out / 'logs' / 'learner.log').read_text()[-3000:])
    restart = restarts[0]
    assert (restart['node'], restart['exit_code'], restart['pid_old'], restart['restart']) \
        == (node, -9, pid, 1)
    # the MPC's batch ran on through the restart; a dead plant or learner cut the attempt,
    # and the batch's entry is its re-run, which ran whole
    assert hit['degraded'] is (node == 'mpc')
    if node == 'mpc':
        assert hit['attempt'] == 1
        [held] = _faults(hit, 'held_samples')
        [joined] = _faults(hit, 'mpc_joined')
        # held from where the MPC died until the new one joined, and only then
        assert held['samples'] == list(range(held['samples'][0], joined['sample']))
        assert heard.sample <= held['samples'][0] < K_HIT  # the MPC answered all before
        assert hit['missed_samples'] == held['count'] == len(held['samples']) >= 1
        meas = _measurements(out / 'batch_002.mcap')
        status = {m.sample - 1: m.input_status for m in meas[1:]}
        assert {k for k, s in status.items() if s == Measurement.INPUT_HELD} == \
            set(held['samples'])
        assert {k for k, s in status.items() if s != Measurement.INPUT_HELD} == \
            set(range(K_HIT)) - set(held['samples'])
        # a proposal the plant applied can die in flight to the learner with the MPC: it
        # is named, and it can only be one of the last before the kill
        log = read_batch_log(out / 'batch_002.mcap')
        logged = {m.sample for _, _, m in log['topics'][names.CONTROL_INPUT]['messages']}
        unrecorded = [k for f in _faults(hit, 'unrecorded_proposals') for k in f['samples']]
        assert set(range(K_HIT)) - set(held['samples']) - logged == set(unrecorded)
        first_held = held['samples'][0]
        assert unrecorded == list(range(first_held - len(unrecorded), first_held)), unrecorded
        _same_error_norms([first], hit_baseline, {1})
        assert hit['error_norm'] != hit_baseline[2]  # it ran on held inputs: a different batch
    else:
        assert hit['attempt'] == 2
        [aborted] = _faults(hit, 'aborted_attempt')
        assert aborted['attempt'] == 1
        if node == 'plant':  # the learner closed the cut run's log itself: nothing lost
            assert aborted['log'] == 'batch_002.attempt1.incomplete.mcap'
        else:  # salvaged by the new learner; a file without one whole chunk keeps its bytes
            assert aborted['log'] in ('batch_002.attempt1.incomplete.mcap',
                                      'batch_002.attempt1.incomplete.mcap.tmp')
        assert (out / aborted['log']).is_file()
        if not aborted['log'].endswith('.tmp'):
            cut = _measurements(out / aborted['log'])
            assert [m.sample for m in cut] == list(range(len(cut))) and len(cut) <= K_HIT
            assert {(m.batch, m.attempt) for m in cut} <= {(2, 1)}
            if node == 'plant':  # recorded up to the kill: every sample before the one
                # heard as it was killed (that one can die in flight to the learner with
                # its writer, before the reliable retransmission)
                assert len(cut) >= heard.sample
        _same_error_norms(summary_entries(out), hit_baseline, set(range(1, B + 1)))


# --- 1b / 4. SIGKILL without respawn, then --resume -------------------------------------------

@pytest.mark.parametrize('node', ['mpc', 'plant', 'learner'])
def test_sigkill_without_respawn_fails_and_resume_completes(node, watcher, hit_baseline,
                                                            tmp_path):
    """--no-respawn: the campaign fails (rc 1, every node ended). `--resume` on the same
    folder completes it: the finished batch's files keep their bytes and its entry, the cut
    batch runs again as attempt 2, and every error_norm is the uninterrupted run's."""
    out = tmp_path / 'run'
    run, pid, _, code = _killed_run(watcher, out, node, 60, '--no-respawn')
    assert code == 1, run.output
    assert f"node '{node}' (pid {pid}) exited with code -9" in run.output
    assert 'campaign failed' in run.output
    _no_node_left(run)
    kept = finished_files(out)
    assert sorted(kept) == ['batch_001.mcap', 'trajectories/batch_001.npz']
    [entry1] = summary_entries(out)
    resume = Campaign(out, '--resume', batches=None)  # the folder's own config
    try:
        code = resume.wait(120)
    finally:
        resume.end()
    assert code == 0, resume.output
    assert 'resuming campaign' in resume.output and 'after batch 1' in resume.output
    _no_node_left(resume)
    after = finished_files(out)
    assert {name: after[name] for name in kept} == kept  # same bytes
    entries = summary_entries(out)
    assert entries[0] == entry1
    assert [(e['batch'], e['attempt']) for e in entries] == [(1, 1), (2, 2), (3, 1)]
    [aborted] = _faults(entries[1], 'aborted_attempt')
    assert aborted['log'] == 'batch_002.attempt1.incomplete.mcap'
    assert (out / aborted['log']).is_file()
    _assert_complete_logs(out, B, K_HIT)
    _same_error_norms(entries, hit_baseline, set(range(1, B + 1)))


# --- 2. A stopped MPC: the record holds what the plant applied ---------------------------------

def test_stopped_mpc_record_holds_the_applied_inputs(watcher, hit_baseline, tmp_path):
    """SIGSTOP of the MPC for 3 s at batch 2, sample ~10 (plant input_timeout_s 1 s): the
    plant holds its input; the log's u_applied, the trajectories' u and the learner's
    BatchData are what it applied, sample by sample (the plant, simulated again with them,
    gives every logged measurement bit for bit); the held samples are marked; the MPC's
    late answers are in the log as proposals, unlike what was applied."""
    out = tmp_path / 'run'
    run = Campaign(out, batches=B, params=PARAMS, sets=HIT_SETS)
    pid = None
    try:
        pid, heard, _ = kill_node_at(watcher, run, 'mpc', HIT_BATCH, HIT_SAMPLE,
                                     sig=signal.SIGSTOP)
        time.sleep(3.0)
        os.kill(pid, signal.SIGCONT)
        pid = None
        code = run.wait(120)
    finally:
        if pid is not None:
            os.kill(pid, signal.SIGCONT)
        run.end()
    assert code == 0, run.output
    assert 'restarting' not in run.output  # stopped, not dead
    cfg = load_config(out / 'config.yaml')
    entries = summary_entries(out)
    hit = entries[1]
    [held] = _faults(hit, 'held_samples')
    held_k = held['samples']
    assert len(held_k) >= 2 and held_k == list(range(held_k[0], held_k[-1] + 1))
    assert heard.sample <= held_k[0] < K_HIT
    assert hit['missed_samples'] == len(held_k) and hit['rejected_inputs'] == 0
    assert hit['degraded'] is True and hit['attempt'] == 1
    assert not _faults(hit, 'node_restart') and not _faults(hit, 'mpc_joined')
    [late] = _faults(hit, 'late_inputs')
    assert late['samples'] == held_k  # the MPC answered each, after the plant moved on

    log = read_batch_log(out / 'batch_002.mcap')
    meas = sorted((m for _, _, m in log['topics'][names.MEASUREMENT]['messages']),
                  key=lambda m: m.sample)
    assert [m.sample for m in meas] == list(range(K_HIT + 1))
    applied = np.array([m.u_applied[0] for m in meas[1:]])
    status = [m.input_status for m in meas[1:]]  # of the interval k = 0..K_HIT-1
    assert [k for k, s in enumerate(status) if s == Measurement.INPUT_HELD] == held_k
    assert all(s == Measurement.INPUT_FRESH for k, s in enumerate(status) if k not in held_k)
    for k in held_k:  # safe_input 'hold': the input of the interval before
        assert applied[k] == applied[held_k[0] - 1]
    # the plant's own numbers: simulated again with the logged inputs, bit for bit
    assert_resimulated(cfg, 2, meas, applied[:K_HIT])
    # what the learner learned from, and the trajectories file
    data, results, _ = batch_from_log(log, cfg, 2)
    assert np.array_equal(data.u[:, 0], applied)
    npz = np.load(out / 'trajectories' / 'batch_002.npz')
    assert np.array_equal(npz['u'][:, 0], applied)
    assert [k for k, r in enumerate(results) if r.status == 'held'] == held_k
    # the MPC's proposals stay in the log: fresh ones are what was applied, late ones not
    proposals = {int(p.sample): p for _, _, p in
                 log['topics'][names.CONTROL_INPUT]['messages']}
    assert set(proposals) == set(range(K_HIT))  # it answered every sample, some too late
    for k in range(K_HIT):
        if k in held_k:
            assert proposals[k].u[0] != applied[k], k
        else:
            assert proposals[k].u[0] == applied[k], k
    _same_error_norms(entries[:1], hit_baseline, {1})


# --- 3. Stray messages and calls from a foreign node --------------------------------------------

def _meas(cls):
    return [('mpc', f'measurement: {cls}'), ('learner', f'{names.MEASUREMENT}: {cls}')]


def _input(plant_cls, learner_cls=None):
    return [('plant', f'control_input: {plant_cls}'),
            ('learner', f'{names.CONTROL_INPUT}: {learner_cls or plant_cls}')]


def _start(cls):
    return [('plant', f'start_batch: {cls}')]


def _update(cls):
    return [('mpc', f'update_model: {cls}')]


def expected_drops(cid: str, past: int) -> dict:
    """stray name (stray_peer.py) -> the (node, count key) it must be counted under.
    Burst batch = past + 1. A class is the reason up to its first ':'."""
    other, bare = f"campaign 'intruder', not '{cid}'", f"campaign '', not '{cid}'"
    run, nxt = past + 1, past + 2
    replayed_model = f'expected batch {nxt} or a new attempt of batch {run}'
    return {
        # between batch `past` and the next
        'gap: unsigned start of the next batch (early)': _start('unsigned'),
        'gap: unsigned start of batch 99': _start('unsigned'),
        'gap: start of the next batch, wrong key': _start('bad signature'),
        'gap: start of the next batch, another campaign': _start(other),
        'gap: unsigned (next batch, sample 0)': _meas('unsigned'),
        'gap: unsigned input for (next batch, sample 0)': _input('unsigned'),
        'gap: unsigned model for the next batch': _update('unsigned'),
        # mid-batch: forged measurements ...
        'unsigned: NaN y at the next sample': _meas('unsigned'),
        'unsigned: empty y at the next sample': _meas('unsigned'),
        'unsigned: 3-value y at the next sample': _meas('unsigned'),
        'unsigned: sample K': _meas('unsigned'),
        'unsigned: sample K + 5': _meas('unsigned'),
        'unsigned: (next batch, sample 0)': _meas('unsigned'),
        'unsigned: well-formed next sample': _meas('unsigned'),
        'no campaign id, unsigned': _meas(bare),
        'wrong key: (next batch, sample 0)': _meas('bad signature'),
        'wrong key: sample K': _meas('bad signature'),
        'wrong key: NaN y at the next sample': _meas('bad signature'),
        'another campaign: the next sample': _meas(other),
        'tampered replay of the sample just heard': _meas('bad signature'),
        # ... authentic ones played back
        'replay: the sample just heard (duplicate)': _meas('duplicate or past sample'),
        'replay: past batch, sample 0': _meas('from the past'),
        'replay: past batch, sample 5': _meas('from the past'),
        'replay: past batch, the next sample index': _meas('from the past'),
        'replay: past batch, sample K': _meas('from the past'),
        # inputs
        'unsigned: input for the next sample': _input('unsigned'),
        'unsigned: NaN input': _input('unsigned'),
        'unsigned: 2-value input': _input('unsigned'),
        'unsigned: input for sample K + 3': _input('unsigned'),
        'wrong key: input for the next sample': _input('bad signature'),
        'another campaign: input for the next sample': _input(other),
        'tampered replay of the latest input': _input('bad signature'),
        'replay: past batch, input for sample 5': _input('not the running batch'),
        'replay: the latest input (duplicate)': _input('duplicate', 'duplicate sample'),
        # commands
        'unsigned: start of the next batch (early)': _start('unsigned'),
        'unsigned: start of batch 99': _start('unsigned'),
        'unsigned: model for the next batch': _update('unsigned'),
        'wrong key: model for the next batch': _update('bad signature'),
        'unsigned: malformed model (NaN, wrong length)': _update('unsigned'),
        "replay: the past batch's model":
            _update(f'model is for batch {past} attempt 1, {replayed_model}'),
        "replay: the running batch's model":
            _update(f'model is for batch {run} attempt 1, {replayed_model}'),
    }


def test_stray_messages_change_nothing_and_are_all_counted(watcher, baseline, tmp_path):
    """A foreign process (no key) sends forged and replayed Measurement, ControlInput,
    StartBatch and UpdateModel between two batches and mid-batch. Every error_norm is the
    undisturbed run's to 1e-9, nothing is marked degraded, every call is refused with its
    reason, the logs hold only the campaign's own (signed) samples, and every stray is
    counted, exactly, by each node that got it.

    The plant runs on the wall clock, 80 ms a sample (rate factor 150), so the peer's
    mid-batch strike lands inside the batch however busy the machine is: in lockstep a
    40-sample batch lasts about 0.1 s, less than a loaded machine may take to deliver
    sample 5 to the peer. With every input in time the plant applies what it applies in
    lockstep, so the numbers must be the lockstep baseline's."""
    out = tmp_path / 'run'
    report = tmp_path / 'strays.json'
    # 4 readers on the measurement topic: MPC, learner, the watcher and the peer
    params = {'plant': dict(PARAMS['plant'], min_measurement_subscribers=4)}
    peer_log = open(tmp_path / 'stray_peer.log', 'wb')
    peer = subprocess.Popen([sys.executable, str(STRAY_PEER), '--out', str(out),
                             '--report', str(report), '--samples', str(K)],
                            stdout=peer_log, stderr=subprocess.STDOUT)
    run = None
    try:
        run = Campaign(out, '--timing', 'realtime', '--rate-factor', '150',
                       batches=B_STRAYS, params=params)
        code = run.wait(150)
        peer.send_signal(signal.SIGTERM)
        peer_code = peer.wait(20)
    finally:
        if run is not None:
            run.end()
        if peer.poll() is None:
            peer.kill()
            peer.wait(10)
        peer_log.close()
    peer_output = (tmp_path / 'stray_peer.log').read_text(errors='replace')
    assert code == 0, run.output
    doc = json.loads(report.read_text())
    assert peer_code == 0 and not doc['error'], (doc['error'], peer_output)
    cid, past = campaign_id(out), doc['past']
    assert doc['burst'] == past + 1 <= B_STRAYS
    # the mid-batch strike went out while that batch ran (what some strays are counted as
    # depends on it): before the learner received its last sample
    last_ns = max(t for t, _, m in read_batch_log(out / f'batch_{past + 1:03d}.mcap')
                  ['topics'][names.MEASUREMENT]['messages'])
    assert doc['struck_wall']['mid'] < last_ns / 1e9, \
        'the machine is too busy: the peer heard its trigger only after the batch had ended'
    expected = expected_drops(cid, past)
    sent = {s['name']: s for s in doc['sent']}
    assert len(sent) == len(doc['sent']) and set(sent) == set(expected)
    for s in doc['sent']:  # every call answered, and refused with the reason counted
        if s['kind'] in ('start_batch', 'update_model'):
            assert s['answer'] is not None and not s['answer']['accepted'], s
            [(_, key)] = expected[s['name']]
            assert key.split(': ', 1)[1] == s['answer']['reason'].split(':')[0], s

    entries = summary_entries(out)
    assert [(e['batch'], e['attempt']) for e in entries] == \
        [(b, 1) for b in range(1, B_STRAYS + 1)]
    _same_error_norms(entries, baseline, set(range(1, B_STRAYS + 1)))
    counted = {'plant': Counter(), 'mpc': Counter(), 'learner': Counter()}
    for e in entries:
        assert e['degraded'] is False, e
        assert {f['kind'] for f in e['faults']} <= {'dropped_messages'}, e['faults']
        for f in e['faults']:
            assert f['total'] == sum(sum(c.values()) for c in f['by_node'].values())
            for node, counts in f['by_node'].items():
                counted[node].update(counts)
        assert Counter(e['dropped']) == sum((Counter(f['by_node'].get(n, {}))
                                             for f in e['faults'] for n in counted), Counter())
    want = {'plant': Counter(), 'mpc': Counter(), 'learner': Counter()}
    for targets in expected.values():
        for node, key in targets:
            want[node][key] += 1
    assert counted == want
    assert (len(expected), sum(sum(c.values()) for c in want.values())) == (41, 70)

    # the logs: only the campaign's own samples, each signed with its key
    _assert_complete_logs(out, B_STRAYS)
    auth = CampaignAuth.from_files(cid, str(out / 'campaign.key'))
    for b in range(1, B_STRAYS + 1):
        inputs = _signed_messages(out / f'batch_{b:03d}.mcap', names.CONTROL_INPUT,
                                  ControlInput)
        assert sorted(m.sample for m in inputs) == list(range(K)), b
        assert [auth.rejection(m) for m in inputs] == [''] * K, b


# --- What was right before and stays right: a full disk, an unwritable folder -----------------

FILE_LIMIT = 20_000  # bytes: below one batch log (~35 kB), above everything else it writes


def _file_size_limit():
    """In the launcher's process, inherited by its nodes: no file grows past FILE_LIMIT; a
    write beyond fails with EFBIG ('File too large'), as on a full disk."""
    import resource
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    resource.setrlimit(resource.RLIMIT_FSIZE, (FILE_LIMIT, FILE_LIMIT))


def test_full_disk_fails_clearly_and_the_folder_resumes_once_there_is_room(baseline, tmp_path):
    """Every batch log write fails (file size limit): the learner cannot finish batch 1, is
    restarted up to its limit, and the campaign fails naming the cause; every cut attempt
    is kept as a file of its own, no batch log is under a final name. With room again,
    --resume completes the campaign with the undisturbed numbers."""
    from mlmpc_learner.recovery import attempts_recorded
    out = tmp_path / 'run'
    run = Campaign(out, batches=B, preexec_fn=_file_size_limit)
    try:
        code = run.wait(120)
    finally:
        run.end()
    learner_log = (out / 'logs' / 'learner.log').read_text(errors='replace')
    assert code == 1, run.output
    assert "campaign failed: node 'learner'" in run.output and 'gave up after 3 restarts' \
        in run.output, run.output
    assert 'cannot finish batch log ([Errno 27] File too large)' in learner_log
    assert 'out of sequence' not in run.output + learner_log
    _no_node_left(run)
    assert not list(out.glob('batch_[0-9][0-9][0-9].mcap')) and not (out / 'summary.json').exists()
    notes = re.findall(r'set aside as (\S+)', learner_log)
    attempts = [p.name for p in attempts_recorded(out, 1)]
    assert len(notes) == len(set(notes)) == len(attempts) == 3, (notes, attempts)
    assert set(notes) == set(attempts)

    _run_to_end(Campaign(out, '--resume', batches=None))
    entries = summary_entries(out)
    assert [(e['batch'], e['attempt']) for e in entries] == [(1, 5), (2, 1), (3, 1)]
    assert [f['log'] for f in _faults(entries[0], 'aborted_attempt')][:3] == attempts
    assert all((out / name).is_file() for name in attempts)
    _assert_complete_logs(out, B)
    _same_error_norms(entries, baseline, set(range(1, B + 1)))


def test_unwritable_folder_is_refused_with_a_clear_message(tmp_path):
    """--out where nothing can be created: refused before any node starts (rc 2), with a
    message that names the folder, and no traceback."""
    if os.geteuid() == 0:  # root writes through file modes: a kernel folder refuses it
        target = Path('/sys/kernel/mlmpc_faults_test')
    else:
        parent = tmp_path / 'read_only'
        parent.mkdir(mode=0o555)
        target = parent / 'run'
    proc = subprocess.run([sys.executable, str(RUN_CAMPAIGN), '--out', str(target),
                           '--set', f'batches={B}', '--set', 'plant.batch_minutes=8.0'],
                          capture_output=True, text=True, timeout=120)
    assert not target.exists()
    assert 'Traceback' not in proc.stderr, proc.stderr
    assert proc.returncode == 2 and str(target) in proc.stderr, proc.stderr
