"""Hosts of a deployment, made on this machine: one network namespace per host, each with
its own address on one Linux bridge (a LAN of its own), loopback up and a multicast route,
so DDS discovers across them exactly as across machines. Needs root (`ip netns`, `ip link`).

Every name carries the run's id (netns `mlmpc-<id>-<host>`, bridge `mlb<id>`, veth
`mlv<id><n>`), so runs never share anything. What a run makes is written to
/run/mlmpc-hosts/<id>.json (with the launcher's PID) before it is made; `remove()` takes it
all down, and `remove_stale()` takes down what a run whose launcher is gone left behind
(a killed launcher cannot clean up after itself). The bridge has no address, so nothing
of a run reaches this machine's other networks, nor any other run's hosts.

A node is placed on a host by entering its namespace between fork and exec
(`enter_preexec`), so the PID the launcher holds is the node's own.
"""
from __future__ import annotations

import ctypes
import json
import os
import secrets
import subprocess
from dataclasses import dataclass, field
from pathlib import Path

STATE_DIR = Path('/run/mlmpc-hosts')
SUBNET = '10.77.0'  # each run has a bridge of its own, so every run may use the same one
CLONE_NEWNET = 0x40000000

# Resolved before any fork, like processes._prctl.
_setns = None
try:
    _setns = ctypes.CDLL(None, use_errno=True).setns
    _setns.argtypes = [ctypes.c_int, ctypes.c_int]
    _setns.restype = ctypes.c_int
except (OSError, AttributeError):
    _setns = None


class HostsError(RuntimeError):
    pass


def _ip(*args: str, check: bool = True) -> subprocess.CompletedProcess:
    proc = subprocess.run(['ip', *args], capture_output=True, text=True)
    if check and proc.returncode != 0:
        raise HostsError(f"ip {' '.join(args)}: {proc.stderr.strip() or proc.returncode}")
    return proc


def enter(netns: str) -> None:
    """Move the calling thread (before any other starts: the whole process) into netns
    (a name under /run/netns, or a path such as /proc/self/fd/N)."""
    if _setns is None:
        raise HostsError('setns(2) is not available')
    fd = os.open(netns if netns.startswith('/') else f'/run/netns/{netns}', os.O_RDONLY)
    try:
        if _setns(fd, CLONE_NEWNET) != 0:
            err = ctypes.get_errno()
            raise HostsError(f'setns into {netns}: {os.strerror(err)}')
    finally:
        os.close(fd)


@dataclass
class Host:
    name: str
    netns: str
    veth: str  # its end on the bridge: down = the host's link is cut
    address: str


@dataclass
class Hosts:
    run_id: str
    bridge: str
    hosts: dict[str, Host] = field(default_factory=dict)

    @classmethod
    def create(cls, names, run_id: str | None = None) -> 'Hosts':
        """A bridge and one namespace per name; taken down again if any step fails."""
        if os.geteuid() != 0:
            raise HostsError('placing nodes on hosts (network namespaces) needs root')
        remove_stale()
        run_id = run_id or secrets.token_hex(3)
        names = list(names)
        if len(names) > 250:
            raise HostsError('at most 250 hosts')
        self = cls(run_id, f'mlb{run_id}')
        for n, name in enumerate(names, start=1):
            self.hosts[name] = Host(name, f'mlmpc-{run_id}-{name}', f'mlv{run_id}{n:02d}',
                                    f'{SUBNET}.{n}')
        self._write_state()
        try:
            _ip('link', 'add', self.bridge, 'type', 'bridge')
            _ip('link', 'set', self.bridge, 'up')
            for h in self.hosts.values():
                _ip('netns', 'add', h.netns)
                _ip('link', 'add', h.veth, 'type', 'veth', 'peer', 'name', 'eth0',
                    'netns', h.netns)
                _ip('link', 'set', h.veth, 'master', self.bridge)
                _ip('link', 'set', h.veth, 'up')
                _ip('-n', h.netns, 'addr', 'add', f'{h.address}/24', 'dev', 'eth0')
                _ip('-n', h.netns, 'link', 'set', 'eth0', 'up')
                _ip('-n', h.netns, 'link', 'set', 'lo', 'up')
                _ip('-n', h.netns, 'route', 'add', '224.0.0.0/4', 'dev', 'eth0')
        except BaseException:
            self.remove()
            raise
        return self

    def _write_state(self) -> None:
        STATE_DIR.mkdir(parents=True, exist_ok=True)
        doc = {'pid': os.getpid(), 'started': start_time(os.getpid()), 'bridge': self.bridge,
               'netns': [h.netns for h in self.hosts.values()],
               'veths': [h.veth for h in self.hosts.values()]}
        (STATE_DIR / f'{self.run_id}.json').write_text(json.dumps(doc))

    def remove(self) -> dict:
        """Take every namespace (with its veth pair) and the bridge down; never raises.
        What is still there afterwards (nothing, normally)."""
        _take_down([h.netns for h in self.hosts.values()], self.bridge,
                   [h.veth for h in self.hosts.values()])
        left = existing(self.run_id)
        if not left['netns'] and not left['links']:
            (STATE_DIR / f'{self.run_id}.json').unlink(missing_ok=True)
            return {}
        return left

    # --- faults ------------------------------------------------------------------------
    def cut(self, host: str) -> None:
        """The host's link down: nothing in or out until `mend`."""
        _ip('link', 'set', self.hosts[host].veth, 'down')

    def mend(self, host: str) -> None:
        _ip('link', 'set', self.hosts[host].veth, 'up')

    def addresses(self) -> dict[str, str]:
        return {name: h.address for name, h in self.hosts.items()}

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.remove()
        return False


def _take_down(netns_names, bridge: str, veths=()) -> None:
    # each veth pair first, from its end here: that deletes both ends at once (a pair
    # whose namespace goes first is only reaped by the kernel a moment later)
    for veth in veths:
        _ip('link', 'del', veth, check=False)
    for netns in netns_names:
        _ip('netns', 'del', netns, check=False)
    if bridge:
        _ip('link', 'del', bridge, check=False)


def start_time(pid: int) -> str:
    """The process's start time (clock ticks since boot), '' if it is gone: with the PID
    it names one process, also once the PID is reused."""
    try:
        stat = Path(f'/proc/{pid}/stat').read_text()
    except OSError:
        return ''
    return stat.rsplit(')', 1)[1].split()[19]


def _alive(pid: int, started: str) -> bool:
    return bool(pid) and start_time(pid) == started


def remove_stale() -> list[str]:
    """Take down what runs whose launcher is no longer alive left; their ids."""
    removed = []
    for state in sorted(STATE_DIR.glob('*.json')) if STATE_DIR.is_dir() else []:
        try:
            doc = json.loads(state.read_text())
        except (OSError, json.JSONDecodeError):
            doc = None
        if doc is not None and _alive(int(doc.get('pid', 0)), str(doc.get('started', ''))):
            continue
        if doc is not None:
            _take_down(doc.get('netns', []), doc.get('bridge', ''), doc.get('veths', []))
        state.unlink(missing_ok=True)
        removed.append(state.stem)
    return removed


def existing(run_id: str) -> dict:
    """What of run `run_id` is still there: {'netns': [...], 'links': [...]} (for tests)."""
    netns = sorted(line.split()[0] for line in _ip('netns', 'list').stdout.splitlines()
                   if line.startswith(f'mlmpc-{run_id}-'))
    links = sorted(line.split(':')[1].strip().split('@')[0]
                   for line in _ip('-o', 'link', 'show').stdout.splitlines()
                   if f'mlb{run_id}' in line or f'mlv{run_id}' in line)
    return {'netns': netns, 'links': links}
