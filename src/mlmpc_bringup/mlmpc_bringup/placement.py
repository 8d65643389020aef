"""One launcher run on the hosts of its deployment: the hosts made (hosts.py), the DDS
settings of the deployment in the environment of the launcher and of every node, the
launcher's own node on its host, and all of it undone at the end. Without a deployment
it does nothing: everything runs here, over loopback."""
from __future__ import annotations

import os
from pathlib import Path

from mlmpc_core.atomic import write_json

from .deployment import LAUNCHER_HOST, Deployment
from .hosts import Hosts, enter


class Placement:
    def __init__(self, deployment: Deployment | None, logs: Path, notify):
        self.deployment, self.logs, self.notify = deployment, Path(logs), notify
        self.hosts: Hosts | None = None
        self.home = None  # this process's own network namespace, to come back to
        self.env_before: dict = {}

    def enter(self) -> None:
        """Make the hosts and move this process (before rclpy starts) onto its own."""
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
            'hosts': {name: {'netns': h.netns, 'veth': h.veth, 'address': h.address,
                             'nodes': list(d.runs_on(name))}
                      for name, h in self.hosts.hosts.items()}})
        self.notify('hosts: ' + ', '.join(f'{name} {h.address} ({", ".join(d.runs_on(name))})'
                                          for name, h in self.hosts.hosts.items()))
        self.home = os.open('/proc/self/ns/net', os.O_RDONLY)
        enter(self.hosts.hosts[LAUNCHER_HOST].netns)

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
