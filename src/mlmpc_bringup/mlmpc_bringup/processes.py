"""Child processes of a launcher or a test: each logged to a file, each ended by its own PID.

No process group is ever signalled: a launcher ends exactly the children it started. A
child also ends when its parent dies, however it dies (SIGKILL included): the kernel
sends it SIGTERM (Linux parent-death signal), which every node handles like SIGINT.
"""
from __future__ import annotations

import ctypes
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from mlmpc_core.atomic import write_json

from .hosts import enter

PR_SET_PDEATHSIG = 1  # <linux/prctl.h>

# Resolved here, before any fork: the child between fork and exec should do as little
# as it can (the parent has DDS threads).
_prctl = None
if sys.platform.startswith('linux'):
    try:
        _prctl = ctypes.CDLL(None, use_errno=True).prctl
        _prctl.argtypes = [ctypes.c_int, ctypes.c_ulong, ctypes.c_ulong, ctypes.c_ulong,
                           ctypes.c_ulong]
        _prctl.restype = ctypes.c_int
    except (OSError, AttributeError):
        _prctl = None


def _die_with_parent(parent_pid: int, netns: str | None = None):
    """preexec_fn: SIGTERM this child when the parent dies; exit now if it already has
    (it died between fork and prctl, so the signal would never come). netns: run it on
    that host (hosts.py), so its PID is the node's own."""
    def preexec():
        if _prctl is not None:
            _prctl(PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)
        if os.getppid() != parent_pid:
            os._exit(1)
        if netns is not None:
            try:
                enter(netns)
            except Exception:  # noqa: BLE001  (nothing can be reported from here)
                os._exit(3)
    return preexec


class ChildCrashed(RuntimeError):
    """A child ended while the graph still needed it."""


class Children:
    """Context manager: children started here are ended on exit, also on error.

    pids_file: if given, always holds {name: pid} of the live children (who to look for
    if the launcher itself is killed hard)."""

    def __init__(self, log_dir: str | Path, pids_file: str | Path | None = None):
        self.log_dir = Path(log_dir)
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.pids_file = Path(pids_file) if pids_file is not None else None
        self.procs: dict[str, subprocess.Popen] = {}   # live (as far as we know)
        self.ended: dict[str, subprocess.Popen] = {}   # ended, not started again
        self._specs: dict[str, tuple[list[str], dict | None, str | None]] = {}

    def start(self, name: str, argv: list[str], env: dict | None = None, *,
              append: bool = False, banner: str | None = None,
              netns: str | None = None) -> subprocess.Popen:
        """append: add to the node's log (a restart, a resume) instead of replacing it;
        banner: a line written to the log first, to mark where this run begins;
        netns: the network namespace (host) it runs in."""
        if name in self.procs:
            raise ValueError(f'a child named {name!r} is already running')
        with open(self.log_dir / f'{name}.log', 'ab' if append else 'wb') as log:
            if banner:
                log.write(f'\n--- {banner} ---\n'.encode())
                log.flush()
            # Own session: a terminal's Ctrl-C reaches the launcher only, which then
            # ends the children in order (so the learner can close its MCAP file).
            proc = subprocess.Popen(argv, stdout=log, stderr=subprocess.STDOUT,
                                    env={**os.environ, **(env or {})}, start_new_session=True,
                                    preexec_fn=_die_with_parent(os.getpid(), netns))
        self.procs[name] = proc
        self.ended.pop(name, None)
        self._specs[name] = (list(argv), env, netns)
        self._write_pids()
        return proc

    def restart(self, name: str, banner: str | None = None) -> subprocess.Popen:
        """Start an ended child again with the same argv and environment, log appended."""
        if name not in self.ended:
            raise ValueError(f'no ended child named {name!r}')
        argv, env, netns = self._specs[name]
        return self.start(name, argv, env, append=True, banner=banner, netns=netns)

    def start_python(self, name: str, script: str, *args: str, env: dict | None = None):
        return self.start(name, [sys.executable, script, *args], env)

    def log(self, name: str, tail: int | None = None) -> str:
        path = self.log_dir / f'{name}.log'
        text = path.read_text(errors='replace') if path.exists() else ''
        return '\n'.join(text.splitlines()[-tail:]) if tail else text

    def exited(self) -> list[tuple[str, int, int]]:
        """Children that ended since the last call, as (name, pid, exit code); they move
        to `ended` (reaped, so no zombie is left) until restarted."""
        gone = []
        for name, proc in list(self.procs.items()):
            code = proc.poll()
            if code is not None:
                gone.append((name, proc.pid, code))
                self.ended[name] = self.procs.pop(name)
        if gone:
            self._write_pids()
        return gone

    def check_alive(self) -> None:
        for name, proc in self.procs.items():
            code = proc.poll()
            if code is not None:
                raise ChildCrashed(f'node {name!r} (pid {proc.pid}) exited with code {code}:\n'
                                   + self.log(name, tail=20))

    def stop_all(self, timeout: float = 10.0) -> dict[str, int]:
        """SIGINT every child (each node shuts down cleanly on it), SIGKILL what is left
        after `timeout`; returns every child's exit code."""
        for proc in self.procs.values():
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
        deadline = time.monotonic() + timeout
        codes = {name: proc.returncode for name, proc in self.ended.items()}
        for name, proc in self.procs.items():
            try:
                codes[name] = proc.wait(max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                proc.kill()
                codes[name] = proc.wait(5)
        return codes

    def _write_pids(self) -> None:
        if self.pids_file is None:
            return
        write_json(self.pids_file, {name: proc.pid for name, proc in self.procs.items()},
                   indent=None)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.stop_all()
        return False
