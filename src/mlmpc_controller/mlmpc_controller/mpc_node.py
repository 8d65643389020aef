"""The MPC node: at every measurement it solves the ML-MPC QP (mlmpc_core's OSQP controller)
and publishes the input with its solve time and status.

Model updates arrive over `/mpc/update_model`: validated (batch index, length against the
batch's sample count, finite values, theta bounds), answered accepted or with the reason,
and applied at the next batch start, never mid-batch. A rejected update changes nothing.
A measurement that is malformed or not finite never reaches the QP: the controller holds
its last safe input and counts the event.
"""
from __future__ import annotations

import json
import sys

import numpy as np
from rclpy.node import Node

from mlmpc_core.config import n_samples
from mlmpc_core.controllers import control, make_controller, make_learner
from mlmpc_core.model_check import model_rejection
from mlmpc_interfaces.msg import ControlInput, Measurement
from mlmpc_interfaces.srv import GetStatus, UpdateModel
from mlmpc_ros import names, qos
from mlmpc_ros.convert import control_to_msg, measurement_from_msg, model_from_msg
from mlmpc_ros.params import declare_config
from mlmpc_ros.spin import run_node


class MpcNode(Node):
    def __init__(self):
        super().__init__('mpc')
        self.cfg = declare_config(self)
        self.method = self.cfg['learner']['method']
        self.K = n_samples(self.cfg)
        self.ny = 1  # the controlled output: the reactor temperature (both plants)
        self.controller = make_controller(self.cfg)
        # The model batch 1 runs on if no update arrives in time: the method's initial one.
        self.model = make_learner(self.cfg).initial_model()
        self.pending = None  # accepted, waits for its batch to start
        self.batch = 0  # batch running or last run
        self.batch_open = False
        self.rejected_measurements = 0
        self.rejected_updates = 0
        self.samples = 0

        self.pub = self.create_publisher(ControlInput, names.CONTROL_INPUT, qos.SAMPLE)
        self.create_subscription(Measurement, names.MEASUREMENT, self.on_measurement, qos.SAMPLE)
        self.create_service(UpdateModel, names.UPDATE_MODEL, self.on_update_model)
        self.create_service(GetStatus, names.status_service('mpc'), self.on_status)
        self.get_logger().info(f'mpc: method {self.method}, horizon {self.cfg["mpc"]["horizon"]}, '
                               f'{self.K} samples per batch')

    # --- model updates ---------------------------------------------------------------
    def on_update_model(self, request, response):
        model = model_from_msg(request.model)
        reason = model_rejection(model, self.cfg, expected_batch=self.batch + 1)
        if reason:
            self.rejected_updates += 1
            self.get_logger().warn(f'model update rejected: {reason}')
        else:
            self.pending = model
        response.accepted, response.reason = not reason, reason
        response.pending_batch = self.pending.batch if self.pending is not None else 0
        return response

    def _begin_batch(self, batch: int) -> None:
        if self.batch_open:  # the previous batch ended without its last sample
            self.controller.end_batch()
        if self.pending is not None and self.pending.batch == batch:
            self.model = self.pending
        else:  # no accepted update for this batch: the old model stays
            self.model = self.model.copy(batch=batch)
        self.pending = None
        self.controller.start_batch(self.model)
        self.batch, self.batch_open, self.samples = batch, True, 0

    # --- measurements ----------------------------------------------------------------
    def on_measurement(self, msg: Measurement) -> None:
        if msg.batch != self.batch:
            if msg.batch != self.batch + 1 or msg.sample != 0:
                self.rejected_measurements += 1
                self.get_logger().warn(f'measurement of batch {msg.batch} sample {msg.sample} '
                                       f'ignored: batch {self.batch + 1} must start at sample 0')
                return
            self._begin_batch(msg.batch)
        if not self.batch_open:
            return
        if msg.sample >= self.K:  # the batch's last sample: no input needed
            self.controller.end_batch()
            self.batch_open = False
            return
        if msg.sample != self.samples:
            self.rejected_measurements += 1
            self.get_logger().warn(f'batch {msg.batch}: sample {msg.sample} out of order '
                                   f'(expected {self.samples}); ignored')
            return
        m = measurement_from_msg(msg)
        if m.y.shape != (self.ny,):
            # Malformed: routed to the controller's non-finite path, which holds the last
            # safe input without touching the QP.
            self.rejected_measurements += 1
            m.y = np.full(self.ny, np.nan)
        elif not np.all(np.isfinite(m.y)) or not np.all(np.isfinite(m.x)):
            self.rejected_measurements += 1
        res = control(self.controller, m)
        self.samples += 1
        self.pub.publish(control_to_msg(res, msg.batch, msg.sample, msg.header.stamp))

    def on_status(self, request, response):
        response.node = self.get_fully_qualified_name()
        response.state = 'running' if self.batch_open else 'idle'
        response.batch, response.sample = self.batch, self.samples
        response.rejected_measurements = self.rejected_measurements
        stats = self.controller.stats() if self.batch else {}
        response.detail_json = json.dumps({
            'model_batch': self.model.batch,
            'pending_batch': self.pending.batch if self.pending is not None else 0,
            'rejected_updates': self.rejected_updates,
            'theta_hat_mean': float(np.mean(self.model.theta_hat)),
            'controller': stats}, default=float)
        return response


def main(args=None):
    return run_node(MpcNode, args)


if __name__ == '__main__':
    sys.exit(main())
