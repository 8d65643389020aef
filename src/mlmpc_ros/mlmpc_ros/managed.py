"""Managed (lifecycle) nodes: the common part of the plant, MPC and learner.

The states are ROS 2's (rclpy.lifecycle):
- constructed -> unconfigured: parameters declared, nothing read; /diagnostics already
  reports the node (WARN 'unconfigured').
- configure: read and check the config, the key and the parameters, build the core
  objects and the node's topics and services. Anything wrong: the transition FAILS, the
  node stays unconfigured with nothing built, and the reason goes out at once on
  /diagnostics (ERROR '<transition> failed: <reason>') and in the log.
- activate: the node takes part in batches. deactivate: it leaves the batch safely
  (each node says how in its `deactivate`). cleanup: everything configure built is
  destroyed, so configure can run again (e.g. after the config file was fixed).
- shutdown (from any state, also on SIGINT/SIGTERM): leave the batch, close, finalized;
  `run_node` then ends the process with exit code 0.

A subclass implements configure() (raise to refuse), activate(), deactivate(),
cleanup() for its own state, and health_values() for its /diagnostics values.
"""
from __future__ import annotations

from lifecycle_msgs.msg import Transition
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.lifecycle import LifecycleNode, TransitionCallbackReturn
from rclpy.publisher import Publisher
from rclpy.service import Service
from rclpy.client import Client
from rclpy.subscription import Subscription
from rclpy.timer import Timer

from mlmpc_core import health
from mlmpc_ros import names
from mlmpc_ros.diagnostics import DiagnosticsPublisher
from mlmpc_ros.params import declare, declare_auth_params, declare_config_params

RCLError = _rclpy.RCLError
FAILURE = TransitionCallbackReturn.FAILURE
SUCCESS = TransitionCallbackReturn.SUCCESS
# transition id (lifecycle_msgs/Transition) -> the primary state it leads to
GOAL_STATE = {Transition.TRANSITION_CONFIGURE: 'inactive',
              Transition.TRANSITION_CLEANUP: 'unconfigured',
              Transition.TRANSITION_ACTIVATE: 'active',
              Transition.TRANSITION_DEACTIVATE: 'inactive',
              Transition.TRANSITION_UNCONFIGURED_SHUTDOWN: 'finalized',
              Transition.TRANSITION_INACTIVE_SHUTDOWN: 'finalized',
              Transition.TRANSITION_ACTIVE_SHUTDOWN: 'finalized'}


def _in_unit(create):
    """LifecycleNode's create_<entity>(kind, name, ...) with the name in the node's unit,
    the entity tracked (destroyed at cleanup when built while configured)."""
    def create_in_unit(self, kind, name, *args, **kwargs):
        return self._track(create(self, kind, names.in_unit(name, self.unit), *args, **kwargs))
    create_in_unit.__name__ = create.__name__
    return create_in_unit


class ManagedNode(LifecycleNode):
    _owned: list | None = None  # entities built while configured; None: not tracking

    def __init__(self, name: str, role: str, **node_options):
        """node_options: rclpy Node options, e.g. `namespace='/unit_01'` (a fleet's unit:
        every graph name then lands in it, names.in_unit) and `cli_args` (a node hosted
        in a container process with others)."""
        super().__init__(name, **node_options)
        self.role = role
        self.active = False
        self.configured = False
        self.shutting_down = False  # the process ends: a deactivate says nothing to peers
        self.failure = ''  # why the last transition failed ('' : none did)
        declare(self, 'autostart', False, 'configure and activate at start-up (no lifecycle '
                'manager); a failed configure then ends the process with code 2',
                read_only=True)
        declare_config_params(self)
        declare_auth_params(self)
        self.diagnostics = DiagnosticsPublisher(self, role, self._health, self._alarm)

    # --- what a subclass provides ----------------------------------------------------
    def configure(self) -> None:
        raise NotImplementedError

    def activate(self) -> None:
        pass

    def deactivate(self) -> None:
        pass

    def cleanup(self) -> None:
        pass

    def health_values(self) -> dict:
        return {}

    # --- lifecycle callbacks -----------------------------------------------------------
    # Private rclpy API, kept on purpose: rclpy (jazzy, rclpy/lifecycle/node.py) runs every
    # transition, from its change_state service and from the public trigger_*(), through
    # the name-mangled LifecycleNodeMixin.__change_state, which raises RCLError out of the
    # service callback for a transition the state does not have; there is no public hook
    # to answer that, nor a public getter of the current state (`_state_machine`, read
    # by lifecycle_state below). Missing upstream: a `current_state` property and a way to
    # refuse an invalid transition from the service without raising.
    def _LifecycleNodeMixin__change_state(self, transition_id: int):
        """rclpy's transition step, for a transition the current state does not have
        (a request that came twice, one of them late): rclpy raises that out of the
        change_state service and ends the process. Here it is answered: success if the
        node already is where the transition leads (the first request got it there),
        refused otherwise."""
        try:
            return super()._LifecycleNodeMixin__change_state(transition_id)
        except RCLError as exc:
            if 'not registered' not in str(exc):  # rcl's only sign of it: its error text
                raise
        state = self.lifecycle_state
        done = GOAL_STATE.get(transition_id) == state
        self.get_logger().warn(f'transition {transition_id} requested in state {state!r}: '
                               + ('already there' if done else 'not one of its transitions'))
        return SUCCESS if done else FAILURE

    def change_state(self, transition_id: int) -> bool:
        """A transition asked by id, run as the node's change_state service runs it (a
        node hosted in a unit container has no such service: the container calls this)."""
        return self._LifecycleNodeMixin__change_state(transition_id) == SUCCESS

    @property
    def lifecycle_state(self) -> str:
        return self._state_machine.current_state[1]  # no public getter: see above

    def on_configure(self, state) -> TransitionCallbackReturn:
        self._owned = []
        try:
            self.configure()
        except (Exception, SystemExit) as exc:  # noqa: BLE001  (any reason refuses it)
            self._destroy_owned()
            self.cleanup()
            return self._failed('configure', exc)
        self.configured, self.failure = True, ''
        return SUCCESS

    def on_activate(self, state) -> TransitionCallbackReturn:
        self.active = True  # activate() may hand the node work already (what it held)
        try:
            self.activate()
        except (Exception, SystemExit) as exc:  # noqa: BLE001
            self.active = False
            return self._failed('activate', exc)
        self.failure = ''
        return super().on_activate(state)

    def on_deactivate(self, state) -> TransitionCallbackReturn:
        self.active = False
        self.deactivate()
        return super().on_deactivate(state)

    def on_cleanup(self, state) -> TransitionCallbackReturn:
        self._teardown()
        return SUCCESS

    def on_shutdown(self, state) -> TransitionCallbackReturn:
        self.shutting_down = True
        if self.active:
            self.active = False
            self.deactivate()
        self._teardown()
        return SUCCESS

    def on_error(self, state) -> TransitionCallbackReturn:
        self.active = False
        self._teardown()
        return SUCCESS  # back to unconfigured, from where configure can be tried again

    def close(self) -> None:
        """The process ends (a signal, the parent gone): shut down if not done yet."""
        if self.lifecycle_state != 'finalized':
            self.trigger_shutdown()

    @property
    def finalized(self) -> bool:
        return self.lifecycle_state == 'finalized'

    # --- the unit's names, and entities built while configured --------------------------
    @property
    def unit(self) -> str:
        return names.unit_namespace(self.get_namespace())

    def count_publishers(self, topic: str) -> int:
        return super().count_publishers(names.in_unit(topic, self.unit))

    def count_subscribers(self, topic: str) -> int:
        return super().count_subscribers(names.in_unit(topic, self.unit))

    def _track(self, entity):
        if self._owned is not None:
            self._owned.append(entity)
        return entity

    # publishers, subscriptions, services and clients under the unit's names, tracked
    create_publisher = _in_unit(LifecycleNode.create_publisher)
    create_subscription = _in_unit(LifecycleNode.create_subscription)
    create_service = _in_unit(LifecycleNode.create_service)
    create_client = _in_unit(LifecycleNode.create_client)

    def create_timer(self, *args, **kwargs):
        return self._track(super().create_timer(*args, **kwargs))

    def _destroy_owned(self) -> None:
        destroy = ((Publisher, self.destroy_publisher), (Subscription, self.destroy_subscription),
                   (Service, self.destroy_service), (Client, self.destroy_client),
                   (Timer, self.destroy_timer))
        for entity in reversed(self._owned or []):
            for cls, fn in destroy:
                if isinstance(entity, cls):
                    fn(entity)  # one already destroyed by the node is skipped
                    break
        self._owned = None

    def _teardown(self) -> None:
        if self.configured:
            self.cleanup()
        self._destroy_owned()
        self.configured = False

    # --- health --------------------------------------------------------------------
    def _failed(self, transition: str, exc: Exception) -> TransitionCallbackReturn:
        text = str(exc) or type(exc).__name__
        if isinstance(exc, SystemExit):  # a helper's 'node: reason' message
            text = text.removeprefix(f'{self.get_name()}: ')
        self.failure = f'{transition} failed: {text}'
        self.get_logger().error(self.failure)
        self.diagnostics.publish()  # at once: the manager reports it with the answer
        return FAILURE

    def _health(self) -> dict:
        values = {'lifecycle': self.lifecycle_state}
        return {**values, **self.health_values()} if self.configured else values

    def _alarm(self):
        if self.failure:
            return health.ERROR, self.failure
        if not self.active:
            return health.WARN, f'lifecycle state {self.lifecycle_state}'
        return None
