"""Which lifecycle transition the launcher asks of which node next: plain Python, no ROS.

The launcher brings its managed nodes to `active` as nav2's lifecycle manager does:
each node's state is asked first (a node may already be further), then `configure`
and `activate` are requested, one call at a time per node. Nodes are configured as soon
as their services are up; at launch, once every node is configured, they are activated
in the plan's order (plant, MPC, learner: the learner starts the campaign on activation,
so the others must be taking part by then). A node added later (a respawned one) is
brought up on its own, at once.

A call unanswered after `call_s` is sent again as get_state (in case a transition went
through; the launcher sends it through a new client: a replaced node's old services can
linger in discovery and take a request into the void). A transition that fails, or a node
not brought up within `wait_s` of its start, leads to FAILED with the reason; the launcher
reports it.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from enum import Enum

from mlmpc_ros.names import node_id

# Transition the launcher requests from each primary state on the way to active.
TOWARDS_ACTIVE = {'unconfigured': 'configure', 'inactive': 'activate'}
# ... and on the way down, at the end of a campaign (lifecycle_msgs names).
SHUTDOWN = {'unconfigured': 'unconfigured_shutdown', 'inactive': 'inactive_shutdown',
            'active': 'active_shutdown'}


class Stage(Enum):
    WAITING = 'waiting'      # its lifecycle services are not up yet
    ASKING = 'asking'        # get_state in flight
    CALLING = 'calling'      # a transition in flight
    HELD = 'held'            # inactive, waiting for the nodes before it to be active
    ACTIVE = 'active'
    FAILED = 'failed'


@dataclass
class Request:
    node: str
    call: str  # 'get_state' or a transition label ('configure', 'activate')


@dataclass
class NodeBringUp:
    name: str
    since: float
    ordered: bool  # activated only after the nodes before it in the plan
    stage: Stage = Stage.WAITING
    call: str = ''
    sent_at: float = 0.0
    reason: str = ''
    history: list = field(default_factory=list)  # (transition, ok)


class LifecyclePlan:
    def __init__(self, order, now: float, *, wait_s: float = 60.0, call_s: float = 2.0,
                 gate=None):
        """gate(name) -> bool: a further condition for activating a node at launch (a
        fleet starts its units one after the other: campaign.run_graph)."""
        self.order = list(order)
        self.gate = gate
        self.wait_s, self.call_s = float(wait_s), float(call_s)
        self.nodes = {name: NodeBringUp(name, now, ordered=True) for name in self.order}
        self._index = {name: i for i, name in enumerate(self.order)}

    def add(self, name: str, now: float) -> None:
        """A (re)started node: brought up from whatever state it reports, not held back."""
        self.nodes[name] = NodeBringUp(name, now, ordered=False)

    # --- what to ask now -------------------------------------------------------------
    def requests(self, now: float, services_ready) -> list[Request]:
        """services_ready(name) -> bool. The calls to send now."""
        out = []
        front = None  # where activation stands, worked out once for all the held nodes
        for n in self.nodes.values():
            if n.stage == Stage.WAITING:
                if services_ready(n.name):
                    out.append(self._send(n, 'get_state', Stage.ASKING, now))
                elif now - n.since > self.wait_s:
                    self._fail(n, f'its lifecycle services were not up after {self.wait_s:g} s')
            elif n.stage in (Stage.ASKING, Stage.CALLING) and now - n.sent_at > self.call_s:
                if now - n.since > self.wait_s:
                    self._fail(n, f'{n.call} unanswered, and not active after '
                               f'{self.wait_s:g} s')
                else:  # it may have gone through: ask where the node is
                    out.append(self._send(n, 'get_state', Stage.ASKING, now))
            elif n.stage == Stage.HELD:
                front = front or self._front()
                if self._may_activate(n, front):
                    out.append(self._send(n, 'activate', Stage.CALLING, now))
        return out

    def _send(self, n: NodeBringUp, call: str, stage: Stage, now: float) -> Request:
        n.stage, n.call, n.sent_at = stage, call, now
        return Request(n.name, call)

    def _configured(self, n: NodeBringUp) -> bool:
        return n.stage in (Stage.HELD, Stage.ACTIVE) or (n.stage == Stage.CALLING
                                                          and n.call == 'activate')

    def _front(self) -> tuple[set, int]:
        """(the launch nodes not configured yet, the place in the order of the first one
        not active). O(nodes), worked out once per poll: once per held node it would be
        O(nodes^2) a poll, 37,000 checks for a fleet of 192 nodes, which kept the
        launcher too busy to take its calls' answers."""
        unconfigured = {name for name in self.order if not self._configured(self.nodes[name])}
        first = next((i for i, name in enumerate(self.order)
                      if self.nodes[name].stage != Stage.ACTIVE), len(self.order))
        return unconfigured, first

    def _may_activate(self, n: NodeBringUp, front: tuple | None = None) -> bool:
        """front: _front(), as it stood before any activate of this poll was sent (one
        sent moves nothing after it forward)."""
        if not n.ordered:
            return True
        unconfigured, first = front or self._front()
        # every node configured first: a configure (reading the config, building the
        # QP) is seconds of CPU in a fleet's containers, and must not overlap the first
        # batches of the units activated before it
        if not unconfigured <= {n.name}:
            return False
        # in order: every node before it active
        return self._index[n.name] == first and (self.gate is None or self.gate(n.name))

    # --- what came back --------------------------------------------------------------
    def state_answer(self, name: str, state: str, now: float) -> list[Request]:
        """The node's primary state label ('unconfigured', 'inactive', 'active', ...)."""
        n = self.nodes[name]
        if n.stage != Stage.ASKING:
            return []
        if state == 'active':
            n.stage = Stage.ACTIVE
            return []
        transition = TOWARDS_ACTIVE.get(state)
        if transition is None:
            self._fail(n, f'it is {state!r}, from where it cannot be brought to active')
            return []
        return self._next(n, transition, now)

    def transition_answer(self, name: str, transition: str, ok: bool, now: float,
                          reason: str = '') -> list[Request]:
        n = self.nodes[name]
        if n.stage != Stage.CALLING or n.call != transition:
            return []  # an answer to a call given up on
        n.history.append((transition, ok))
        if not ok:
            self._fail(n, f'{transition} failed' + (f': {reason}' if reason else ''))
            return []
        if transition == 'activate':
            n.stage = Stage.ACTIVE
            return []
        return self._next(n, 'activate', now)

    def _next(self, n: NodeBringUp, transition: str, now: float) -> list[Request]:
        """Request `transition`; an activate waits (HELD) for the nodes before it."""
        if transition == 'activate' and not self._may_activate(n):
            n.stage = Stage.HELD
            return []
        return [self._send(n, transition, Stage.CALLING, now)]

    def _fail(self, n: NodeBringUp, reason: str) -> None:
        n.stage, n.reason = Stage.FAILED, reason

    # --- where it stands -------------------------------------------------------------
    def failed(self) -> list[NodeBringUp]:
        return [n for n in self.nodes.values() if n.stage == Stage.FAILED]

    def all_active(self) -> bool:
        return all(n.stage == Stage.ACTIVE for n in self.nodes.values())

    def stage(self, name: str) -> Stage:
        return self.nodes[name].stage


class UnitsInTurn:
    """A gate (LifecyclePlan's) for a fleet: its units go into operation one after the
    other. A unit's learner, which starts its campaign on activation, is activated once
    the unit before it has started a batch or ended (`started(unit)`), or `wait_s` after
    it was first asked. Otherwise every unit's start-up (model push, the QP tables, the
    first batch log) lands on the same few hundred ms of CPU, and the units already
    running miss samples under it."""

    def __init__(self, units, started, *, wait_s: float = 10.0, clock=None):
        self.started, self.wait_s = started, float(wait_s)
        self.clock = clock or time.monotonic
        self.before = {node_id('learner', b): a for a, b in zip(units, list(units)[1:])}
        self.since: dict[str, float] = {}

    def __call__(self, node_name: str) -> bool:
        prev = self.before.get(node_name)
        if prev is None:
            return True
        waited = self.clock() - self.since.setdefault(node_name, self.clock())
        return self.started(prev) or waited > self.wait_s
