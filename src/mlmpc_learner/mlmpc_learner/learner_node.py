"""The learner node: records every topic of a batch into one MCAP file per batch, runs the
configured estimator between batches on the batch read back from that file, pushes the
model for the next batch to the MPC, and starts the next batch.

It is also the campaign's batch supervisor: a batch is started only after the MPC has
accepted the model for it, or the learner has explicitly kept the old one (estimator
failed, or the MPC rejected the update). Campaign progress goes out on /learner/events.

With `supervise: false` it is a passive learner (for a replay of recorded logs): it opens
a batch's log when the first message of that batch arrives, and at the batch's END
estimates from the file exactly as live, with the model the batch ran on as recorded
(/learner/model of that batch). It writes model_batch_NNN.json (the model for batch NNN),
publishes it on /learner/model and its END on /learner/events, both with header.frame_id
PASSIVE_FRAME (which it never records itself), and never calls the plant or the MPC.
"""
from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from rclpy.clock import Clock, ClockType
from rosgraph_msgs.msg import Clock as ClockMsg

from mlmpc_core.campaign import CampaignRecorder, batch_data
from mlmpc_core.config import n_samples
from mlmpc_core.controllers import make_learner
from mlmpc_interfaces.msg import BatchEvent, ControlInput, Measurement, ModelUpdate
from mlmpc_interfaces.srv import GetStatus, StartBatch, UpdateModel
from mlmpc_learner.batch_log import BatchLogWriter, read_batch_log
from mlmpc_learner.log_tools import PASSIVE_FRAME, batch_from_log, model_from_log, \
    write_estimates
from mlmpc_ros import names, qos
from mlmpc_ros.convert import model_to_msg, stamp_ns
from mlmpc_ros.params import declare, declare_config, enforce
from mlmpc_ros.spin import run_node

# topic -> (message class, ROS type name, QoS): everything the graph says during a batch
RECORDED = {
    names.MEASUREMENT: (Measurement, 'mlmpc_interfaces/msg/Measurement', qos.SAMPLE),
    names.CONTROL_INPUT: (ControlInput, 'mlmpc_interfaces/msg/ControlInput', qos.SAMPLE),
    names.BATCH_EVENT: (BatchEvent, 'mlmpc_interfaces/msg/BatchEvent', qos.EVENT),
    names.MODEL: (ModelUpdate, 'mlmpc_interfaces/msg/ModelUpdate', qos.EVENT),
    names.LEARNER_EVENT: (BatchEvent, 'mlmpc_interfaces/msg/BatchEvent', qos.EVENT),
    names.CLOCK: (ClockMsg, 'rosgraph_msgs/msg/Clock', qos.CLOCK_PUB),
}


def batch_log_path(out_dir: Path, batch: int) -> Path:
    return Path(out_dir) / f'batch_{batch:03d}.mcap'


class LearnerNode(Node):
    def __init__(self):
        super().__init__('learner')
        self.cfg = declare_config(self)
        declare(self, 'out_dir', '', 'campaign output folder: batch_NNN.mcap, summary.json, '
                'trajectories/', read_only=True)
        declare(self, 'end_timeout_s', 10.0,
                "wall seconds to wait for a batch's last messages after its END")
        declare(self, 'service_timeout_s', 30.0,
                'wall seconds to wait for the plant and MPC services')
        declare(self, 'supervise', True, 'true: run the campaign (push models, start batches); '
                'false: passive, record and re-estimate what the graph (a replay) says',
                read_only=True)
        checks = {'end_timeout_s': (lambda v: v > 0, 'must be > 0'),
                  'service_timeout_s': (lambda v: v > 0, 'must be > 0')}
        enforce(self, checks)
        out = self.get_parameter('out_dir').value
        self.supervise = self.get_parameter('supervise').value
        if not isinstance(self.supervise, bool):
            raise SystemExit('learner: parameter supervise must be true or false')
        if not out:
            raise SystemExit('learner: parameter out_dir is required')
        self.out_dir = Path(out)
        self.out_dir.mkdir(parents=True, exist_ok=True)

        self.method = self.cfg['learner']['method']
        self.B = int(self.cfg['batches'])
        self.K = n_samples(self.cfg)
        self.estimator = make_learner(self.cfg)
        self.recorder = CampaignRecorder(self.cfg, self.out_dir)
        self.model = self.estimator.initial_model()
        self.ran_on = self.model  # passive: the model the last batch ran on
        self.batch = 0
        self.writer: BatchLogWriter | None = None
        self.counts = {'measurements': 0, 'inputs': 0}
        self.end_seen_at = None
        self.state = 'waiting-for-graph' if self.supervise else 'passive'
        self.failures: list[dict] = []
        self.started_at = time.monotonic()

        self.pub_model = self.create_publisher(ModelUpdate, names.MODEL, qos.EVENT)
        self.pub_event = self.create_publisher(BatchEvent, names.LEARNER_EVENT, qos.EVENT)
        for topic, (cls, _, profile) in RECORDED.items():
            self.create_subscription(cls, topic, self._recorder_for(topic), profile, raw=True)
        self.start_client = self.create_client(StartBatch, names.START_BATCH)
        self.update_client = self.create_client(UpdateModel, names.UPDATE_MODEL)
        self.create_service(GetStatus, names.status_service('learner'), self.on_status)
        # Wall (steady) clock: on sim time a ROS-clock timer would never fire before the
        # plant publishes /clock, and the plant only starts when this timer asks it to.
        self.timer = self.create_timer(0.01, self.on_tick,
                                       clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(f'learner: method {self.method}, {self.B} batches -> {self.out_dir}'
                               + ('' if self.supervise else ' (passive: records and '
                                  're-estimates, never supervises)'))

    # --- recording -------------------------------------------------------------------
    def _recorder_for(self, topic: str):
        cls = RECORDED[topic][0]

        def record(raw: bytes) -> None:
            log_ns = time.time_ns()
            msg = deserialize_message(raw, cls)
            header = getattr(msg, 'header', None)
            pub_ns = stamp_ns(header.stamp) if header is not None else log_ns
            if not self.supervise:
                if getattr(header, 'frame_id', '') == PASSIVE_FRAME:
                    return  # its own re-estimate or event: output, not what was replayed
                batch = getattr(msg, 'batch', None)
                if batch is not None and int(batch) > self.batch:
                    self._passive_open(int(batch))
            if self.writer is None:
                return  # between campaigns: nothing belongs to a batch
            self.writer.write(topic, raw, log_ns, pub_ns)
            if topic == names.MEASUREMENT and msg.batch == self.batch:
                self.counts['measurements'] += 1
            elif topic == names.CONTROL_INPUT and msg.batch == self.batch:
                self.counts['inputs'] += 1
            elif topic == names.BATCH_EVENT and msg.batch == self.batch \
                    and msg.event == BatchEvent.END:
                self.end_seen_at = time.monotonic()
        return record

    def _open_log(self, batch: int) -> None:
        self.writer = BatchLogWriter(batch_log_path(self.out_dir, batch), batch=batch)
        for topic, (_, type_name, profile) in RECORDED.items():
            self.writer.add_topic(topic, type_name, qos.describe(profile))
        self.counts = {'measurements': 0, 'inputs': 0}
        self.end_seen_at = None

    def _passive_open(self, batch: int) -> None:
        """A message of a later batch: that batch's log starts here (the live learner's
        batch b file begins with its /learner/model for b)."""
        if self.writer is not None:
            self.get_logger().error(f'batch {self.batch}: batch {batch} began before its END '
                                    f'({self.counts}); learning from what was recorded')
            self._finish_batch()
        self._open_log(batch)
        self.batch = batch
        self.state = 'recording'

    def _batch_complete(self) -> bool:
        return (self.end_seen_at is not None and self.counts['measurements'] >= self.K + 1
                and self.counts['inputs'] >= self.K)

    # --- campaign supervision ----------------------------------------------------------
    def on_tick(self) -> None:
        if not self.supervise:
            if self.writer is not None and self.end_seen_at is not None and (
                    self._batch_complete() or time.monotonic() - self.end_seen_at
                    > self.get_parameter('end_timeout_s').value):
                self._finish_batch()
            return
        if self.state == 'waiting-for-graph':
            if self._graph_ready():
                self.state = 'pushing'
                self._push_model(self.model)
            elif time.monotonic() - self.started_at > self.get_parameter('service_timeout_s').value:
                self._fail('plant or MPC services did not appear')
        elif self.state == 'running' and self.end_seen_at is not None:
            if self._batch_complete():
                self._finish_batch()
            elif time.monotonic() - self.end_seen_at > self.get_parameter('end_timeout_s').value:
                self.get_logger().error(f'batch {self.batch}: messages missing after END '
                                        f'({self.counts}); learning from what was recorded')
                self._finish_batch()

    def _graph_ready(self) -> bool:
        """Services up and the sample topics wired: plant -> (MPC, learner) and
        MPC -> (plant, learner). Volatile samples published before discovery is done
        would be lost, and a lockstep plant would wait for an input that never comes."""
        return (self.start_client.service_is_ready() and self.update_client.service_is_ready()
                and self.count_publishers(names.MEASUREMENT) >= 1
                and self.count_subscribers(names.MEASUREMENT) >= 2
                and self.count_publishers(names.CONTROL_INPUT) >= 1
                and self.count_subscribers(names.CONTROL_INPUT) >= 2)

    def _push_model(self, model) -> None:
        """Open the log of model.batch, publish the model (it is recorded there), send it."""
        self._open_log(model.batch)
        msg = model_to_msg(model, self.method)
        msg.header.stamp = self.get_clock().now().to_msg()
        self.pub_model.publish(msg)
        future = self.update_client.call_async(UpdateModel.Request(model=msg))
        future.add_done_callback(lambda f: self._on_model_answer(model, f))

    def _on_model_answer(self, model, future) -> None:
        res = future.result()
        if res is not None and res.accepted:
            self.model = model
            self._event(BatchEvent.MODEL_ACCEPTED, model.batch, {'method': self.method})
        else:
            reason = res.reason if res is not None else 'no answer from the MPC'
            self.get_logger().error(f'model for batch {model.batch} rejected: {reason}; '
                                    'the MPC keeps the old model')
            self.failures.append({'batch': model.batch, 'stage': 'update', 'reason': reason})
            self.model = self.model.copy(batch=model.batch)
            self._event(BatchEvent.MODEL_KEPT, model.batch, {'reason': reason})
        self._start_batch(model.batch)

    def _start_batch(self, batch: int) -> None:
        self.batch = batch
        self.state = 'starting'
        future = self.start_client.call_async(StartBatch.Request(batch=batch, scenario_json=''))
        future.add_done_callback(self._on_started)

    def _on_started(self, future) -> None:
        res = future.result()
        if res is not None and not res.accepted and res.reason.startswith('waiting'):
            if time.monotonic() - self.started_at < self.get_parameter('service_timeout_s').value:
                self.retry_timer = self.create_timer(
                    0.05, self._retry_start, clock=Clock(clock_type=ClockType.STEADY_TIME))
                return
        if res is None or not res.accepted:
            self._fail(f'plant refused batch {self.batch}: '
                       f'{res.reason if res is not None else "no answer"}')
            return
        if res.n_samples != self.K:
            self._fail(f'plant runs {res.n_samples} samples per batch, config says {self.K}')
            return
        self.state = 'running'

    def _retry_start(self) -> None:
        self.destroy_timer(self.retry_timer)
        self._start_batch(self.batch)

    def _finish_batch(self) -> None:
        batch = self.batch
        self.state = 'learning'
        path = self.writer.close()
        self.writer = None
        try:
            log = read_batch_log(path)
            data, results, end = batch_from_log(log, self.cfg, batch)
        except Exception as exc:  # a broken log must not end the campaign silently
            if not self.supervise:  # a replay may be partial: report it, listen on
                self.get_logger().error(f'batch {batch}: cannot learn from {path}: {exc}')
                self.failures.append({'batch': batch, 'stage': 'read', 'reason': str(exc)})
                self.state = 'passive'
                return
            self._fail(f'batch {batch}: cannot read back {path}: {exc}')
            return
        if not self.supervise:
            self._passive_learn(batch, path, log, data, results, end)
            return
        truth = end.pop('truth', None)
        kept = [f['reason'] for f in self.failures
                if f['batch'] == batch and f['stage'] in ('update', 'estimate')]
        extra = {'loop_latency_ms': end.get('loop_latency_ms'),
                 'missed_samples': end.get('missed_samples', 0),
                 'rejected_inputs': end.get('rejected_inputs', 0),
                 # the model this batch ran on: the new one, or the old one kept (and why)
                 'model_update': f'kept: {kept[-1]}' if kept else 'accepted',
                 'log': path.name}
        entry = self.recorder.record(data, self.model, results, truth, extra=extra)
        self.get_logger().info(f'batch {batch}/{self.B}: error_norm {entry["error_norm"]:.6g}')
        if batch >= self.B:
            self.state = 'done'
            self._event(BatchEvent.CAMPAIGN_DONE, batch, {'entry': entry,
                                                          'failures': self.failures})
            return
        self._event(BatchEvent.END, batch, {'entry': entry})
        try:
            model = self.estimator.update(data, self.model)
        except Exception as exc:  # the estimator failed: keep the model, go on
            reason = f'{type(exc).__name__}: {exc}'
            self.get_logger().error(f'estimator failed after batch {batch}: {reason}')
            self.failures.append({'batch': batch + 1, 'stage': 'estimate', 'reason': reason})
            self._open_log(batch + 1)
            self.model = self.model.copy(batch=batch + 1)
            self._event(BatchEvent.MODEL_KEPT, batch + 1, {'reason': reason})
            self._start_batch(batch + 1)
            return
        self.state = 'pushing'
        self._push_model(model)

    def _passive_learn(self, batch, path, log, data, results, end) -> None:
        """The live learner's step after a batch, without the plant or the MPC."""
        # The model the batch ran on, as recorded (after a MODEL_KEPT: the one the batch
        # before ran on, as live); without one (the replay left /learner/model out) the
        # learner's own estimate for it.
        ran_on = model_from_log(log, batch, self.ran_on) or self.model.copy(batch=batch)
        self.ran_on = ran_on
        truth = end.pop('truth', None)
        extra = {'missed_samples': end.get('missed_samples', 0), 'log': path.name}
        entry = self.recorder.record(data, ran_on, results, truth, extra=extra)
        try:
            model = self.estimator.update(data, ran_on)
        except Exception as exc:
            reason = f'{type(exc).__name__}: {exc}'
            self.get_logger().error(f'estimator failed after batch {batch}: {reason}')
            self.failures.append({'batch': batch + 1, 'stage': 'estimate', 'reason': reason})
            self.state = 'passive'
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
        self._event(BatchEvent.END, batch, {'entry': entry, 'estimate': out.name})
        self.state = 'passive'

    def _event(self, kind: int, batch: int, detail: dict) -> None:
        # out_dir names the campaign, so a launcher follows only its own learner
        detail = {**detail, 'out_dir': str(self.out_dir)}
        ev = BatchEvent(batch=batch, event=kind, n_samples=self.K,
                        detail_json=json.dumps(detail, default=float))
        ev.header.stamp = self.get_clock().now().to_msg()
        if not self.supervise:
            ev.header.frame_id = PASSIVE_FRAME
        self.pub_event.publish(ev)

    def _fail(self, reason: str) -> None:
        self.state = 'error'
        self.get_logger().error(reason)
        self.failures.append({'batch': self.batch, 'stage': 'campaign', 'reason': reason})
        self._event(BatchEvent.CAMPAIGN_DONE, self.batch,
                    {'error': reason, 'failures': self.failures})

    def on_status(self, request, response):
        response.node = self.get_fully_qualified_name()
        response.state = self.state
        response.batch = self.batch
        response.sample = self.counts['measurements']
        response.detail_json = json.dumps({'failures': self.failures,
                                           'model_batch': self.model.batch,
                                           'theta_hat_mean': float(np.mean(self.model.theta_hat))})
        return response

    def close(self) -> None:
        """On shutdown: an unfinished batch's log is closed under its .tmp name (marked
        incomplete), so every finished batch_NNN.mcap stays complete and readable."""
        if self.writer is not None:
            self.writer.abort()
            self.writer = None


def main(args=None):
    return run_node(LearnerNode, args)


if __name__ == '__main__':
    import sys
    sys.exit(main())
