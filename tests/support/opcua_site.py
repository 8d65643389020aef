"""A site for the OPC UA tests: certificates (mlmpc-opcua-certs), users with roles in a
0600 secrets file, and plant server processes on 127.0.0.1, each ended by its PID."""
from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

from mlmpc_opcua.users import add_user

ROOT = Path(__file__).resolve().parents[2]
PASSWORDS = {'ctl': 'ctl-pw', 'op': 'op-pw', 'view': 'view-pw'}
ROLES = {'ctl': 'controller', 'op': 'operator', 'view': 'viewer'}


def script(name: str) -> str:
    """An installed command of the site (on PATH after scripts/env.sh)."""
    path = shutil.which(name)
    if path is None:
        raise RuntimeError(f'{name} is not on PATH: run scripts/setup.sh, source scripts/env.sh')
    return path


def free_port() -> int:
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return s.getsockname()[1]


def build_site(folder: Path, clients=('gateway', 'viewer', 'node')) -> Path:
    subprocess.run([script('mlmpc-opcua-certs'), '--out', str(folder / 'certs'),
                    '--server-host', 'localhost', '--server-host', '127.0.0.1',
                    *[a for c in clients for a in ('--client', c)]], check=True,
                   capture_output=True)
    for user, password in PASSWORDS.items():
        add_user(folder / 'users', user, ROLES[user], password)
        pw = folder / f'{user}.pw'
        pw.write_text(password)
        pw.chmod(0o600)
    (folder / 'wrong.pw').write_text('not-the-password')
    return folder


def gateway_settings(site: Path, endpoint: str, user='ctl', password='ctl.pw',
                     client='gateway') -> list[str]:
    """--set values of a campaign whose plant is the server at `endpoint`."""
    certs = site / 'certs'
    return [f'plant.interface=opcua', f'opcua.endpoint={endpoint}',
            f'opcua.certificate={certs}/clients/{client}.pem',
            f'opcua.private_key={certs}/clients/{client}.key.pem',
            f'opcua.trusted={certs}/trusted', f'opcua.application_uri=urn:mlmpc:client:{client}',
            f'opcua.user={user}', f'opcua.password_file={site}/{password}']


class PlantServer:
    """A plant server process (its own program: `argv[0]` is the installed script or a
    python file) bound to 127.0.0.1 on a free port."""

    def __init__(self, site: Path, config: Path | str, *extra: str, program=None,
                 port: int | None = None, log: Path | None = None):
        self.port = port or free_port()
        self.endpoint = f'opc.tcp://127.0.0.1:{self.port}/mlmpc/'
        head = [script('mlmpc-plant-server')] if program is None \
            else [sys.executable, str(program)]
        self.argv = [*head, '--config', str(config), '--endpoint', self.endpoint,
                     '--certs', str(site / 'certs'), '--users', str(site / 'users'), *extra]
        self.log = log or site / f'server_{self.port}.log'
        self.proc = None

    def start(self, timeout=30.0) -> 'PlantServer':
        self.proc = subprocess.Popen(self.argv, stdout=open(self.log, 'ab'),
                                     stderr=subprocess.STDOUT, start_new_session=True)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise RuntimeError(f'plant server exited {self.proc.returncode}: '
                                   + self.log.read_text()[-2000:])
            try:
                with socket.create_connection(('127.0.0.1', self.port), timeout=0.5):
                    return self
            except OSError:
                time.sleep(0.2)
        self.stop()
        raise RuntimeError('plant server did not listen in time')

    def cpu_seconds(self) -> float:
        """The server process's CPU time so far (user + system, from /proc)."""
        fields = Path(f'/proc/{self.proc.pid}/stat').read_text().rsplit(')', 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')

    def stop(self, sig=signal.SIGTERM) -> None:
        if self.proc is None or self.proc.poll() is not None:
            return
        os.kill(self.proc.pid, sig)
        try:
            self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            os.kill(self.proc.pid, signal.SIGKILL)
            self.proc.wait(timeout=5)

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()
