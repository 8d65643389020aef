"""The launcher with real node processes and real signals: no node outlives it whatever
ends it, a dead node is restarted (or the campaign ends, with a clear message), and a
folder that holds a campaign is never silently reused.

Short batches (8 min = 40 samples, a fraction of a second each in lockstep) keep every
campaign here to a few seconds.
"""
from __future__ import annotations

import hashlib
import json
import math
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

import rclpy  # noqa: E402  (no skip: a suite without ROS must fail, not pass)
from rclpy.node import Node  # noqa: E402

from mlmpc_core.campaign import run_offline  # noqa: E402
from mlmpc_core.config import load_config  # noqa: E402
from support.faults import kill_alive, pid_alive  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
RUN_CAMPAIGN = str(ROOT / 'scripts' / 'run_campaign.py')
SHORT = ['plant.batch_minutes=8.0', 'output.figures=false']
K_SHORT = 40


class Launcher:
    """run_campaign.py as a child of this test; its output collected as it comes, every
    node PID it ever reported remembered, so `end` can end all of them by PID."""

    def __init__(self, out: Path, *args: str, batches: int = 50):
        self.out = out
        argv = [sys.executable, RUN_CAMPAIGN, '--out', str(out), '--set', f'batches={batches}']
        for o in SHORT:
            argv += ['--set', o]
        self.proc = subprocess.Popen(argv + list(args), stdout=subprocess.PIPE,
                                     stderr=subprocess.STDOUT, text=True)
        self.lines: list[str] = []
        self.node_pids: set[int] = set()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self):
        for line in self.proc.stdout:
            self.lines.append(line)

    @property
    def output(self) -> str:
        return ''.join(self.lines)

    def pids(self) -> dict:
        path = self.out / 'logs' / 'pids.json'
        pids = json.loads(path.read_text()) if path.exists() else {}
        self.node_pids.update(pids.values())
        return pids

    def wait_until(self, what: str, ok, timeout: float = 120.0, poll: float = 0.02):
        deadline = time.monotonic() + timeout
        while not ok():
            self.pids()
            assert self.proc.poll() is None, f'launcher ended before {what}:\n{self.output}'
            assert time.monotonic() < deadline, f'no {what} after {timeout} s:\n{self.output}'
            time.sleep(poll)

    def wait_for_log(self, batch: int):
        self.wait_until(f'batch_{batch:03d}.mcap',
                        lambda: (self.out / f'batch_{batch:03d}.mcap').exists())

    def wait(self, timeout: float = 60.0) -> int:
        code = self.proc.wait(timeout)
        self._reader.join(10)
        self.pids()
        return code

    def end(self):
        """Whatever happened: the launcher, then every node it reported, by PID."""
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(10)
        self.pids()
        kill_alive(self.node_pids)


def _alive_after(pids, seconds: float, since: float) -> list[int]:
    """PIDs still alive `seconds` after `since` (returns early once none is)."""
    while time.monotonic() < since + seconds:
        if not [p for p in pids if pid_alive(p)]:
            return []
        time.sleep(0.1)
    return [p for p in pids if pid_alive(p)]


def _assert_logs_readable(out: Path):
    from rosbags.highlevel import AnyReader
    paths = sorted(out.glob('batch_*.mcap'))
    assert paths
    for path in paths:
        with AnyReader([path]) as reader:
            n = sum(1 for conn, _, _ in reader.messages() if conn.topic == '/plant/measurement')
        assert n == K_SHORT + 1, path


def _no_traceback(run: Launcher):
    assert 'Traceback' not in run.output, run.output
    for log in (run.out / 'logs').glob('*.log'):
        assert 'Traceback' not in log.read_text(errors='replace'), log


def _snapshot(folder: Path) -> dict:
    return {str(p.relative_to(folder)):
            hashlib.sha256(p.read_bytes()).hexdigest() if p.is_file() else 'dir'
            for p in sorted(folder.rglob('*'))}


def _stop_with(out: Path, sig: int) -> tuple[Launcher, int, list[int]]:
    """A 50-batch campaign sent `sig` once its first batch is logged: (launcher, exit
    code, the node PIDs alive 10 s after the signal)."""
    run = Launcher(out)
    try:
        run.wait_for_log(1)
        pids = list(run.pids().values())
        assert len(pids) == 3
        sent = time.monotonic()
        run.proc.send_signal(sig)
        code = run.wait(30)
        return run, code, _alive_after(pids, 10.0, sent)
    finally:
        run.end()


@pytest.fixture(scope='module')
def stopped_by_sigterm(tmp_path_factory):
    out = tmp_path_factory.mktemp('sigterm')
    return _stop_with(out, signal.SIGTERM)


@pytest.mark.parametrize('sig', [signal.SIGHUP, signal.SIGTERM], ids=['SIGHUP', 'SIGTERM'])
def test_hangup_and_terminate_stop_every_node_cleanly(sig, stopped_by_sigterm, tmp_path):
    run, code, alive = stopped_by_sigterm if sig == signal.SIGTERM else _stop_with(tmp_path, sig)
    assert alive == []
    assert code == 128 + sig, run.output
    assert f'interrupted: {signal.Signals(sig).name}' in run.output
    _no_traceback(run)
    _assert_logs_readable(run.out)


def test_sigkill_of_the_launcher_leaves_no_node(tmp_path):
    """Nothing runs in the launcher after SIGKILL: the nodes' parent-death signal ends them,
    and as that is SIGTERM they still close their logs."""
    run, code, alive = _stop_with(tmp_path, signal.SIGKILL)
    assert code == -signal.SIGKILL
    assert alive == []
    _no_traceback(run)
    _assert_logs_readable(run.out)


def test_rerun_on_the_folder_is_refused_and_changes_nothing(stopped_by_sigterm):
    run, _, _ = stopped_by_sigterm
    before = _snapshot(run.out)
    assert 'campaign.json' in before and 'campaign.key' in before and 'logs/mpc.log' in before
    argv = [sys.executable, RUN_CAMPAIGN, '--out', str(run.out), '--set', 'batches=50']
    argv += [a for o in SHORT for a in ('--set', o)]
    again = subprocess.run(argv, capture_output=True, text=True, timeout=120)
    assert again.returncode == 2, again.stdout + again.stderr
    assert '--resume' in again.stderr and '--force' in again.stderr
    assert _snapshot(run.out) == before
    other = subprocess.run(argv + ['--resume', '--set', 'mpc.horizon=25'], capture_output=True,
                           text=True, timeout=120)
    assert other.returncode == 2, other.stdout + other.stderr
    assert 'mpc.horizon: 30 (folder) vs 25 (given)' in other.stderr
    assert _snapshot(run.out) == before


def test_a_killed_node_is_restarted_and_the_campaign_completes(tmp_path):
    from mlmpc_interfaces.msg import BatchEvent
    from mlmpc_ros import names, qos
    from mlmpc_ros.auth import CampaignAuth
    rclpy.init()
    node = Node('restart_listener')
    events = []
    node.create_subscription(BatchEvent, names.SUPERVISOR_EVENT, events.append, qos.EVENT)
    run = Launcher(tmp_path, batches=4)
    try:
        run.wait_for_log(1)
        victim = run.pids()['mpc']
        os.kill(victim, signal.SIGKILL)
        run.wait_until('a new mpc', lambda: run.pids().get('mpc', victim) != victim)
        code = run.wait(120)
        deadline = time.monotonic() + 10
        while not events and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.05)
    finally:
        run.end()
        node.destroy_node()
        rclpy.shutdown()
    assert code == 0, run.output
    new = run.pids()['mpc']
    assert f"node 'mpc' (pid {victim}) exited with code -9: restarting in 0.5 s " \
           f"(restart 1 of 3)" in run.output
    assert [json.loads(Path(tmp_path, 'summary.json').read_text())['batches'][i]['batch']
            for i in range(4)] == [1, 2, 3, 4]
    records = json.loads((tmp_path / 'logs' / 'restarts.json').read_text())
    assert len(records) == 1
    rec = records[0]
    assert (rec['node'], rec['exit_code'], rec['pid_old'], rec['pid_new'], rec['restart']) == \
        ('mpc', -9, victim, new, 1)
    assert rec['batch'] >= 1 and 0.5 <= rec['restarted_at_wall'] - rec['died_at_wall'] < 5
    # the launcher's event, signed with the campaign key
    campaign = json.loads((tmp_path / 'campaign.json').read_text())
    auth = CampaignAuth.from_files(campaign['campaign_id'], str(tmp_path / 'campaign.key'))
    assert [e.event for e in events] == [BatchEvent.NODE_RESTARTED]
    assert auth.rejection(events[0]) == ''
    detail = json.loads(events[0].detail_json)
    assert detail == {k: rec[k] for k in detail} and set(detail) == {
        'node', 'exit_code', 'pid_old', 'pid_new', 'restart', 'died_at_wall',
        'restarted_at_wall'}
    assert '--- restart 1 at' in (tmp_path / 'logs' / 'mpc.log').read_text()
    assert _alive_after(run.node_pids, 10.0, time.monotonic()) == []


def test_a_node_past_its_restarts_ends_the_campaign(tmp_path):
    run = Launcher(tmp_path, '--max-restarts', '0')
    try:
        run.wait_for_log(1)
        pids = run.pids()
        os.kill(pids['learner'], signal.SIGKILL)
        code = run.wait(60)
    finally:
        run.end()
    assert code == 1, run.output
    assert f"node 'learner' (pid {pids['learner']}) exited with code -9: gave up after " \
           f"0 restarts" in run.output
    assert _alive_after(run.node_pids, 10.0, time.monotonic()) == []
    assert not (tmp_path / 'logs' / 'restarts.json').exists()


@pytest.fixture(scope='module')
def resumed(tmp_path_factory):
    """A 6-batch campaign stopped by SIGTERM after its first batch, then resumed:
    (folder, hashes of the files a resume must keep, resume launcher, its exit code)."""
    out = tmp_path_factory.mktemp('resume')
    batches = 6
    first = Launcher(out, batches=batches)
    try:
        first.wait_for_log(1)
        first.proc.send_signal(signal.SIGTERM)
        code = first.wait(30)
    finally:
        first.end()
    assert code == 128 + signal.SIGTERM, first.output
    n_done = len(list(out.glob('batch_[0-9][0-9][0-9].mcap')))
    assert 1 <= n_done < batches, 'the campaign ended before it could be stopped'
    kept = {p.name: hashlib.sha256(p.read_bytes()).hexdigest()
            for p in [*out.glob('batch_[0-9][0-9][0-9].mcap'), out / 'config.yaml',
                      out / 'campaign.json', out / 'campaign.key']}
    run = Launcher(out, '--resume', batches=batches)
    try:
        code = run.wait(120)
    finally:
        run.end()
    return out, kept, run, code


def test_resume_after_sigterm_completes_the_campaign(resumed):
    """All batches; the finished logs, the config and the campaign identity untouched."""
    out, kept, run, code = resumed
    assert code == 0, run.output
    assert 'resuming campaign' in run.output
    assert {name: hashlib.sha256((out / name).read_bytes()).hexdigest() for name in kept} == kept
    entries = json.loads((out / 'summary.json').read_text())['batches']
    assert [e['batch'] for e in entries] == list(range(1, 7))
    for name in ('plant', 'mpc', 'learner'):
        assert '--- resumed' in (out / 'logs' / f'{name}.log').read_text()
    assert _alive_after(run.node_pids, 10.0, time.monotonic()) == []


def test_resumed_campaign_has_the_numbers_of_an_uninterrupted_run(resumed, tmp_path):
    out, _, run, code = resumed
    assert code == 0, run.output
    entries = json.loads((out / 'summary.json').read_text())['batches']
    offline = run_offline(load_config(out / 'config.yaml'), tmp_path)
    assert len(offline) == len(entries)
    for a, b in zip(offline, entries):
        assert math.isclose(a['error_norm'], b['error_norm'], rel_tol=1e-9), (a, b)
