"""The launcher's lifecycle manager: drives the managed nodes' transitions, as nav2's
lifecycle manager does. A node is named by its id (names.node_id): 'plant', or
'unit_01/plant' in a fleet. A node in a process of its own is called through its
lifecycle services (/NODE/get_state, /NODE/change_state); the nodes of a unit container
through the container's one service (container.py). Which call comes next is decided by
lifecycle_plan.LifecyclePlan; this module only sends the calls and feeds the answers back.

A refused transition comes back from a node's own service as `success: false` with no
reason; the node says why on /diagnostics at once (mlmpc_ros.managed), and that message
is what gets reported. A container's answer carries the same message itself.
"""
from __future__ import annotations

import time
from typing import NamedTuple

from diagnostic_msgs.msg import DiagnosticArray
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetState

from mlmpc_core.answers import AnswerStatus
from mlmpc_interfaces.srv import ChangeNodeState
from mlmpc_ros import diagnostics, names, qos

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


class Answer(NamedTuple):
    success: bool
    state: str  # the state label after the call ('' : the service does not say)
    why: str  # why refused ('' : not said)


class NodeServices:
    """The lifecycle services of a node in a process of its own."""

    def __init__(self, ros, name: str):
        self.ros = ros
        self.clients = (ros.create_client(GetState, f'/{name}/get_state'),
                        ros.create_client(ChangeState, f'/{name}/change_state'))

    def ready(self) -> bool:
        return all(c.service_is_ready() for c in self.clients)

    def call(self, _name: str, call: str):
        """(future, answer): answer(result) -> Answer."""
        get_state, change_state = self.clients
        if call == 'get_state':
            return (get_state.call_async(GetState.Request()),
                    lambda res: Answer(True, res.current_state.label, ''))
        req = ChangeState.Request()
        req.transition.id = TRANSITION_IDS[call]
        return change_state.call_async(req), lambda res: Answer(bool(res.success), '', '')

    def destroy(self) -> None:
        for client in self.clients:
            self.ros.destroy_client(client)


class ContainerService:
    """The one lifecycle service of a unit container, for every node it hosts."""

    def __init__(self, ros, process: str):
        self.ros = ros
        self.client = ros.create_client(ChangeNodeState, names.container_service(process),
                                        qos_profile=qos.CONTAINER_CALLS)

    def ready(self) -> bool:
        return self.client.service_is_ready()

    def call(self, name: str, call: str):
        req = ChangeNodeState.Request(node=name, transition=(
            ChangeNodeState.Request.GET_STATE if call == 'get_state' else TRANSITION_IDS[call]))
        return self.client.call_async(req), \
            lambda res: Answer(res.status == AnswerStatus.ACCEPTED, res.state, res.reason)

    def destroy(self) -> None:
        self.ros.destroy_client(self.client)


REASON_WAIT_S = 1.0


class TransitionFailed(RuntimeError):
    def __init__(self, node: str, reason: str):
        super().__init__(f'node {node!r}: {reason}')
        self.node, self.reason = node, reason


class LifecycleManager:
    """While every node is active, nothing of it is left in the launcher's wait set: its
    lifecycle clients and /diagnostics subscriptions are made when a node needs bringing
    up (at launch, after a restart, at shutdown) and destroyed once all are active
    again."""

    def __init__(self, ros_node, order, notify, *, hosted_by: dict | None = None,
                 wait_s: float | None = None, call_s: float = 2.0, gate=None):
        """hosted_by: {node: the unit container process that hosts it} (a node not in it
        runs in a process of its own). wait_s: how long a node may take to come up;
        default 60 s, and 1 s per node of a larger graph (a fleet's discovery and
        configures take longer)."""
        self.ros, self.notify = ros_node, notify
        self.hosted_by = dict(hosted_by or {})
        wait_s = max(60.0, 1.0 * len(order)) if wait_s is None else wait_s
        self.plan = LifecyclePlan(order, time.monotonic(), wait_s=wait_s, call_s=call_s,
                                  gate=gate)
        self.links: dict = {}  # process (or node) -> its lifecycle service(s), while needed
        self.watching: dict = {}  # unit -> its /diagnostics subscription, while needed
        self.in_flight: dict = {}  # node -> the future of its last call
        self.announced = False
        self.replaced: set = set()  # restarted nodes not yet active again
        self.why: dict[str, str] = {}  # node -> the last failure it put on /diagnostics
        self.failed_at: dict[str, float] = {}
        self._watch(order)

    def _key(self, name: str) -> str:
        return self.hosted_by.get(name, name)

    def _link(self, name: str):
        key = self._key(name)
        if key not in self.links:
            self.links[key] = (ContainerService(self.ros, key) if name in self.hosted_by
                               else NodeServices(self.ros, name))
        return self.links[key]

    def _watch(self, names_) -> None:
        """Clients for these nodes, and the /diagnostics of their units (a refused
        transition's reason)."""
        for name in names_:
            self._link(name)
            unit = name.rpartition('/')[0]
            if unit not in self.watching:
                self.watching[unit] = self.ros.create_subscription(
                    DiagnosticArray, names.in_unit(names.DIAGNOSTICS, unit),
                    self._on_diagnostics, diagnostics.QOS)

    def _park(self) -> None:
        """Every node active and no call left in flight: drop the clients and the
        subscriptions until a node needs them again."""
        for link in self.links.values():
            link.destroy()
        for sub in self.watching.values():
            self.ros.destroy_subscription(sub)
        self.links, self.watching, self.in_flight = {}, {}, {}

    def _renew(self, names_) -> None:
        """New clients for the processes of these nodes (the old ones may hold a dead
        server)."""
        for key in {self._key(n) for n in names_}:
            link = self.links.pop(key, None)
            if link is not None:
                link.destroy()
        self._watch(names_)
        for name in names_:
            self.in_flight.pop(name, None)

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            node = status.name.removesuffix(': health')
            if node in self.plan.nodes and ' failed: ' in status.message:
                self.why[node] = status.message

    # --- bring up ------------------------------------------------------------------------
    def restarted(self, names_: list[str]) -> None:
        """A replacement process of these nodes: through the same transitions, at once."""
        self._renew(names_)
        for name in names_:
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
        if self.links and self.plan.all_active() \
                and all(f.done() for f in self.in_flight.values()):
            self._park()

    def _ready(self, name: str) -> bool:
        return self._link(name).ready()

    def _send(self, requests) -> None:
        for r in requests:
            last = self.in_flight.get(r.node)
            if last is not None and not last.done() and r.node in self.replaced:
                # given up on: a replaced node's old services may have taken it, so
                # through new clients (at launch there are none, and new clients would
                # only restart the discovery a large fleet is still busy with)
                self._renew([r.node])
            future, answer = self._link(r.node).call(r.node, r.call)
            future.add_done_callback(
                lambda f, name=r.node, call=r.call, answer=answer:
                self._on_answer(name, call, f, answer))
            self.in_flight[r.node] = future

    def _on_answer(self, name: str, call: str, future, answer) -> None:
        res = future.result()
        if res is None:
            return
        success, state, why = answer(res)
        now = time.monotonic()
        if why:
            self.why[name] = why
        if call == 'get_state':
            if success:
                self._send(self.plan.state_answer(name, state, now))
            return
        if not success:
            self.failed_at[name] = now
        self._send(self.plan.transition_answer(name, call, success, now))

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
            deadline = time.monotonic() + timeout_s
            if not self._ready(name):
                done[name] = False
                continue
            state = self._call(executor, name, 'get_state', deadline)
            transition = SHUTDOWN.get(state.state) if state and state.success else None
            if transition is None:
                done[name] = state is not None and state.state == 'finalized'
                continue
            res = self._call(executor, name, transition, deadline)
            done[name] = res is not None and res.success
        return done

    def _call(self, executor, name: str, call: str, deadline: float):
        """The Answer to one call, or None if unanswered by the deadline."""
        future, answer = self._link(name).call(name, call)
        while not future.done() and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        res = future.result() if future.done() else None
        return None if res is None else answer(res)
