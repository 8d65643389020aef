"""One launcher run on the hosts of its deployment: the hosts made (hosts.py), the DDS
settings of the deployment in the environment of the launcher and of every node, the
launcher's own node on its host, and all of it undone at the end. Without a deployment
it does nothing: everything runs here, over loopback. A host that serves (the OPC UA
plant server) runs no node: its server is started there by its own command, and the
graph starts once it listens."""
from __future__ import annotations

import os
import socket
import time
from pathlib import Path

from mlmpc_core.atomic import write_json

from .deployment import LAUNCHER_HOST, Deployment
from .hosts import Hosts, HostsError, enter

SERVER_WAIT_S = 120.0  # for a serving host's server, started by hand or by a script


class Placement:
    def __init__(self, deployment: Deployment | None, logs: Path, notify):
        self.deployment, self.logs, self.notify = deployment, Path(logs), notify
        self.hosts: Hosts | None = None
        self.home = None  # this process's own network namespace, to come back to
        self.env_before: dict = {}

    def enter(self, stopped=lambda: False) -> None:
        """Make the hosts and move this process (before rclpy starts) onto its own.
        stopped(): a stop signal came (the wait for a serving host's server ends)."""
        if self.deployment is None:
            return
        d = self.deployment
        self.hosts = Hosts.create(d.host_names())
        env = d.ros_env(self.hosts.addresses())
        self.env_before = {k: os.environ.get(k) for k in env}
        os.environ.update(env)  # the launcher's node, and every node it starts
        self.logs.mkdir(parents=True, exist_ok=True)
        write_json(self.logs / 'hosts.json', {
            'run_id': self.hosts.run_id, 'bridge': self.hosts.bridge, 'env': env,
            'hosts': {name: self._entry(name) for name in self.hosts.hosts}})
        self.notify('hosts: ' + ', '.join(f'{name} {h.address} ({", ".join(d.runs_on(name))})'
                                          for name, h in self.hosts.hosts.items()))
        self.home = os.open('/proc/self/ns/net', os.O_RDONLY)
        enter(self.hosts.hosts[LAUNCHER_HOST].netns)
        for name, server in d.serves.items():
            self._wait_for_server(name, server.port, stopped)

    def _entry(self, name: str) -> dict:
        h, d = self.hosts.hosts[name], self.deployment
        entry = {'netns': h.netns, 'veth': h.veth, 'address': h.address, 'nodes': []}
        if name in d.serves:
            entry.update(serves=d.serves[name].serves, port=d.serves[name].port)
        else:
            entry['nodes'] = list(d.runs_on(name))
        return entry

    def _wait_for_server(self, name: str, port: int, stopped) -> None:
        """Until the host's server accepts a connection (from the launcher's host, so
        across the bridge as the graph's nodes will connect)."""
        h = self.hosts.hosts[name]
        self.notify(f'waiting for the server on host {name}: start it there, listening on '
                    f'{h.address}:{port} (ip netns exec {h.netns} ...)')
        deadline = time.monotonic() + SERVER_WAIT_S
        while not stopped():
            try:
                with socket.create_connection((h.address, port), timeout=0.5):
                    return
            except OSError as exc:
                if time.monotonic() > deadline:
                    raise HostsError(f'no server on host {name} ({h.address}:{port}) '
                                     f'within {SERVER_WAIT_S:g} s: {exc}') from None
                time.sleep(0.2)

    def netns_of(self, node: str) -> str | None:
        if self.deployment is None:
            return None
        return self.hosts.hosts[self.deployment.host_of(node)].netns

    def leave(self) -> None:
        """Back to this machine's namespace and environment; every host taken down."""
        if self.home is not None:
            enter(f'/proc/self/fd/{self.home}')
            os.close(self.home)
            self.home = None
        for key, value in self.env_before.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value
        self.env_before = {}
        if self.hosts is not None:
            left = self.hosts.remove()
            self.notify(f'hosts of run {self.hosts.run_id} removed' if not left else
                        f'hosts of run {self.hosts.run_id}: could not remove {left}')
            self.hosts = None
