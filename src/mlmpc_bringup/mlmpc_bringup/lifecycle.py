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
    def __init__(self, ros_node, order, notify, *, wait_s: float = 60.0,
                 call_s: float = 2.0):
        self.ros, self.notify = ros_node, notify
        self.plan = LifecyclePlan(order, time.monotonic(), wait_s=wait_s, call_s=call_s)
        self.clients = {name: self._clients(name) for name in order}
        self.in_flight: dict = {}  # node -> the future of its last call
        self.announced = False
        self.replaced: set = set()  # restarted nodes not yet active again
        self.why: dict[str, str] = {}  # node -> the last failure it put on /diagnostics
        self.failed_at: dict[str, float] = {}
        for unit in sorted({name.rpartition('/')[0] for name in order}):  # a fleet's units
            topic = names.in_unit(names.DIAGNOSTICS, unit)
            ros_node.create_subscription(DiagnosticArray, topic, self._on_diagnostics,
                                         diagnostics.QOS)

    def _clients(self, name: str):
        return (self.ros.create_client(GetState, f'/{name}/get_state'),
                self.ros.create_client(ChangeState, f'/{name}/change_state'))

    def _renew_clients(self, name: str) -> None:
        for client in self.clients[name]:
            self.ros.destroy_client(client)
        self.clients[name] = self._clients(name)
        self.in_flight.pop(name, None)

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            node = status.name.removesuffix(': health')
            if node in self.clients and ' failed: ' in status.message:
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

    def _ready(self, name: str) -> bool:
        get_state, change_state = self.clients[name]
        return get_state.service_is_ready() and change_state.service_is_ready()

    def _send(self, requests) -> None:
        for r in requests:
            last = self.in_flight.get(r.node)
            if last is not None and not last.done():  # given up on: through new clients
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
        for name in reversed(list(self.clients)):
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
