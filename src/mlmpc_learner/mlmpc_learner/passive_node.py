"""The passive learner, for a replay of recorded logs: it records what the graph says
(recorder.py, the live learner's topics and QoS) into one MCAP file per batch, opening
batch b's log when the first message carrying batch b arrives, and at the batch's END
estimates from the file exactly as live, with the model the batch ran on as recorded
(/learner/model of that batch). It writes model_batch_NNN.json (the model for batch NNN),
publishes it on /learner/model and its END on /learner/events, both with header.frame_id
PASSIVE_FRAME (which it never records itself), and never calls the plant or the MPC.

Batches must arrive in increasing order; replaying a batch it has already learned is
ignored (start a fresh learner).
"""
from __future__ import annotations

import json
import time

import numpy as np

from mlmpc_core.campaign import CampaignRecorder
from mlmpc_core.methods import make_learner
from mlmpc_interfaces.msg import BatchEvent, ModelUpdate
from mlmpc_interfaces.srv import GetStatus
from mlmpc_learner.bag import read_batch_log
from mlmpc_learner.estimate import estimate
from mlmpc_learner.events import learner_event
from mlmpc_learner.learner_params import declare_out_dir, declare_timeouts, read_setup
from mlmpc_learner.log_tools import PASSIVE_FRAME, batch_from_log, model_from_log, \
    write_estimates
from mlmpc_learner.recorder import BatchRecorder
from mlmpc_learner.recovery import batch_log_path
from mlmpc_learner.tick import TICK_S, steady_timer
from mlmpc_ros import diagnostics, names, qos
from mlmpc_ros.answer import ACCEPTED, answer
from mlmpc_ros.convert import model_to_msg
from mlmpc_ros.managed import ManagedNode
from mlmpc_ros.params import watch_parameters
from mlmpc_ros.spin import run_node


class PassiveLearnerNode(ManagedNode):
    def __init__(self, **node_options):
        super().__init__('learner', 'learner', **node_options)
        self.checks = {**declare_out_dir(self), **declare_timeouts(self, ('end_timeout_s',))}
        watch_parameters(self, self.checks)
        self.recorder: BatchRecorder | None = None

    def configure(self) -> None:
        self.cfg, self.auth, self.out_dir = read_setup(self)

        self.method = self.cfg.learner.method
        self.K = self.cfg.n_samples
        self.estimator = make_learner(self.cfg)
        self.summary = CampaignRecorder(self.cfg, self.out_dir)
        self.model = self.estimator.initial_model()
        self.ran_on = self.model  # the model the last batch ran on
        self.state = 'passive'
        self.batch = 0
        self.failures: list[dict] = []
        self.counts = {'measurements': 0, 'inputs': 0}  # of the batch
        self.end_seen_at = None

        self.pub_model = self.create_publisher(ModelUpdate, names.MODEL, qos.EVENT)
        self.pub_event = self.create_publisher(BatchEvent, names.LEARNER_EVENT, qos.EVENT)
        self.recorder = BatchRecorder(self, self._heard)
        self.create_service(GetStatus, names.status_service('learner'), self.on_status)
        self.timer = steady_timer(self, TICK_S, self.on_tick)
        self.get_logger().info(f'learner: method {self.method} -> {self.out_dir} (passive: '
                               'records and re-estimates, never supervises)')

    def activate(self) -> None:
        self.recorder.release_held()

    def deactivate(self) -> None:
        self._close_log('the learner was deactivated mid-batch')

    def cleanup(self) -> None:
        self._close_log('the learner was stopped mid-batch')

    def health_values(self) -> dict:  # /diagnostics, 1 Hz
        return {'phase': self.state, 'batch': self.batch, 'log': self.recorder.tmp_path,
                'log_bytes': diagnostics.file_bytes(self.recorder.tmp_path),
                'last_estimate_batch': self.model.batch, 'model_update': 'accepted',
                'failures': len(self.failures), 'dropped': 0}

    # --- recording -------------------------------------------------------------------
    def _heard(self, topic: str, msg, raw: bytes, log_ns: int, pub_ns: int) -> None:
        header = getattr(msg, 'header', None)
        if getattr(header, 'frame_id', '') == PASSIVE_FRAME:
            return  # its own re-estimate or event: output, not what was replayed
        batch = getattr(msg, 'batch', None)
        if batch is not None and int(batch) > self.batch:
            self._open(int(batch))
        if not self.recorder.is_open:
            return  # between campaigns: nothing belongs to a batch
        self.recorder.write(topic, raw, log_ns, pub_ns)
        if topic == names.MEASUREMENT and msg.batch == self.batch:
            self.counts['measurements'] += 1
        elif topic == names.CONTROL_INPUT and msg.batch == self.batch:
            self.counts['inputs'] += 1
        elif topic == names.BATCH_EVENT and msg.batch == self.batch \
                and msg.event == BatchEvent.END:
            self.end_seen_at = time.monotonic()

    def _open(self, batch: int) -> None:
        """A message of a later batch: that batch's log starts here (the live learner's
        batch b file begins with its /learner/model for b)."""
        if self.recorder.is_open:
            self.get_logger().error(f'batch {self.batch}: batch {batch} began before its END '
                                    f'({self.counts}); learning from what was recorded')
            self._finish()
        self.recorder.open(batch_log_path(self.out_dir, batch), batch)
        self.counts = {'measurements': 0, 'inputs': 0}
        self.end_seen_at = None
        self.batch = batch
        self.state = 'recording'

    def on_tick(self) -> None:
        if not self.active or not self.recorder.is_open or self.end_seen_at is None:
            return
        complete = self.counts['measurements'] >= self.K + 1
        if complete or time.monotonic() - self.end_seen_at > \
                self.get_parameter('end_timeout_s').value:
            self._finish()

    def _finish(self) -> None:
        """The live learner's step after a batch, without the plant or the MPC."""
        batch = self.batch
        path = self.recorder.close()
        self.state = 'passive'
        try:
            log = read_batch_log(path)
            data, results, end = batch_from_log(log, self.cfg, batch)
        except Exception as exc:  # a replay may be partial: report it, listen on
            self.get_logger().error(f'batch {batch}: cannot learn from {path}: {exc}')
            self.failures.append({'batch': batch, 'stage': 'read', 'reason': str(exc)})
            return
        # The model the batch ran on, as recorded (after a MODEL_KEPT: the one the batch
        # before ran on, as live); without one (the replay left /learner/model out) the
        # learner's own estimate for it.
        ran_on = model_from_log(log, batch, self.ran_on) or self.model.copy(batch=batch)
        self.ran_on = ran_on
        truth = end.pop('truth', None)
        extra = {'missed_samples': end.get('missed_samples', 0), 'log': path.name}
        entry = self.summary.record(data, ran_on, results, truth, extra=extra)
        model, reason = estimate(self.estimator, data, ran_on)
        if model is None:
            self.get_logger().error(f'estimator failed after batch {batch}: {reason}')
            self.failures.append({'batch': batch + 1, 'stage': 'estimate', 'reason': reason})
            return
        self.model = model
        out = write_estimates(self.out_dir / f'model_batch_{model.batch:03d}.json',
                              [(model, batch, path.name)], self.method)
        msg = model_to_msg(model, self.method)
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.header.frame_id = PASSIVE_FRAME
        self.pub_model.publish(msg)
        self.get_logger().info(f'batch {batch}: error_norm {entry["error_norm"]:.6g}; '
                               f'model for batch {model.batch} -> {out.name}')
        self.pub_event.publish(learner_event(self, BatchEvent.END, (batch, 1), self.K,
                                             {'entry': entry, 'estimate': out.name},
                                             self.out_dir, frame_id=PASSIVE_FRAME))

    # --- status, shutdown ----------------------------------------------------------------
    def on_status(self, request, response):
        answer(response, ACCEPTED)
        response.node = self.get_fully_qualified_name()
        response.state = self.state
        response.batch = self.batch
        response.sample = max(self.counts['measurements'] - 1, 0)
        response.detail_json = json.dumps({'failures': self.failures, 'attempt': 1,
                                           'dropped': 0, 'model_batch': self.model.batch,
                                           'theta_hat_mean': float(np.mean(self.model.theta_hat))})
        return response

    def _close_log(self, reason: str) -> None:
        if self.recorder is not None:
            self.recorder.close_incomplete(reason)


def main(args=None):
    return run_node(PassiveLearnerNode, args)
