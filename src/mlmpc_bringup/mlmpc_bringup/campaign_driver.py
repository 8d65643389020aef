"""The coordination side of a campaign (CampaignDriver): it starts no process. It brings
every node of the graph to active over DDS (lifecycle.py; a fleet's units in turn), brings
a replaced process's nodes up again, ends the campaign once every unit's learner has,
gives up after the campaign's time, and shuts every node down through its lifecycle.

The coordinator (coordinator.py) learns of a replaced process from its agent's beats; the
single launcher (campaign.run_graph), which also holds every host's processes
(host_nodes.HostNodes), from its own restarts. The driver is the same in both.
"""
from __future__ import annotations

from enum import Enum

from mlmpc_ros import names

from .layout import GraphProcess
from .lifecycle import LifecycleManager, TransitionFailed
from .lifecycle_plan import UnitsInTurn


class CampaignFailed(RuntimeError):
    """exit_code: 1, or 2 when a node refused a lifecycle transition (its config, key
    or parameters are wrong: running again unchanged would only repeat it)."""

    def __init__(self, message: str, exit_code: int = 1):
        super().__init__(message)
        self.exit_code = exit_code


class DriverState(Enum):
    BRINGING_UP = 'bringing up'  # a node on its way to active (at launch, or replaced)
    RUNNING = 'running'          # every node active
    DONE = 'done'                # every unit's learner has ended its campaign
    SHUT_DOWN = 'shut down'      # every node taken down through its lifecycle


def default_timeout_s(n_batches: list[int]) -> float:
    """2 min plus 1 min per batch, times half the units (lockstep units share the
    cores)."""
    return 120.0 + 60.0 * max(n_batches) * max(1.0, len(n_batches) / 2)


class CampaignDriver:
    def __init__(self, node, followers: dict, procs: list[GraphProcess], notify, *,
                 started: float, timeout_s: float | None = None,
                 node_log=lambda _node: '', late=lambda: ''):
        """followers: unit name -> unit_follower.UnitFollower, in the units' order;
        procs: every process of the graph (layout.layout); started: the campaign's start
        (time.monotonic). node_log(node): what to add to a refused transition's report
        (where its log is); late(): what to add when the campaign is not done in time."""
        self.followers = followers
        self.procs = {p.name: p for p in procs}
        self.node_log, self.late = node_log, late
        self.timeout_s = (default_timeout_s([f.n_batches for f in followers.values()])
                          if timeout_s is None else timeout_s)
        self.started = started
        in_turn = UnitsInTurn(list(followers), lambda u: bool(followers[u].current['batch']
                                                              or followers[u].done))
        self.lifecycle = LifecycleManager(
            node, [i for role in names.ROLES for p in procs if p.role == role
                   for i in p.node_ids()], notify, gate=in_turn,
            hosted_by={i: p.name for p in procs if p.container for i in p.node_ids()})
        self.shut_down = False

    @property
    def state(self) -> DriverState:
        if self.shut_down:
            return DriverState.SHUT_DOWN
        if all(f.done for f in self.followers.values()):
            return DriverState.DONE
        if self.lifecycle.plan.all_active():
            return DriverState.RUNNING
        return DriverState.BRINGING_UP

    def restarted(self, processes) -> None:
        """These processes (names) were started again: their nodes through the same
        transitions, at once."""
        self.lifecycle.restarted([i for p in dict.fromkeys(processes)
                                  for i in self.procs[p].node_ids()])

    def poll(self, now: float) -> DriverState:
        """Send the lifecycle calls due now. Raises CampaignFailed for a node that refused
        a transition (exit code 2) or a campaign not done `timeout_s` after it started."""
        try:
            self.lifecycle.poll()
        except TransitionFailed as exc:
            raise CampaignFailed(f'{exc}; the campaign is stopped{self.node_log(exc.node)}',
                                 exit_code=2) from exc
        if now - self.started > self.timeout_s:
            raise CampaignFailed(f'campaign not done after {self.timeout_s:.0f} s; '
                                 f'{self.late()}')
        return self.state

    def shutdown(self, executor) -> dict[str, bool]:
        """Every node to finalized (lifecycle.LifecycleManager.shutdown)."""
        done = self.lifecycle.shutdown(executor)
        self.shut_down = True
        return done

    def outcome(self) -> dict:
        """Per unit: its learner's CAMPAIGN_DONE detail and the restarts of this run."""
        return {name: {**f.done, 'restarts': f.restarts[f.earlier:]}
                for name, f in self.followers.items()}
