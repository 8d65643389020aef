"""The launcher's lifecycle manager: drives the managed nodes' transitions over their
lifecycle services (/NODE/get_state, /NODE/change_state), as nav2's lifecycle manager
does. A node is named by its id (names.node_id): 'plant', or 'unit_01/plant' in a
fleet. Which call comes next is decided by lifecycle_plan.LifecyclePlan; this module
only sends the calls and feeds the answers back.

A refused transition comes back as `success: false` with no reason; the node says why
on /diagnostics at once (mlmpc_ros.managed), and that message is what gets reported.
"""
from __future__ import annotations

import time

from diagnostic_msgs.msg import DiagnosticArray
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetState

from mlmpc_ros import diagnostics, names

from .lifecycle_plan import SHUTDOWN, LifecyclePlan, Stage

TRANSITION_IDS = {
    'configure': Transition.TRANSITION_CONFIGURE,
    'activate': Transition.TRANSITION_ACTIVATE,
    'deactivate': Transition.TRANSITION_DEACTIVATE,
    'cleanup': Transition.TRANSITION_CLEANUP,
    'unconfigured_shutdown': Transition.TRANSITION_UNCONFIGURED_SHUTDOWN,
    'inactive_shutdown': Transition.TRANSITION_INACTIVE_SHUTDOWN,
    'active_shutdown': Transition.TRANSITION_ACTIVE_SHUTDOWN,
}


REASON_WAIT_S = 1.0


class TransitionFailed(RuntimeError):
    def __init__(self, node: str, reason: str):
        super().__init__(f'node {node!r}: {reason}')
        self.node, self.reason = node, reason


class LifecycleManager:
    """While every node is active, nothing of it is left in the launcher's wait set: its
    lifecycle clients and /diagnostics subscriptions are made when a node needs bringing
    up (at launch, after a restart, at shutdown) and destroyed once all are active
    again; in a fleet of 64 units they would be some 400 entities that every wake-up of
    the launcher's executor walks through."""

    def __init__(self, ros_node, order, notify, *, wait_s: float | None = None,
                 call_s: float = 2.0, gate=None):
        """wait_s: how long a node may take to come up; default 60 s, and 1 s per node
        of a larger graph (a fleet's discovery and configures take longer)."""
        self.ros, self.notify = ros_node, notify
        wait_s = max(60.0, 1.0 * len(order)) if wait_s is None else wait_s
        self.plan = LifecyclePlan(order, time.monotonic(), wait_s=wait_s, call_s=call_s,
                                  gate=gate)
        self.clients: dict = {}  # node -> (get_state, change_state), while needed
        self.watching: dict = {}  # unit -> its /diagnostics subscription, while needed
        self.in_flight: dict = {}  # node -> the future of its last call
        self.announced = False
        self.replaced: set = set()  # restarted nodes not yet active again
        self.why: dict[str, str] = {}  # node -> the last failure it put on /diagnostics
        self.failed_at: dict[str, float] = {}
        self._watch(order)

    def _watch(self, names_) -> None:
        """Clients for these nodes, and the /diagnostics of their units (a refused
        transition's reason)."""
        for name in names_:
            if name not in self.clients:
                self.clients[name] = self._clients(name)
            unit = name.rpartition('/')[0]
            if unit not in self.watching:
                self.watching[unit] = self.ros.create_subscription(
                    DiagnosticArray, names.in_unit(names.DIAGNOSTICS, unit),
                    self._on_diagnostics, diagnostics.QOS)

    def _park(self) -> None:
        """Every node active and no call left in flight: drop the clients and the
        subscriptions until a node needs them again."""
        for pair in self.clients.values():
            for client in pair:
                self.ros.destroy_client(client)
        for sub in self.watching.values():
            self.ros.destroy_subscription(sub)
        self.clients, self.watching, self.in_flight = {}, {}, {}

    def _clients(self, name: str):
        return (self.ros.create_client(GetState, f'/{name}/get_state'),
                self.ros.create_client(ChangeState, f'/{name}/change_state'))

    def _renew_clients(self, name: str) -> None:
        for client in self.clients.pop(name, ()):
            self.ros.destroy_client(client)
        self._watch([name])
        self.in_flight.pop(name, None)

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            node = status.name.removesuffix(': health')
            if node in self.plan.nodes and ' failed: ' in status.message:
                self.why[node] = status.message

    # --- bring up ------------------------------------------------------------------------
    def restarted(self, name: str) -> None:
        """A replacement process of `name`: through the same transitions, at once."""
        self._renew_clients(name)
        self.why.pop(name, None)
        self.failed_at.pop(name, None)
        self.replaced.add(name)
        self.plan.add(name, time.monotonic())

    def poll(self) -> None:
        """Send what the plan asks for now; raise TransitionFailed for a node that failed."""
        now = time.monotonic()
        self._send(self.plan.requests(now, self._ready))
        for n in self.plan.failed():
            # a refused transition: the node's own reason is on /diagnostics, sent just
            # before its answer; give it a moment to arrive
            if n.name in self.why or now - self.failed_at.get(n.name, 0.0) > REASON_WAIT_S:
                raise TransitionFailed(n.name, self.why.get(n.name) or n.reason)
        if not self.announced and self.plan.all_active():
            self.announced = True
            self.notify('nodes active: ' + ', '.join(self.plan.order))
        for name in [n for n in self.replaced if self.plan.stage(n) == Stage.ACTIVE]:
            self.replaced.discard(name)
            self.notify(f'node {name!r} active again')
        if self.clients and self.plan.all_active() \
                and all(f.done() for f in self.in_flight.values()):
            self._park()

    def _ready(self, name: str) -> bool:
        get_state, change_state = self.clients[name]
        return get_state.service_is_ready() and change_state.service_is_ready()

    def _send(self, requests) -> None:
        for r in requests:
            last = self.in_flight.get(r.node)
            if last is not None and not last.done() and r.node in self.replaced:
                # given up on: a replaced node's old services may have taken it, so
                # through new clients (at launch there are none, and new clients would
                # only restart the discovery a large fleet is still busy with)
                self._renew_clients(r.node)
            get_state, change_state = self.clients[r.node]
            if r.call == 'get_state':
                future = get_state.call_async(GetState.Request())
                future.add_done_callback(lambda f, name=r.node: self._on_state(name, f))
            else:
                req = ChangeState.Request()
                req.transition.id = TRANSITION_IDS[r.call]
                future = change_state.call_async(req)
                future.add_done_callback(
                    lambda f, name=r.node, call=r.call: self._on_transition(name, call, f))
            self.in_flight[r.node] = future

    def _on_state(self, name: str, future) -> None:
        res = future.result()
        if res is not None:
            self._send(self.plan.state_answer(name, res.current_state.label,
                                              time.monotonic()))

    def _on_transition(self, name: str, call: str, future) -> None:
        res = future.result()
        if res is None:
            return
        now = time.monotonic()
        if not res.success:
            self.failed_at[name] = now
        self._send(self.plan.transition_answer(name, call, bool(res.success), now))

    # --- shut down ------------------------------------------------------------------------
    def shutdown(self, executor, timeout_s: float = 3.0) -> dict[str, bool]:
        """Every node to finalized, in the reverse order (the learner first, so it stops
        supervising before the graph goes); {node: True if it answered success}."""
        done: dict[str, bool] = {}
        order = list(reversed(self.plan.order))
        self._watch(order)
        deadline = time.monotonic() + timeout_s  # new clients: discovery first
        while not all(self._ready(n) for n in order) and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        for name in order:
            get_state, change_state = self.clients[name]
            deadline = time.monotonic() + timeout_s
            if not self._ready(name):
                done[name] = False
                continue
            state = self._call(executor, get_state, GetState.Request(), deadline)
            transition = SHUTDOWN.get(state.current_state.label) if state else None
            if transition is None:
                done[name] = state is not None and state.current_state.label == 'finalized'
                continue
            req = ChangeState.Request()
            req.transition.id = TRANSITION_IDS[transition]
            res = self._call(executor, change_state, req, deadline)
            done[name] = bool(res is not None and res.success)
        return done

    @staticmethod
    def _call(executor, client, request, deadline: float):
        future = client.call_async(request)
        while not future.done() and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        return future.result() if future.done() else None
