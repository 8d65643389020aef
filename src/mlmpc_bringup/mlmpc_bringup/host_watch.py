"""What the coordinator knows of the hosts, from their agents' beats: plain Python, no ROS.

Every agent (host_agent.py) and the coordinator beat (mlmpc_core.coordination says what a
beat carries); an agent starts its nodes only once it has heard a coordinator of its own
campaign. From the beats the coordinator tells:

- nodes replaced: a process whose PID changed since the last beat that named it (its
  agent restarted it, or a new agent on the host started it); the lifecycle manager
  brings them up again. A process's first PID is not a replacement: the lifecycle
  manager brings up the first nodes in the graph's order;
- a host lost: no beat for `timeout_s` (said once; its return is said as well);
- beats refused: another key or none (counted per host they name); such a host never
  takes part.
"""
from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field


@dataclass
class HostSeen:
    agent: str
    last: float
    pids: dict = field(default_factory=dict)  # process -> the last PID a beat gave it
    lost: bool = False


class HostWatch:
    def __init__(self, hosts: dict[str, list[str]], timeout_s: float):
        """hosts: host -> the node processes the deployment places there."""
        if not timeout_s > 0:
            raise ValueError(f'host_timeout_s must be > 0, got {timeout_s!r}')
        self.hosts = {h: list(p) for h, p in hosts.items()}
        self.timeout_s = float(timeout_s)
        self.seen: dict[str, HostSeen] = {}
        self.refused: Counter = Counter()
        self.events: list[dict] = []  # lost, back, agent: for the coordinator's record

    def beat(self, doc: dict, now: float, wall: float = 0.0) -> list[str]:
        """A verified beat; the processes it shows replaced."""
        host = doc['host']
        if host not in self.hosts:
            return []
        nodes = {p: int(pid) for p, pid in doc['nodes'].items() if p in self.hosts[host]}
        seen = self.seen.get(host)
        if seen is None:
            self.seen[host] = HostSeen(str(doc.get('agent', '')), now, nodes)
            return []
        if seen.lost:
            seen.lost = False
            self.events.append({'host': host, 'event': 'back', 'wall': wall})
        if doc.get('agent') != seen.agent:
            seen.agent = str(doc.get('agent', ''))
            self.events.append({'host': host, 'event': 'new agent', 'wall': wall})
        seen.last = now
        replaced = [p for p, pid in nodes.items() if seen.pids.get(p, pid) != pid]
        seen.pids.update(nodes)
        return replaced

    def refuse(self, host: str) -> int:
        """A beat that did not verify; how many this host has had refused."""
        self.refused[host] += 1
        return self.refused[host]

    def lost(self, now: float, wall: float = 0.0) -> list[str]:
        """Hosts whose beats stopped `timeout_s` ago, each once until it is back."""
        gone = []
        for host, seen in self.seen.items():
            if not seen.lost and now - seen.last > self.timeout_s:
                seen.lost = True
                gone.append(host)
                self.events.append({'host': host, 'event': 'lost', 'wall': wall})
        return gone

    def missing(self) -> list[str]:
        """Hosts not heard from yet."""
        return [h for h in self.hosts if h not in self.seen]

    def report(self) -> dict:
        return {'hosts': {h: {'agent': s.agent, 'pids': s.pids, 'lost': s.lost}
                          for h, s in self.seen.items()},
                'events': list(self.events), 'refused': dict(self.refused)}
