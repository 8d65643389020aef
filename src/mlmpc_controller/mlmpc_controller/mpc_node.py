"""The MPC node: at every measurement it solves the ML-MPC QP (mlmpc_core's OSQP controller)
and publishes the proposed input with its solve time and status.

Model updates arrive over `/mpc/update_model`: signed, for the next batch or a new attempt
of the current one, validated (length against the batch's sample count, finite values,
theta bounds, the memory inside the input bounds), answered accepted or with the reason,
and applied at the start of their run, never mid-batch. A rejected update changes nothing.
With the model comes the batch-to-batch memory: the input the plant applied in the
previous batch.

Measurements must be signed and fit the run the MPC follows (mlmpc_core.sequence); a
message that does not is dropped and counted, and never reaches the controller. A
measurement that is signed but not finite goes to the controller's non-finite path (the
last safe input, counted). Each measurement also says what the plant applied before it,
so the controller's last input is the plant's, also after held samples.

A (re)started MPC asks the learner (`/learner/get_model`) where the campaign stands: the
model and memory of the batch in progress, which it then joins at the plant's next sample.
When it closes a batch it publishes its counts (REPORT on /mpc/events).

While the plant says its unit is held by an operator (the measurement's ISA-88 phase:
HOLDING, HELD, RESTARTING) the MPC pauses: no QP, no input, no fallback counted; it
follows the applied input and rejoins at the plant's next RUNNING sample with the model
and memory it holds.

Lifecycle (mlmpc_ros.managed): configure builds the controller; only an active MPC takes
measurements and model updates (an inactive one answers 'waiting'). Deactivated, it stops
proposing inputs (the plant holds its safe input); activated again, it rejoins as a
restarted MPC does.
"""
from __future__ import annotations

import json
import sys

import numpy as np
from rclpy.clock import Clock, ClockType

from mlmpc_core.answers import status_of
from mlmpc_core.controllers import control
from mlmpc_core.methods import make_controller, make_learner
from mlmpc_core.phase import OPERATOR_HOLD
from mlmpc_core.model_check import memory_rejection, model_rejection
from mlmpc_core.plants import io_sizes
from mlmpc_core.sequence import Drops, MeasurementSequence, model_run_rejection
from mlmpc_interfaces.msg import BatchEvent, ControlInput, Measurement
from mlmpc_interfaces.srv import GetModel, GetStatus, UpdateModel
from mlmpc_ros import names, qos
from mlmpc_ros.answer import ACCEPTED, REFUSED, RETRY_LATER, answer
from mlmpc_ros.convert import control_to_msg, measurement_from_msg, memory_from_msg, \
    model_from_msg
from mlmpc_ros.diagnostics import controller_values
from mlmpc_ros.managed import ManagedNode
from mlmpc_ros.params import read_auth, read_config
from mlmpc_ros.spin import run_node

PAUSED = frozenset(s.value for s in OPERATOR_HOLD)


class MpcNode(ManagedNode):
    def __init__(self, **node_options):
        super().__init__('mpc', 'mpc', **node_options)
        self.sync_timer = None

    def configure(self) -> None:
        self.cfg = read_config(self)
        self.auth = read_auth(self)
        self.method = self.cfg.learner.method
        self.K = self.cfg.n_samples
        self.ny, self.nu = io_sizes(self.cfg)
        self._fresh_run_state()
        self.pub = self.create_publisher(ControlInput, names.CONTROL_INPUT, qos.SAMPLE)
        self.pub_event = self.create_publisher(BatchEvent, names.MPC_EVENT, qos.EVENT)
        self.create_subscription(Measurement, names.MEASUREMENT, self.on_measurement, qos.SAMPLE)
        self.create_service(UpdateModel, names.UPDATE_MODEL, self.on_update_model)
        self.create_service(GetStatus, names.status_service('mpc'), self.on_status)
        self.sync_client = self.create_client(GetModel, names.GET_MODEL)
        self.get_logger().info(f'mpc: method {self.method}, horizon {self.cfg.mpc.horizon}, '
                               f'{self.K} samples per batch')

    def _fresh_run_state(self) -> None:
        """As a new MPC: no run, the method's initial model, counts at zero."""
        self.controller = make_controller(self.cfg)
        # The model batch 1 runs on if no update arrives in time: the method's initial one.
        self.model = make_learner(self.cfg).initial_model()
        self.pending = None  # (model, u_prev, run): accepted, waits for its run to start
        self.prepared = None  # the run the controller's batch was started for already
        self.run = None  # (batch, attempt) running or last run; None before the first
        self.expected_batch = 1  # before the first run: where the learner says we stand
        self.synced = False
        self.batch_open = False
        self.joined_at = None  # sample this MPC joined the run at, when not at 0
        self.sequence = MeasurementSequence(self.K, self.ny, strict=False)
        self.drops = Drops()
        self.rejected_measurements = 0
        self.rejected_updates = 0
        self.samples = 0
        self.sync_call = None

    def activate(self) -> None:
        """Take part from where the campaign stands: ask the learner (a reactivated MPC
        rejoins as a restarted one does)."""
        if self.run is not None:
            self._fresh_run_state()
        # Wall clock: sim time only moves once a batch runs, and the sync comes before.
        self.sync_timer = self.create_timer(0.2, self.try_sync,
                                            clock=Clock(clock_type=ClockType.STEADY_TIME))

    def deactivate(self) -> None:
        """Stop proposing inputs: the plant holds its safe input until an MPC is back."""
        self._stop_sync()
        if self.batch_open:
            self.controller.end_batch()
            self.batch_open = False

    def cleanup(self) -> None:
        self._stop_sync()

    def _stop_sync(self) -> None:
        if self.sync_timer is not None:
            self.destroy_timer(self.sync_timer)
            self.sync_timer = None

    def health_values(self) -> dict:  # /diagnostics, 1 Hz
        return {'batch': self.run[0] if self.run else 0, 'sample': self.samples,
                **controller_values(self.controller.stats() if self.run else {}),
                'rejected_measurements': self.rejected_measurements,
                'dropped': self.drops.total(), 'rejected_updates': self.rejected_updates,
                'model_batch': self.model.batch}

    # --- where the campaign stands -----------------------------------------------------
    def try_sync(self) -> None:
        if self.synced or self.run is not None:
            self._stop_sync()
            return
        self._ask_learner()

    def _ask_learner(self) -> None:
        if self.sync_call is None and self.sync_client.service_is_ready():
            self.sync_call = self.sync_client.call_async(
                GetModel.Request(campaign=self.auth.campaign))
            self.sync_call.add_done_callback(self.on_sync)

    def on_sync(self, future) -> None:
        self.sync_call = None
        res = future.result()
        if res is None:
            return
        status = status_of(res)
        if status != ACCEPTED:
            if status == REFUSED:  # the campaign has not started: batch 1 comes next
                self.synced = True
            return
        run = (int(res.model.batch), int(res.model.attempt))
        if self.run is not None and run <= self.run:
            return  # nothing newer than what this MPC runs
        reason = self.auth.rejection(res.model) or self._content_rejection(res.model)
        if reason:
            self.drops.add('get_model', reason)
            self.get_logger().error(f'model from the learner refused: {reason}')
            return
        self.synced = True
        self._accept(model_from_msg(res.model), memory_from_msg(res.model), run)
        if res.running:  # rejoin the batch in progress at the plant's next sample
            self._begin(run)
            self.joined_at = -1
            self.get_logger().info(f'joined batch {run[0]} attempt {run[1]} in progress')
        else:
            self.expected_batch = run[0]
            self.get_logger().info(f'synchronised: batch {run[0]} attempt {run[1]} comes next')

    # --- model updates ---------------------------------------------------------------
    def _content_rejection(self, msg) -> str:
        return (model_rejection(model_from_msg(msg), self.cfg)
                or memory_rejection(memory_from_msg(msg), self.cfg))

    def on_update_model(self, request, response):
        msg = request.model
        run = (int(msg.batch), int(msg.attempt))
        response.pending_batch = 0
        if not self.active:
            return answer(response, RETRY_LATER, f'waiting: the MPC is {self.lifecycle_state}')
        status, reason = REFUSED, self.auth.rejection(msg)
        if not reason:
            reason = model_run_rejection(run, self.run, self.expected_batch)
            if reason and self.run is None and not self.synced:
                # not a stray: the learner got here first and sends it again
                status, reason = RETRY_LATER, reason + ' (not yet synchronised with the learner)'
        if not reason:
            reason = self._content_rejection(msg)
        if reason:
            self.rejected_updates += 1
            if status == REFUSED:
                self.drops.add('update_model', reason)
            self.get_logger().warn(f'model update rejected: {reason}')
        else:
            status = ACCEPTED
            self._accept(model_from_msg(msg), memory_from_msg(msg), run)
        answer(response, status, reason)
        response.pending_batch = self.pending[2][0] if self.pending is not None else 0
        return response

    def _accept(self, model, u_prev, run) -> None:
        """An accepted model and memory wait for their run. Between batches the batch's QP
        tables are built now (MlMpc.start_batch, ~15 ms), not in the sample 0 callback,
        where in a container hosting the MPCs of many units they would hold up the other
        units' samples."""
        self.pending, self.prepared = (model, u_prev, run), None
        if not self.batch_open:
            self._start_controller(model, u_prev)
            self.prepared = run

    def _start_controller(self, model, u_prev) -> None:
        if u_prev is not None:
            self.controller.set_memory(u_prev)
        self.controller.start_batch(model)

    def _later_run(self, batch: int, attempt: int) -> bool:
        return self.sequence.run is None or (batch, attempt) > self.sequence.run

    def _begin(self, run) -> None:
        """Start the controller on `run`'s model: the accepted one, else the old one kept."""
        if self.batch_open:  # the previous run ended without its last sample
            self.controller.end_batch()
        u_prev, prepared = None, False
        if self.pending is not None and self.pending[2] == run:
            self.model, u_prev, _ = self.pending
            prepared = self.prepared == run
        else:
            self.model = self.model.copy(batch=run[0])
        self.pending = self.prepared = None
        if not prepared:
            self._start_controller(self.model, u_prev)
        self.run, self.batch_open, self.samples, self.joined_at = run, True, 0, None
        self.sequence.follow(run)

    def _close(self) -> None:
        self.controller.end_batch()
        self.batch_open = False
        stats = self.controller.stats()
        detail = {'dropped': self.drops.take(), 'samples': self.samples,
                  'fallback_count': stats.get('fallback_count', 0),
                  'joined_at': self.joined_at, 'model_batch': self.model.batch}
        ev = BatchEvent(batch=self.run[0], attempt=self.run[1], event=BatchEvent.REPORT,
                        n_samples=self.K, detail_json=json.dumps(detail, default=float))
        ev.header.stamp = self.get_clock().now().to_msg()
        self.pub_event.publish(self.auth.sign(ev))

    # --- measurements ----------------------------------------------------------------
    def on_measurement(self, msg: Measurement) -> None:
        if not self.active:
            return
        reason = self.auth.rejection(msg)
        batch, attempt, k = int(msg.batch), int(msg.attempt), int(msg.sample)
        if not reason and len(msg.y) == self.ny and self._later_run(batch, attempt):
            if self.sequence.opens_run(batch, attempt, k):
                self._begin((batch, attempt))
            elif self.pending is not None and self.pending[2] == (batch, attempt):
                # its sample 0 went by (this MPC was starting): join with the model pushed
                self._begin((batch, attempt))
                self.joined_at = -1
            else:  # a run this MPC has no model for: ask where the campaign stands
                self._ask_learner()
                return
        if not reason:  # a signed sample of the right size has a run followed by now
            reason = self.sequence.rejection(batch, attempt, k, len(msg.y))
        if reason:
            self.drops.add('measurement', reason)
            return
        self.sequence.accept(k)
        if self.joined_at == -1:  # joined at sample 0 (a sync that won the race): no gap
            self.joined_at = k if k > 0 else None
        if k >= 1 and len(msg.u_applied) == self.nu:
            self.controller.align(k, float(msg.u_applied[0]))
        if k >= self.K:  # the batch's last sample: no input needed
            self._close()
            return
        if msg.phase in PAUSED:
            return
        m = measurement_from_msg(msg)
        if not np.all(np.isfinite(m.y)) or not np.all(np.isfinite(m.x)):
            self.rejected_measurements += 1
        res = control(self.controller, m)
        self.samples += 1
        out = control_to_msg(res, batch, attempt, k, msg.header.stamp)
        self.pub.publish(self.auth.sign(out))

    def on_status(self, request, response):
        answer(response, ACCEPTED)
        response.node = self.get_fully_qualified_name()
        response.state = ('running' if self.batch_open else 'idle') if self.active \
            else self.lifecycle_state
        response.batch = self.run[0] if self.run else 0
        response.sample = self.samples
        response.rejected_measurements = self.rejected_measurements
        stats = self.controller.stats() if self.run else {}
        response.detail_json = json.dumps({
            'attempt': self.run[1] if self.run else 0,
            'model_batch': self.model.batch,
            'pending_batch': self.pending[2][0] if self.pending is not None else 0,
            'rejected_updates': self.rejected_updates,
            'dropped': self.drops.total(),
            'synced': self.synced,
            'theta_hat_mean': float(np.mean(self.model.theta_hat)),
            'controller': stats}, default=float)
        return response


def main(args=None):
    return run_node(MpcNode, args)


if __name__ == '__main__':
    sys.exit(main())
