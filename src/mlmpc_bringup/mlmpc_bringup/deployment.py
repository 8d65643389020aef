"""The deployment file: which node runs on which host (`run_campaign.py --deployment FILE`).

    hosts:                 # host name -> the nodes it runs
      field: [plant]
      control: [mpc]
      historian: [learner]
    discovery: multicast   # multicast (ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET) or
                           # static (ROS_STATIC_PEERS: every host's address)

    fleet:                 # optional: a fleet of batch units (fleet_campaign.parse_fleet)
      units: 4

Every node of the graph is placed exactly once (a fleet's nodes go where their role
does); a file with a fleet section only runs the fleet on this host. The launcher itself (its events, the
lifecycle manager, restarts) runs on a host of its own, `launcher`. Without a deployment
everything runs on this host, over loopback. On this machine the hosts are network
namespaces (hosts.py); DDS is told to use UDP only, as between machines that share no
memory.
"""
from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import yaml

from .fleet_campaign import FleetSpec, parse_fleet

LAUNCHER_HOST = 'launcher'
DISCOVERY = ('multicast', 'static')
_HOST_NAME = re.compile(r'^[a-z][a-z0-9_]{0,19}$')


class DeploymentError(ValueError):
    pass


@dataclass(frozen=True)
class Deployment:
    hosts: dict  # host -> tuple of node names; {}: all on this host
    discovery: str = 'multicast'
    fleet: FleetSpec | None = None

    @property
    def placed(self) -> bool:
        return bool(self.hosts)

    def host_of(self, node: str) -> str:
        for host, nodes in self.hosts.items():
            if node in nodes:
                return host
        raise KeyError(node)

    def host_names(self) -> list[str]:
        return [*self.hosts, LAUNCHER_HOST]

    def runs_on(self, host: str) -> tuple:
        """What runs on `host`: its nodes, or the launcher."""
        return self.hosts.get(host, (LAUNCHER_HOST,))

    def ros_env(self, addresses: dict[str, str]) -> dict[str, str]:
        """The ROS 2 discovery settings every process of the deployment runs with."""
        env = {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET',
               'FASTDDS_BUILTIN_TRANSPORTS': 'UDPv4'}  # hosts share no memory
        if self.discovery == 'static':  # no multicast at all: only the listed peers
            env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
            env['ROS_STATIC_PEERS'] = ';'.join(addresses[h] for h in self.host_names())
        return env


def parse(doc, nodes) -> Deployment:
    """A deployment from the file's content; DeploymentError says what is wrong."""
    if not isinstance(doc, dict):
        raise DeploymentError('a deployment is a mapping with the key hosts')
    unknown = set(doc) - {'hosts', 'discovery', 'fleet'}
    if unknown:
        raise DeploymentError(f"unknown key(s) {', '.join(sorted(unknown))}; "
                              'known: hosts, discovery, fleet')
    fleet = None
    if 'fleet' in doc:
        try:
            fleet = parse_fleet(doc['fleet'])
        except ValueError as exc:
            raise DeploymentError(str(exc)) from None
    discovery = doc.get('discovery', 'multicast')
    if discovery not in DISCOVERY:
        raise DeploymentError(f'discovery must be one of {", ".join(DISCOVERY)}, '
                              f'got {discovery!r}')
    if fleet is not None and 'hosts' not in doc:
        return Deployment({}, discovery, fleet)
    hosts = doc.get('hosts')
    if not isinstance(hosts, dict) or not hosts:
        raise DeploymentError('hosts must map each host name to the nodes it runs')
    placed: dict[str, str] = {}
    clean = {}
    for host, on in hosts.items():
        if not isinstance(host, str) or not _HOST_NAME.match(host) or host == LAUNCHER_HOST:
            raise DeploymentError(f'host name {host!r}: lower-case letters, digits and _, '
                                  f'at most 20, starting with a letter; not {LAUNCHER_HOST!r}')
        if not isinstance(on, list) or not on:
            raise DeploymentError(f'host {host!r}: give a list of nodes')
        for node in on:
            if node not in nodes:
                raise DeploymentError(f'host {host!r}: unknown node {node!r}; the graph has '
                                      f"{', '.join(nodes)}")
            if node in placed:
                raise DeploymentError(f'node {node!r} is placed on {placed[node]!r} and '
                                      f'{host!r}')
            placed[node] = host
        clean[host] = tuple(on)
    missing = [n for n in nodes if n not in placed]
    if missing:
        raise DeploymentError(f"node(s) {', '.join(missing)} placed on no host")
    return Deployment(clean, discovery, fleet)


def load(path, nodes) -> Deployment:
    try:
        doc = yaml.safe_load(Path(path).read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise DeploymentError(f'cannot read deployment {path}: {exc}') from exc
    try:
        return parse(doc, nodes)
    except DeploymentError as exc:
        raise DeploymentError(f'deployment {path}: {exc}') from exc
