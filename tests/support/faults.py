"""Campaigns as real processes, for the fault tests and mlmpc-benchmark-restart.

- `Campaign`: mlmpc-campaign (node parameters through its `--param`) as a child
  process, its output in a file; `end()` ends it and then every node it started, each by
  its PID (`<out>/logs/pids.json`), also when a test failed half-way.
- `Watcher`: an rclpy node in this process, on its own context and executor thread, that
  notes every /plant/measurement (arrival time, campaign, batch, attempt, sample, input
  status), so a test can act at "batch 2, sample 20" and time what follows.
"""
from __future__ import annotations

import hashlib
import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
RUN_CAMPAIGN = ROOT / 'scripts' / 'run_campaign.py'
STRAY_PEER = ROOT / 'tests' / 'support' / 'stray_peer.py'
K = 40  # samples per batch of the short campaigns (8 min of 0.2 min)
SHORT = ('plant.batch_minutes=8.0', 'output.figures=false')


def pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    try:  # a zombie still answers kill(0)
        return Path(f'/proc/{pid}/stat').read_text().split()[2] != 'Z'
    except (FileNotFoundError, IndexError):
        return False


def kill_alive(pids) -> None:
    """SIGKILL each of these PIDs that is still alive (a node a failed test left)."""
    for pid in pids:
        if pid_alive(pid):
            os.kill(pid, signal.SIGKILL)


def free_port() -> int:
    """A TCP port on 127.0.0.1 nobody listens on now."""
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return s.getsockname()[1]


def stop_by_pid(proc: subprocess.Popen) -> None:
    """SIGINT a child, SIGKILL it if it is still there 20 s later."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(5)


def sha256(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def finished_files(out: Path) -> dict[str, str]:
    """Hashes of the files of every finished batch: its log and its trajectories."""
    out = Path(out)
    paths = sorted(out.glob('batch_[0-9][0-9][0-9].mcap')) + \
        sorted((out / 'trajectories').glob('batch_*.npz'))
    return {str(p.relative_to(out)): sha256(p) for p in paths}


def summary_entries(out: Path) -> list[dict]:
    return json.loads((Path(out) / 'summary.json').read_text())['batches']


def campaign_id(out: Path, timeout: float = 30.0) -> str:
    path = Path(out) / 'campaign.json'
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            return json.loads(path.read_text())['campaign_id']
        except (FileNotFoundError, json.JSONDecodeError, KeyError):
            time.sleep(0.05)
    raise TimeoutError(f'{path} did not appear within {timeout:g} s')


class Campaign:
    """One run of the launcher on `out` (fresh, or `--resume`)."""

    def __init__(self, out: Path, *options: str, batches: int | None = 3,
                 params: dict | None = None, sets=(), log_name: str | None = None,
                 preexec_fn=None):
        """batches None: no --set at all (a --resume with the folder's config);
        preexec_fn: run in the launcher's process before it starts (its nodes inherit
        what it sets, e.g. a file size limit)."""
        self.out = Path(out)
        argv = [sys.executable, str(RUN_CAMPAIGN), '--out', str(self.out), *options]
        if batches is not None:
            for s in (f'batches={batches}', *SHORT, *sets):
                argv += ['--set', s]
        for node, p in (params or {}).items():
            for name, value in p.items():
                argv += ['--param', f'{node}.{name}={value}']
        self.argv = argv
        self.out.parent.mkdir(parents=True, exist_ok=True)
        n = 1
        while (self.out.parent / f'{self.out.name}.launcher{n}.log').exists():
            n += 1
        self.log_path = self.out.parent / (log_name or f'{self.out.name}.launcher{n}.log')
        self._log = open(self.log_path, 'wb')
        self.started = time.monotonic()
        self.proc = subprocess.Popen(argv, stdout=self._log, stderr=subprocess.STDOUT,
                                     preexec_fn=preexec_fn)
        self.node_pids: set[int] = set()  # every node PID seen, for the clean-up

    @property
    def output(self) -> str:
        if not self._log.closed:
            self._log.flush()
        return self.log_path.read_text(errors='replace')

    def pids(self) -> dict[str, int]:
        try:
            doc = json.loads((self.out / 'logs' / 'pids.json').read_text())
        except (FileNotFoundError, json.JSONDecodeError):
            return {}
        self.node_pids.update(doc.values())
        return doc

    def wait_for_nodes(self, timeout: float = 60.0) -> dict[str, int]:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            pids = self.pids()
            if set(pids) == {'plant', 'mpc', 'learner'}:
                return pids
            self.check_running()
            time.sleep(0.05)
        raise TimeoutError(f'the nodes did not start within {timeout:g} s:\n{self.output}')

    def check_running(self) -> None:
        if self.proc.poll() is not None:
            raise AssertionError(f'the launcher ended early (rc {self.proc.returncode}):\n'
                                 f'{self.output}')

    def wait(self, timeout: float = 180.0) -> int:
        try:
            return self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            raise AssertionError(f'the launcher did not end within {timeout:g} s:\n'
                                 f'{self.output}') from None

    def end(self) -> None:
        """The launcher (SIGINT, then SIGKILL), then any node of it still alive (SIGKILL),
        each by its own PID."""
        self.pids()
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(20)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(10)
        self.pids()
        kill_alive(self.node_pids)
        self._log.close()


@dataclass(frozen=True)
class Sample:
    at: float  # time.monotonic() when this process got it
    campaign: str
    batch: int
    attempt: int
    sample: int
    input_status: int
    u_applied: tuple


class Watcher:
    """Every /plant/measurement this process hears, in order of arrival."""

    def __init__(self, name: str = 'fault_watcher'):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from mlmpc_interfaces.msg import Measurement
        from mlmpc_ros import names, qos
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx)
        self.node = rclpy.create_node(name, context=self.ctx)
        self.samples: list[Sample] = []
        self.cond = threading.Condition()
        self.node.create_subscription(Measurement, names.MEASUREMENT, self._on_measurement,
                                      qos.SAMPLE)
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        from rclpy.executors import ExternalShutdownException
        try:
            while self.ctx.ok():
                self.executor.spin_once(timeout_sec=0.05)
        except (ExternalShutdownException, Exception):  # shutting down
            pass

    def _on_measurement(self, msg) -> None:
        s = Sample(time.monotonic(), msg.campaign, int(msg.batch), int(msg.attempt),
                   int(msg.sample), int(msg.input_status), tuple(msg.u_applied))
        with self.cond:
            self.samples.append(s)
            self.cond.notify_all()

    def wait_for(self, pred, timeout: float, campaign: Campaign | None = None,
                 after: float = 0.0) -> Sample:
        """The first sample (arrived after `after`) for which pred(sample) is true."""
        deadline = time.monotonic() + timeout
        seen = 0
        with self.cond:
            while True:
                for s in self.samples[seen:]:
                    if s.at >= after and pred(s):
                        return s
                seen = len(self.samples)
                left = deadline - time.monotonic()
                if left <= 0:
                    last = self.samples[-1] if self.samples else None
                    raise AssertionError(f'no such sample within {timeout:g} s (last: {last})'
                                         + (f':\n{campaign.output}' if campaign else ''))
                if campaign is not None and campaign.proc.poll() is not None:
                    raise AssertionError(f'the launcher ended (rc {campaign.proc.returncode})'
                                         f' before such a sample:\n{campaign.output}')
                self.cond.wait(min(left, 0.1))

    def at(self, cid: str, batch: int, sample: int, timeout: float = 90.0,
           campaign: Campaign | None = None, attempt: int | None = None) -> Sample:
        return self.wait_for(lambda s: s.campaign == cid and s.batch == batch
                             and s.sample >= sample
                             and (attempt is None or s.attempt == attempt),
                             timeout, campaign)

    def close(self) -> None:
        self.ctx.try_shutdown()
        self._thread.join(5)
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()


def kill_node_at(watcher: Watcher, run: Campaign, node: str, batch: int, sample: int,
                 sig=signal.SIGKILL) -> tuple[int, Sample, float]:
    """Signal `node` of `run` as this process hears (batch, sample): (pid, the sample heard,
    time.monotonic() of the kill)."""
    run.wait_for_nodes()
    cid = campaign_id(run.out)
    heard = watcher.at(cid, batch, sample, campaign=run)
    pid = run.pids()[node]
    os.kill(pid, sig)
    return pid, heard, time.monotonic()
