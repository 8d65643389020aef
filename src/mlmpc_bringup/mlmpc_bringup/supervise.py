"""The supervision of a set of children (processes.Children): which dead child is started
again, when, and which is given up on (respawn.RestartPolicy). The one place the
restart policy is applied, for the processes of a host (host_nodes.HostNodes: the single
launcher's and a host agent's alike); what a restart means for the graph (records,
events, lifecycle) is left to the caller."""
from __future__ import annotations

import time
from datetime import datetime, timezone

from mlmpc_ros import names

from .respawn import CONFIG_ERROR_EXIT, GiveUp, RestartPolicy

BACKOFF_S = (0.5, 1.0, 2.0)


class NotRestarted(RuntimeError):
    """A supervised child died and is not started again; the message says why, with the
    tail of its log. config_error: it exited with the code of a bad config or parameter."""

    def __init__(self, message: str, config_error: bool = False):
        super().__init__(message)
        self.config_error = config_error


class Supervisor:
    def __init__(self, children, supervised, notify, *, respawn: bool = True,
                 max_restarts: int = 3, backoff_s=BACKOFF_S, done_on_zero: bool = False):
        """supervised: the names of the children under the policy (others are the
        caller's: `poll` hands their ends back). done_on_zero: a child that exits 0 has
        finished (a node finalized by its lifecycle manager), and is not started again."""
        self.children, self.notify = children, notify
        self.respawn, self.done_on_zero = respawn, done_on_zero
        self.policies = {n: RestartPolicy(max_restarts, backoff_s) for n in supervised}
        self.pending: dict[str, dict] = {}  # child -> its death, while it backs off
        self.finished: set = set()

    def poll(self, now: float, at_death=None) -> tuple[list, list]:
        """Act on the children that ended and the restarts now due. Returns (restarted,
        others): restarted as (name, record) with record: exit_code, pid_old, restart,
        died_at_wall, pid_new, restarted_at_wall and what at_death(name) gave when it
        died; others: (name, pid, code) of children not supervised here. Raises
        NotRestarted for a supervised child that is given up on."""
        others = []
        for name, pid, code in self.children.exited():
            if name not in self.policies:
                others.append((name, pid, code))
                continue
            if code == 0 and self.done_on_zero:
                self.finished.add(name)
                self.notify(f'node {name!r} (pid {pid}) finished')
                continue
            tail = self.children.log(name, tail=20)
            what = f'node {name!r}' if name in names.ROLES else f'process {name!r}'
            if not self.respawn:
                raise NotRestarted(f'{what} (pid {pid}) exited with code {code}:\n{tail}')
            decision = self.policies[name].on_exit(code, now)
            if isinstance(decision, GiveUp):
                raise NotRestarted(f'{what} (pid {pid}) exited with code {code}: '
                                   f'{decision.reason}; not restarted:\n{tail}',
                                   config_error=code == CONFIG_ERROR_EXIT)
            self.notify(f'{what} (pid {pid}) exited with code {code}: restarting in '
                        f'{decision.delay_s:g} s (restart {decision.restart} of '
                        f'{decision.limit})')
            self.pending[name] = {'exit_code': code, 'pid_old': pid,
                                  'restart': decision.restart, 'died_at_wall': time.time(),
                                  **(at_death(name) if at_death else {})}
        restarted = []
        for name in [n for n in self.pending if self.policies[n].due(now)]:
            record = self.pending.pop(name)
            child = self.children.restart(name, banner=f'restart {record["restart"]} at '
                                                       f'{wall_iso(time.time())}')
            self.policies[name].restarted(now)
            record.update(pid_new=child.pid, restarted_at_wall=time.time())
            restarted.append((name, record))
        return restarted, others

    def all_finished(self) -> bool:
        return self.finished == set(self.policies)


def wall_iso(t: float) -> str:
    return datetime.fromtimestamp(t, timezone.utc).isoformat(timespec='milliseconds')
