"""Child processes of a launcher or a test: each logged to a file, each ended by its own PID.

No process group is ever signalled: a launcher ends exactly the children it started.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path


class ChildCrashed(RuntimeError):
    """A child ended while the graph still needed it."""


class Children:
    """Context manager: children started here are ended on exit, also on error."""

    def __init__(self, log_dir: str | Path):
        self.log_dir = Path(log_dir)
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.procs: dict[str, subprocess.Popen] = {}

    def start(self, name: str, argv: list[str], env: dict | None = None) -> subprocess.Popen:
        if name in self.procs:
            raise ValueError(f'a child named {name!r} is already running')
        with open(self.log_dir / f'{name}.log', 'wb') as log:
            # Own session: a terminal's Ctrl-C reaches the launcher only, which then
            # ends the children in order (so the learner can close its MCAP file).
            proc = subprocess.Popen(argv, stdout=log, stderr=subprocess.STDOUT,
                                    env={**os.environ, **(env or {})}, start_new_session=True)
        self.procs[name] = proc
        return proc

    def start_python(self, name: str, script: str, *args: str, env: dict | None = None):
        return self.start(name, [sys.executable, script, *args], env)

    def log(self, name: str, tail: int | None = None) -> str:
        path = self.log_dir / f'{name}.log'
        text = path.read_text(errors='replace') if path.exists() else ''
        return '\n'.join(text.splitlines()[-tail:]) if tail else text

    def check_alive(self) -> None:
        for name, proc in self.procs.items():
            code = proc.poll()
            if code is not None:
                raise ChildCrashed(f'node {name!r} (pid {proc.pid}) exited with code {code}:\n'
                                   + self.log(name, tail=20))

    def stop_all(self, timeout: float = 10.0) -> dict[str, int]:
        """SIGINT every child (rclpy shuts down cleanly on it), SIGKILL what is left."""
        for proc in self.procs.values():
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
        deadline = time.monotonic() + timeout
        codes = {}
        for name, proc in self.procs.items():
            try:
                codes[name] = proc.wait(max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                proc.kill()
                codes[name] = proc.wait(5)
        return codes

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.stop_all()
        return False
