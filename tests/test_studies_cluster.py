"""A study on a real Dask cluster: `dask scheduler` and two `dask worker` processes started
here as separate commands on 127.0.0.1 (free ports, no dashboard), one worker SIGKILLed
by its PID mid-study. The study completes; every number equals the same study's on a
LocalCluster, to the bit (but the wall-clock timings); no cell is lost or stored twice.
Every process started here is ended by its PID (its own process group)."""
import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from mlmpc_studies.store import TIMING
from mlmpc_studies.study_file import load_study
from test_studies import ROOT, SMALL, cli, stored_rows, write_study


def free_port() -> int:
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return s.getsockname()[1]


def dask_env() -> dict:
    """The commands' environment: the built workspace's packages (scripts/env.sh)."""
    return dict(os.environ)


class Cluster:
    """A scheduler and its workers, each started by its own command: here on 127.0.0.1,
    or each in a network namespace of `hosts` (mlmpc_bringup.hosts.Hosts: scheduler, w0,
    w1, ...) on its own address, as on separate machines."""

    def __init__(self, log_dir: Path, workers: int = 2, hosts=None):
        self.procs, self.files, self.logs, self.hosts = [], [], log_dir, hosts
        self.client = None
        try:
            self._up(workers)
        except BaseException:
            self.close()  # every process started so far
            raise

    def _up(self, workers: int) -> None:
        port = free_port()
        self.address = f'tcp://{self._host("scheduler")}:{port}'
        self._start('scheduler', ['scheduler', '--host', self._host('scheduler'),
                                  '--port', str(port), '--no-dashboard'])
        for i in range(workers):
            self._start(f'w{i}', ['worker', self.address, '--host', self._host(f'w{i}'),
                                  '--nthreads', '1', '--nworkers', '1',
                                  '--no-dashboard', '--name', f'w{i}'])
        if self.hosts is None:
            from dask.distributed import Client
            self.client = Client(self.address, timeout=60)
            self.client.wait_for_workers(workers, timeout=120)
        else:
            subprocess.run(self.on('client') + [
                sys.executable, '-c', 'import sys; from dask.distributed import Client; '
                'Client(sys.argv[1], timeout=60).wait_for_workers(int(sys.argv[2]), '
                'timeout=120)', self.address, str(workers)],
                env=dask_env(), check=True, timeout=180, capture_output=True)

    def _host(self, name: str) -> str:
        return '127.0.0.1' if self.hosts is None else self.hosts.hosts[name].address

    def on(self, name: str) -> list[str]:
        """The command prefix that runs a command on host `name`."""
        return [] if self.hosts is None else ['ip', 'netns', 'exec',
                                              self.hosts.hosts[name].netns]

    def _start(self, name, args):
        log = open(self.logs / f'{name}.log', 'w')
        self.files.append(log)
        self.procs.append(subprocess.Popen(self.on(name) + [sys.executable, '-m', 'dask',
                                                            *args],
                                           env=dask_env(), stdout=log,
                                           stderr=subprocess.STDOUT,
                                           start_new_session=True))

    def worker_pids(self) -> dict:
        """address -> PID of the process that runs the tasks (the nanny's child)."""
        return self.client.run(os.getpid)

    def close(self):
        if self.client is not None:
            self.client.close()
        for proc in reversed(self.procs):
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGTERM)
        for proc in reversed(self.procs):
            try:
                proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()
        for log in self.files:
            log.close()


@pytest.fixture
def cluster(tmp_path):
    c = Cluster(tmp_path)
    try:
        yield c
    finally:
        c.close()


def numbers(out) -> dict:
    """(cell, batch) -> every stored field but the wall-clock timings."""
    return {(r['cell'], r['batch']): {k: v for k, v in r.items() if not k.startswith(TIMING)}
            for r in stored_rows(out)}


def test_worker_sigkilled_mid_study(tmp_path, cluster):
    path = write_study(tmp_path, {'set': {**SMALL, 'batches': 3},
                                  'axes': {'learner.method': ['m1', 'm2', 'm3'],
                                           'seed': [0, 1]}})
    study = load_study(path)
    out = tmp_path / 'cluster'
    run = subprocess.Popen([sys.executable, '-m', 'mlmpc_studies.cli', 'run', str(path),
                            '--out', str(out), '--scheduler', cluster.address],
                           env=dask_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                           text=True, start_new_session=True)
    try:
        # mid-study: a cell stored, and the victim running another one
        deadline = time.monotonic() + 300
        victim = None
        while victim is None and time.monotonic() < deadline:
            time.sleep(0.2)
            stored = len(list((out / 'store' / 'batches').glob('cell=*'))) \
                if (out / 'store' / 'batches').is_dir() else 0
            busy = [a for a, tasks in cluster.client.processing().items() if tasks]
            if stored >= 1 and busy and stored < len(study.cells) - 1:
                victim = busy[0]
        assert victim is not None, 'the study ended before a worker could be killed'
        pid = cluster.worker_pids()[victim]
        os.kill(pid, signal.SIGKILL)
        stdout, stderr = run.communicate(timeout=600)
    finally:
        if run.poll() is None:
            os.killpg(run.pid, signal.SIGKILL)
            run.wait()
    assert run.returncode == 0, stdout + stderr
    assert f'study: {len(study.cells)} cells run, 0 failed' in stdout
    logs = ''.join(p.read_text() for p in tmp_path.glob('w*.log'))
    assert f'Worker process {pid} was killed by signal 9' in logs

    rows = stored_rows(out)
    keys = [r['cell'] for r in rows]
    assert sorted(set(keys)) == sorted(c.key for c in study.cells)  # none lost
    assert len(rows) == len(study.cells) * 3  # none twice
    for cell in study.cells:
        assert [p.name for p in (out / 'store' / 'batches' / f'cell={cell.key}').iterdir()] \
            == ['part-0.parquet']

    # the same study, undisturbed, on a LocalCluster
    local = tmp_path / 'local'
    cli('run', path, '--out', local, '--workers', 2, '--no-progress')
    assert numbers(out) == numbers(local)


def test_scheduler_killed_then_resumed_with_the_same_command(tmp_path):
    path = write_study(tmp_path, {'set': {**SMALL, 'batches': 3},
                                  'axes': {'learner.method': ['m1', 'm2'], 'seed': [0, 1, 2]}})
    study = load_study(path)
    out = tmp_path / 'out'
    first = Cluster(tmp_path)
    command = [sys.executable, '-m', 'mlmpc_studies.cli', 'run', str(path), '--out', str(out),
               '--no-progress']
    try:
        run = subprocess.Popen(command + ['--scheduler', first.address], env=dask_env(),
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                               start_new_session=True)
        batches = out / 'store' / 'batches'
        deadline = time.monotonic() + 300
        while time.monotonic() < deadline and not \
                (batches.is_dir() and any(batches.glob('cell=*'))):
            time.sleep(0.2)
        scheduler = first.procs[0]
        os.kill(scheduler.pid, signal.SIGKILL)
        stdout, stderr = run.communicate(timeout=300)
    finally:
        if run.poll() is None:
            os.killpg(run.pid, signal.SIGKILL)
            run.wait()
        first.close()
    assert run.returncode == 3, stdout + stderr
    assert 'run the same command again' in stderr
    stored = len(list(batches.glob('cell=*')))
    assert 1 <= stored < len(study.cells)

    second = Cluster(tmp_path)
    try:
        proc = subprocess.run(command + ['--scheduler', second.address], env=dask_env(),
                              capture_output=True, text=True, timeout=600)
    finally:
        second.close()
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert f'{stored} already done, skipped; {len(study.cells) - stored} to run' in proc.stdout
    assert len(stored_rows(out)) == len(study.cells) * 3


@pytest.mark.skipif(os.geteuid() != 0, reason='network namespaces need root')
def test_cluster_in_network_namespaces_equals_local(tmp_path):
    """Scheduler, two workers and the study's client each in a network namespace of its
    own with its own address on one bridge, each started by its own command; the only
    folder they share is the study output. Same numbers as a LocalCluster, to the bit."""
    from mlmpc_bringup.hosts import Hosts, existing
    path = write_study(tmp_path, {'set': SMALL,
                                  'axes': {'learner.method': ['m1', 'm3'], 'seed': [0, 1]}})
    study = load_study(path)
    out = tmp_path / 'netns'
    hosts = Hosts.create(['scheduler', 'w0', 'w1', 'client'])
    try:
        cluster = Cluster(tmp_path, hosts=hosts)
        try:
            proc = subprocess.run(cluster.on('client') + [
                sys.executable, '-m', 'mlmpc_studies.cli', 'run', str(path), '--out',
                str(out), '--scheduler', cluster.address, '--no-progress'],
                env=dask_env(), capture_output=True, text=True, timeout=600)
        finally:
            cluster.close()
    finally:
        assert hosts.remove() == {}
    assert existing(hosts.run_id) == {'netns': [], 'links': []}
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert cluster.address.startswith('tcp://10.')
    ran_on = {json.loads(p.read_text())['key']: json.loads(p.read_text())['worker']
              for p in (out / 'cells').glob('*/cell.json')}
    assert set(ran_on) == {c.key for c in study.cells}
    addresses = {hosts.hosts[w].address for w in ('w0', 'w1')}
    assert {a.split('//')[1].split(':')[0] for a in ran_on.values()} <= addresses

    local = tmp_path / 'local'
    cli('run', path, '--out', local, '--workers', 2, '--no-progress')
    assert numbers(out) == numbers(local)
