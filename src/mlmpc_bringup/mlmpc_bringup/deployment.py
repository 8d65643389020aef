"""The deployment file: which node runs on which host (`mlmpc-campaign --deployment FILE`).

    hosts:                 # host name -> the nodes it runs
      field: [plant]
      control: [mpc]
      historian: [learner]
    discovery: multicast   # multicast (ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET) or
                           # static (ROS_STATIC_PEERS: every host's address)

    fleet:                 # optional: a fleet of batch units (parse_fleet)
      units: 4

Every node of the graph is placed exactly once (a fleet's nodes go where their role
does); a file with a fleet section only runs the fleet on this host. The launcher itself (its events, the
lifecycle manager, restarts) runs on a host of its own, `launcher`. Without a deployment
everything runs on this host, over loopback. On this machine the hosts are network
namespaces (hosts.py); DDS is told to use UDP only, as between machines that share no
memory.

A host may run no node but serve the OPC UA plant server, started there by its own
command (`field: {serves: opcua}`, `port: 4840` unless given; the gateway, the graph's
`plant`, on another host): such hosts get the first addresses, and the graph starts
once each listens (placement.py).
"""
from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

import yaml

LAUNCHER_HOST = 'launcher'
DISCOVERY = ('multicast', 'static')
SERVES = ('opcua',)  # what a host that runs no node may serve
SERVER_KEYS = ('serves', 'port')
_HOST_NAME = re.compile(r'^[a-z][a-z0-9_]{0,19}$')


class DeploymentError(ValueError):
    pass


@dataclass(frozen=True)
class FleetSpec:
    """The fleet section of a deployment file, or --fleet N on the command line."""
    units: int
    seed: int = 0
    draw: bool = True  # each unit's seed and plant scenario drawn from `seed`
    nodes_per_process: int = 8
    per_unit: dict | None = None  # unit name -> {dotted config key: value}
    warm_start: str | None = None  # a unit's or an earlier fleet's folder to start from


FLEET_KEYS = ('units', 'seed', 'draw', 'nodes_per_process', 'unit_config', 'warm_start')
LEAST = {'units': 1, 'seed': 0, 'nodes_per_process': 1}  # the integer keys' least values


def parse_fleet(doc) -> FleetSpec:
    """The `fleet:` section of a deployment file; ValueError says what is wrong.

        fleet:
          units: 4              # unit_01 .. unit_04
          seed: 0               # draws each unit's seed and plant scenario
          draw: true            # false: the units differ only by unit_config
          nodes_per_process: 8  # nodes of one role that share a process (executor)
          unit_config:          # per unit, dotted config keys, applied last
            unit_02: {seed: 11, reactor.theta_schedule: {1: 0.08, 6: 0.05}}
          warm_start: runs/fleet_a  # every unit starts from the closest unit of that
                                    # fleet (or from that unit, given a unit's folder)
    """
    if not isinstance(doc, dict):
        raise ValueError('fleet: a mapping with the key units')
    unknown = sorted(set(doc) - set(FLEET_KEYS))
    if unknown:
        raise ValueError(f"fleet: unknown key(s) {', '.join(unknown)}; known: "
                         f"{', '.join(FLEET_KEYS)}")
    for key, low in LEAST.items():
        if key not in doc and key != 'units':  # units has no default
            continue
        value = doc.get(key)
        if isinstance(value, bool) or not isinstance(value, int) or value < low:
            raise ValueError(f'fleet.{key} must be an integer >= {low}, got {value!r}')
    if not isinstance(doc.get('draw', True), bool):
        raise ValueError('fleet.draw must be true or false')
    per_unit = doc.get('unit_config') or {}
    if not isinstance(per_unit, dict) or not all(isinstance(v, dict) for v in per_unit.values()):
        raise ValueError('fleet.unit_config maps a unit name to {config key: value}')
    warm = doc.get('warm_start')
    if warm is not None and (not isinstance(warm, str) or not warm):
        raise ValueError('fleet.warm_start is a folder: a unit of an earlier fleet, or the '
                         'fleet (then each unit starts from the closest of its units)')
    given = {k: doc[k] for k in ('seed', 'draw', 'nodes_per_process', 'warm_start') if k in doc}
    return FleetSpec(units=doc['units'], per_unit=per_unit, **given)


@dataclass(frozen=True)
class Server:
    """A host that runs no node of the graph, only a server started by its own command
    (the OPC UA plant server, docs/OPCUA.md): the launcher waits for it to listen."""
    serves: str
    port: int = 4840


def parse_server(host: str, doc) -> Server:
    unknown = sorted(set(doc) - set(SERVER_KEYS))
    if unknown:
        raise DeploymentError(f"host {host!r}: unknown key(s) {', '.join(unknown)}; known: "
                              f"{', '.join(SERVER_KEYS)}")
    if doc.get('serves') not in SERVES:
        raise DeploymentError(f"host {host!r}: serves must be one of {', '.join(SERVES)}, "
                              f"got {doc.get('serves')!r}")
    port = doc.get('port', 4840)
    if isinstance(port, bool) or not isinstance(port, int) or not 1 <= port <= 65535:
        raise DeploymentError(f'host {host!r}: port must be an integer 1-65535, got {port!r}')
    return Server(doc['serves'], port)


@dataclass(frozen=True)
class Deployment:
    hosts: dict  # host -> tuple of node names; {}: all on this host
    discovery: str = 'multicast'
    fleet: FleetSpec | None = None
    serves: dict = field(default_factory=dict)  # host -> Server: runs no node of the graph

    @property
    def placed(self) -> bool:
        return bool(self.hosts)

    def host_of(self, node: str) -> str:
        for host, nodes in self.hosts.items():
            if node in nodes:
                return host
        raise KeyError(node)

    def host_names(self) -> list[str]:
        return [*self.serves, *self.hosts, LAUNCHER_HOST]

    def runs_on(self, host: str) -> tuple:
        """What runs on `host`: its nodes, its server, or the launcher."""
        if host in self.serves:
            return (f'{self.serves[host].serves} server',)
        return self.hosts.get(host, (LAUNCHER_HOST,))

    def host_env(self, environ) -> dict[str, str]:
        """The discovery settings of a process on a host of its own (an agent, the
        coordinator): static peers are the host's to give, in ROS_STATIC_PEERS."""
        if self.discovery == 'static' and not environ.get('ROS_STATIC_PEERS'):
            raise DeploymentError('discovery: static needs ROS_STATIC_PEERS (every other '
                                  "host's address, ';' between them) in the environment")
        env = self.ros_env({})
        env.pop('ROS_STATIC_PEERS', None)
        return env

    def ros_env(self, addresses: dict[str, str]) -> dict[str, str]:
        """The ROS 2 discovery settings every process of the deployment runs with."""
        env = {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET',
               'FASTDDS_BUILTIN_TRANSPORTS': 'UDPv4'}  # hosts share no memory
        if self.discovery == 'static':  # no multicast at all: only the listed peers
            env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
            if addresses:
                env['ROS_STATIC_PEERS'] = ';'.join(addresses[h] for h in self.host_names()
                                                   if h not in self.serves)  # no DDS there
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
    clean, serves = {}, {}
    for host, on in hosts.items():
        if not isinstance(host, str) or not _HOST_NAME.match(host) or host == LAUNCHER_HOST:
            raise DeploymentError(f'host name {host!r}: lower-case letters, digits and _, '
                                  f'at most 20, starting with a letter; not {LAUNCHER_HOST!r}')
        if isinstance(on, dict):
            serves[host] = parse_server(host, on)
            continue
        if not isinstance(on, list) or not on:
            raise DeploymentError(f'host {host!r}: give a list of nodes, or '
                                  '{serves: opcua} for a host that runs no node')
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
    return Deployment(clean, discovery, fleet, serves)


def load(path, nodes) -> Deployment:
    try:
        doc = yaml.safe_load(Path(path).read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise DeploymentError(f'cannot read deployment {path}: {exc}') from exc
    try:
        return parse(doc, nodes)
    except DeploymentError as exc:
        raise DeploymentError(f'deployment {path}: {exc}') from exc
