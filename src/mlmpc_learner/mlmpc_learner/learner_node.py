"""The learner node: records every topic of a batch into one MCAP file per batch, runs the
configured estimator between batches on the batch read back from that file, pushes the
model for the next batch (with the MPC's memory: the input the plant applied) to the MPC,
and starts the next batch.

It wires the campaign's batch supervisor (mlmpc_core.supervision, which decides) to the
graph: it records only messages that are signed by the campaign and fit the run in
progress (mlmpc_core.sequence), counts the rest, and carries out the supervisor's actions.
At start-up it rebuilds where the campaign stands from its run folder (recovery.py), so a
replaced learner, or a resumed campaign, goes on after the last finished batch. A run cut
short (the plant died) is set aside as an incomplete attempt and the batch runs again.
An MPC that (re)starts asks it for the model of the batch in progress (/learner/get_model).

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
from rclpy.clock import Clock, ClockType
from rclpy.serialization import deserialize_message
from diagnostic_msgs.msg import DiagnosticArray
from rosgraph_msgs.msg import Clock as ClockMsg

from mlmpc_core.campaign import CampaignRecorder
from mlmpc_core.methods import make_learner
from mlmpc_core.plants import io_sizes
from mlmpc_core.sequence import Drops, MeasurementSequence, ProposalSet, merge_counts
from mlmpc_core.supervision import BatchSupervisor, Phase, Timeouts
from mlmpc_interfaces.msg import BatchEvent, ControlInput, Measurement, ModelUpdate
from mlmpc_interfaces.srv import GetModel, GetStatus, StartBatch, UpdateModel
from mlmpc_learner.bag import BatchLogError, BatchLogWriter, read_batch_log
from mlmpc_learner.log_tools import PASSIVE_FRAME, UNRECORDED, batch_from_log, \
    model_from_log, write_estimates
from mlmpc_learner.recovery import attempts_recorded, batch_log_path, next_attempt_path, \
    recover
from mlmpc_learner.warm_start import batch1_candidate
from mlmpc_ros import names, qos
from mlmpc_ros.convert import model_to_msg, stamp_ns
from mlmpc_ros import diagnostics
from mlmpc_ros.managed import ManagedNode
from mlmpc_ros.params import check_parameters, declare, read_auth, read_config, \
    watch_parameters
from mlmpc_ros.spin import run_node

# topic -> (message class, ROS type name, QoS): everything the graph says during a batch
RECORDED = {
    names.MEASUREMENT: (Measurement, 'mlmpc_interfaces/msg/Measurement', qos.SAMPLE),
    names.CONTROL_INPUT: (ControlInput, 'mlmpc_interfaces/msg/ControlInput', qos.SAMPLE),
    names.BATCH_EVENT: (BatchEvent, 'mlmpc_interfaces/msg/BatchEvent', qos.EVENT),
    names.MODEL: (ModelUpdate, 'mlmpc_interfaces/msg/ModelUpdate', qos.EVENT),
    names.LEARNER_EVENT: (BatchEvent, 'mlmpc_interfaces/msg/BatchEvent', qos.EVENT),
    names.MPC_EVENT: (BatchEvent, 'mlmpc_interfaces/msg/BatchEvent', qos.EVENT),
    names.SUPERVISOR_EVENT: (BatchEvent, 'mlmpc_interfaces/msg/BatchEvent', qos.EVENT),
    names.CLOCK: (ClockMsg, 'rosgraph_msgs/msg/Clock', qos.CLOCK_PUB),
    diagnostics.TOPIC: (DiagnosticArray, diagnostics.TYPE_NAME, diagnostics.QOS),  # unsigned
}
# The supervisor's timeouts are looked at every TICK_S while one can fall due soon (the
# graph at start-up, service calls and their retries, a passive learner's counts); while
# a batch runs, the timer fires when its next timeout is due, and at least every
# TICK_IDLE_S (samples move that timeout on without the timer being re-armed).
TICK_S = 0.1
TICK_IDLE_S = 1.0
TIMEOUT_PARAMS = {  # parameter -> (Timeouts field, description)
    'service_timeout_s': ('graph_s', 'wall seconds to wait for the plant and MPC services'),
    'call_timeout_s': ('call_s', 'a service call without an answer is sent again after this'),
    'plant_wait_s': ('plant_wait_s', 'how long a start or model push that a node defers '
                     '(starting up, batch still running) is retried'),
    'sample_timeout_s': ('sample_s', 'no sample for this long in a running batch: the '
                         'attempt is aborted and the batch runs again'),
    'end_timeout_s': ('end_s', "wall seconds to wait for the plant's END after the last sample"),
    'report_timeout_s': ('report_s', 'wall seconds to wait for what the MPC sent (its report, '
                         'the proposals of applied inputs) after END'),
}


class LearnerNode(ManagedNode):
    def __init__(self, **node_options):
        super().__init__('learner', 'learner', **node_options)
        declare(self, 'out_dir', '', 'campaign output folder: batch_NNN.mcap, summary.json, '
                'trajectories/', read_only=True)
        defaults = Timeouts()
        for name, (field, description) in TIMEOUT_PARAMS.items():
            declare(self, name, float(getattr(defaults, field)), description)
        declare(self, 'max_attempts', defaults.max_attempts,
                'runs of one batch before the campaign gives up')
        declare(self, 'launcher_events', False, 'a launcher supervises the nodes: wait for '
                f'its {names.SUPERVISOR_EVENT} before the first batch, so restarts it reported '
                'before this learner started are in the record', read_only=True)
        declare(self, 'supervise', True, 'true: run the campaign (push models, start batches); '
                'false: passive, record and re-estimate what the graph (a replay) says',
                read_only=True)
        self.checks = {name: (lambda v: v > 0, 'must be > 0') for name in TIMEOUT_PARAMS}
        self.checks['max_attempts'] = (lambda v: v >= 1, 'must be >= 1')
        self.checks['supervise'] = (lambda v: isinstance(v, bool), 'must be true or false')
        self.checks['out_dir'] = (bool, 'is required')
        watch_parameters(self, self.checks)
        self.writer: BatchLogWriter | None = None
        self.picked_up = False

    def configure(self) -> None:
        self.cfg = read_config(self)
        self.auth = read_auth(self)
        check_parameters(self, self.checks)
        self.supervise = self.get_parameter('supervise').value
        self.out_dir = Path(self.get_parameter('out_dir').value)
        self.out_dir.mkdir(parents=True, exist_ok=True)

        self.method = self.cfg.learner.method
        self.B = int(self.cfg.batches)
        self.K = self.cfg.n_samples
        ny, nu = io_sizes(self.cfg)
        self.u_init = float(self.cfg.mpc.u_init)
        self.estimator = make_learner(self.cfg)
        self.measurements = MeasurementSequence(self.K, ny, strict=True)
        self.proposals = ProposalSet(self.K, nu)
        self._fresh_records()
        if self.supervise:
            self._pick_up()
        else:
            self.recorder = CampaignRecorder(self.cfg, self.out_dir)
            self.model = self.estimator.initial_model()
            self.ran_on = self.model  # passive: the model the last batch ran on
            self.state = 'passive'

        self.pub_model = self.create_publisher(ModelUpdate, names.MODEL, qos.EVENT)
        self.pub_event = self.create_publisher(BatchEvent, names.LEARNER_EVENT, qos.EVENT)
        self.held_reports: list[bytes] = []
        self.recorders = {topic: self._recorder_for(topic) for topic in RECORDED}
        for topic, (cls, _, profile) in RECORDED.items():
            self.create_subscription(cls, topic, self.recorders[topic], profile, raw=True)
        self.start_client = self.create_client(StartBatch, names.START_BATCH)
        self.update_client = self.create_client(UpdateModel, names.UPDATE_MODEL)
        self.create_service(GetStatus, names.status_service('learner'), self.on_status)
        if self.supervise:
            self.create_service(GetModel, names.GET_MODEL, self.on_get_model)
        # Wall (steady) clock: on sim time a ROS-clock timer would never fire before the
        # plant publishes /clock, and the plant only starts when this learner asks it to.
        # The timer only looks at timeouts; everything else happens as messages arrive.
        # Its period follows what can fall due (_tick_period).
        self.tick_ns = int(TICK_S * 1e9)
        self.timer = self.create_timer(TICK_S, self.on_tick,
                                       clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(f'learner: method {self.method}, {self.B} batches -> {self.out_dir}'
                               + ('' if self.supervise else ' (passive: records and '
                                  're-estimates, never supervises)'))

    def _pick_up(self) -> None:
        """Where the campaign stands, from the run folder (recovery.py): a fresh one, or
        after the last finished batch (a replaced or reactivated learner, a resume)."""
        try:
            standing = recover(self.out_dir, self.cfg)
        except (BatchLogError, ValueError, OSError) as exc:
            raise RuntimeError(f'cannot pick the campaign up from {self.out_dir}: '
                               f'{exc}') from exc
        for note in standing.notes:
            self.get_logger().warn(note)
        self.recorder = CampaignRecorder(self.cfg, self.out_dir, standing.entries)
        self.ran_on = standing.ran_on  # the model the last finished batch ran on
        if standing.last_data is None:  # batch 1: cold, or learner.warm_start's source
            initial = self.estimator.initial_model()
            model, u_prev, self.recorder.warm_start = batch1_candidate(self.cfg, initial)
            self.candidate = (model, u_prev)
        else:
            self.candidate = self._estimate(standing.last_data, standing.ran_on)
        self.run_model = self.candidate  # what the MPC has for the run in progress
        self.fresh_start = standing.next_batch == 1 and standing.next_attempt == 1
        self.faults = self._aborted_attempts(standing.next_batch)  # of the batch in progress
        t = Timeouts(**{field: float(self.get_parameter(name).value)
                        for name, (field, _) in TIMEOUT_PARAMS.items()},
                     max_attempts=int(self.get_parameter('max_attempts').value))
        self.sup = BatchSupervisor(self.B, self.K, t, standing.next_batch,
                                   standing.next_attempt, time.monotonic())
        self.batch = standing.next_batch
        summary = self.out_dir / 'summary.json'
        self.recorded_at = summary.stat().st_mtime if summary.is_file() else 0.0
        self.restarts_seen: set = set()
        self.measurements.follow((0, 0))
        self.proposals.follow((0, 0))
        self.picked_up = True
        if standing.next_batch > 1 or standing.next_attempt > 1:
            self.get_logger().info(f'picked up the campaign at batch {standing.next_batch} '
                                   f'attempt {standing.next_attempt}')

    def _fresh_records(self) -> None:
        self.writer = None
        self.writer_run = None  # (batch, attempt) the open log is of
        self.drops = Drops()
        self.failures: list[dict] = []
        self.report: dict = {}
        self.last_stamp = None  # sim time of the run's last sample
        self.run_started_wall = 0.0
        self.calls: dict = {}  # the last service call of each kind (push, start)
        self.kept_reason = ''  # why the MPC kept the old model for the run, if it did
        self.batch = 0
        self.counts = {'measurements': 0, 'inputs': 0}  # passive: of the batch
        self.end_seen_at = None

    def activate(self) -> None:
        if self.supervise and not self.picked_up:  # deactivated since: from the folder again
            self._fresh_records()
            self._pick_up()
        held, self.held_reports = self.held_reports, []  # recorded now, as if just heard
        for raw in held:
            self.recorders[names.SUPERVISOR_EVENT](raw)
        self._arm_tick()

    def deactivate(self) -> None:
        """Stop supervising: a batch's open log is finished, marked incomplete, and set
        aside as an aborted attempt when this learner (or the next) picks up again."""
        self._close_log('the learner was deactivated mid-batch')
        self.picked_up = False
        self._arm_tick()

    def cleanup(self) -> None:
        self._close_log('the learner was stopped mid-batch')
        self.picked_up = False

    def health_values(self) -> dict:  # /diagnostics, 1 Hz
        return {'phase': self.sup.phase.value if self.supervise else self.state,
                'batch': self.batch, 'log': str(self.writer.tmp_path) if self.writer else '',
                'log_bytes': diagnostics.file_bytes(self.writer.tmp_path if self.writer
                                                    else ''),
                'last_estimate_batch': (self.candidate[0] if self.supervise
                                        else self.model).batch,
                'model_update': f'kept: {self.kept_reason}' if self.kept_reason else 'accepted',
                'failures': len(self.failures), 'dropped': self.drops.total()}

    # --- recording -------------------------------------------------------------------
    def _recorder_for(self, topic: str):
        cls = RECORDED[topic][0]

        def record(raw: bytes) -> None:
            if not self.active:
                # the launcher's restart reports come once, as transient-local history when
                # this subscription is made (at configure): kept for when it takes part
                if topic == names.SUPERVISOR_EVENT and self.configured:
                    self.held_reports.append(raw)
                return
            log_ns = time.time_ns()
            msg = deserialize_message(raw, cls)
            header = getattr(msg, 'header', None)
            pub_ns = stamp_ns(header.stamp) if header is not None else log_ns
            if not self.supervise:
                self._passive_record(topic, msg, raw, log_ns, pub_ns)
                return
            if topic not in (names.CLOCK, diagnostics.TOPIC):
                reason = self.auth.rejection(msg)
                if reason:
                    self.drops.add(topic, reason)
                    return
                if not self._fits(topic, msg):
                    return
            if self.writer is not None:
                self.writer.write(topic, raw, log_ns, pub_ns)
            self._heard(topic, msg)
        return record

    def _recording(self) -> bool:
        return self.writer is not None and self.sup.phase in (Phase.STARTING, Phase.RUNNING)

    def _fits(self, topic: str, msg) -> bool:
        """Sequence checks of what the supervisor counts; a misfit is dropped and counted."""
        run = self.sup.run
        if topic in (names.MEASUREMENT, names.CONTROL_INPUT) and not self._recording():
            # signed samples of a run this learner does not record (one a learner before
            # it started, or the end of one it aborted): the campaign's own, not strays
            return False
        if topic == names.MEASUREMENT:
            reason = self.measurements.rejection(msg.batch, msg.attempt, msg.sample, len(msg.y))
        elif topic == names.CONTROL_INPUT:
            reason = self.proposals.rejection(msg.batch, msg.attempt, msg.sample, len(msg.u))
        elif topic in (names.BATCH_EVENT, names.MPC_EVENT):
            # signed events of other runs are history (transient local), not strays
            return (msg.batch, msg.attempt) == run and self._recording()
        elif topic == names.SUPERVISOR_EVENT:
            return self._new_restart(msg)
        else:
            return True
        if reason:
            self.drops.add(topic, reason)
            return False
        return True

    def _heard(self, topic: str, msg) -> None:
        now = time.monotonic()
        if topic == names.MEASUREMENT:
            self.measurements.accept(msg.sample)
            if msg.sample == self.K:
                self.last_stamp = stamp_ns(msg.header.stamp)
            self._do(self.sup.measurement(msg.sample, msg.input_status ==
                                          Measurement.INPUT_FRESH, now))
        elif topic == names.CLOCK:
            if stamp_ns(msg.clock) == self.last_stamp:
                self._do(self.sup.clock_of_last_sample(now))
        elif topic == names.CONTROL_INPUT:
            self.proposals.accept(msg.sample)
            self._do(self.sup.proposal(msg.sample, now))
        elif topic == names.BATCH_EVENT and msg.event == BatchEvent.END:
            self._do(self.sup.end(now))
        elif topic == names.BATCH_EVENT and msg.event == BatchEvent.ABORTED:  # it left the run
            reason = json.loads(msg.detail_json or '{}').get('reason', 'the plant aborted')
            self._do(self.sup.abort_now(reason, now))
        elif topic == names.MPC_EVENT and msg.event == BatchEvent.REPORT:
            self.report = json.loads(msg.detail_json or '{}')
            self._do(self.sup.report(now))
        elif topic == names.SUPERVISOR_EVENT and msg.event == BatchEvent.NODE_RESTARTED:
            detail = json.loads(msg.detail_json or '{}')
            self.faults.append({'kind': 'node_restart', **detail})
            if detail.get('node') == 'plant':  # the run died with the plant
                self._do(self.sup.abort_now('the plant was replaced', now))

    def _new_restart(self, msg) -> bool:
        """A restart the record does not hold yet: later than the last finished batch
        (older ones are in its entry already), and heard once."""
        detail = json.loads(msg.detail_json or '{}')
        key = (detail.get('node'), detail.get('pid_new'))
        if key in self.restarts_seen or detail.get('restarted_at_wall', 0) < self.recorded_at:
            return False
        self.restarts_seen.add(key)
        return True

    def _open_log(self, run) -> None:
        """The log of `run`: batch_NNN.mcap once finished (.tmp while it is written)."""
        if self.writer is not None and self.writer_run == run:
            return  # the same run's push sent again
        self.writer = BatchLogWriter(batch_log_path(self.out_dir, run[0]), batch=run[0],
                                     custom_data={'attempt': run[1]})
        self.writer_run = run
        for topic, (_, type_name, profile) in RECORDED.items():
            self.writer.add_topic(topic, type_name, qos.describe(profile))

    # --- what the supervisor decided ---------------------------------------------------
    def on_tick(self) -> None:
        if not self.active:
            return
        if not self.supervise:
            self._passive_tick()
            return
        now = time.monotonic()
        if self.sup.phase == Phase.WAITING_FOR_GRAPH and self._graph_ready():
            self._do(self.sup.graph_ready(now))
        self._do(self.sup.tick(now))

    def _do(self, actions) -> None:
        for a in actions:
            getattr(self, f'_act_{a.kind}')(a)
        self._arm_tick()

    def _tick_period(self) -> float:
        """Seconds until the supervisor's tick can change something: TICK_S in every
        phase with a retry, a call or the graph to watch; in a running batch, until its
        one timeout (no sample for sample_s, no END for end_s after the last sample, no
        report for report_s after END), at most TICK_IDLE_S."""
        if not self.supervise:
            return TICK_S
        phase = self.sup.phase
        if not self.active or phase in (Phase.DONE, Phase.FAILED):
            return TICK_IDLE_S
        if phase != Phase.RUNNING:
            return TICK_S
        r, t = self.sup.record, self.sup.t
        if not r.all_samples():
            due = r.last_at + t.sample_s
        elif r.end_at is None:
            due = r.last_at + t.end_s
        else:
            due = r.end_at + t.report_s
        return min(max(due - time.monotonic(), TICK_S), TICK_IDLE_S)

    def _arm_tick(self) -> None:
        """The tick timer at _tick_period from now, if that changed its period."""
        if not self.configured:
            return
        ns = int(self._tick_period() * 1e9)
        if abs(ns - self.tick_ns) > 1_000_000:
            self.tick_ns = ns
            self.timer.timer_period_ns = ns
            self.timer.reset()

    def _graph_ready(self) -> bool:
        """Services up and the sample topics wired: plant -> (MPC, learner) and
        MPC -> (plant, learner). Volatile samples published before discovery is done
        would be lost, and a lockstep plant would wait for an input that never comes."""
        return (self.start_client.service_is_ready() and self.update_client.service_is_ready()
                and self.count_publishers(names.MEASUREMENT) >= 1
                and self.count_subscribers(names.MEASUREMENT) >= 2
                and self.count_publishers(names.CONTROL_INPUT) >= 1
                and self.count_subscribers(names.CONTROL_INPUT) >= 2
                and (not self.get_parameter('launcher_events').value
                     or self.count_publishers(names.SUPERVISOR_EVENT) >= 1))

    def _signed_model(self, run, model, u_prev) -> ModelUpdate:
        msg = model_to_msg(model.copy(batch=run[0]), self.method, run[1], u_prev)
        msg.header.stamp = self.get_clock().now().to_msg()
        return self.auth.sign(msg)

    def _act_push(self, a) -> None:
        """Open the run's log, publish the model (it is recorded there), send it."""
        run = (a.batch, a.attempt)
        self.batch = a.batch
        self._open_log(run)
        msg = self._signed_model(run, *self.candidate)
        self.pub_model.publish(msg)
        if not self.update_client.service_is_ready():
            self._do(self.sup.model_answer(False, 'no answer: the MPC service is not up',
                                           time.monotonic()))
            return
        self.update_client = self._fresh_client(self.update_client, UpdateModel,
                                                names.UPDATE_MODEL, self.calls.get('push'))
        future = self.calls['push'] = self.update_client.call_async(
            UpdateModel.Request(model=msg))
        future.add_done_callback(lambda f: self._on_model_answer(run, f))

    def _on_model_answer(self, run, future) -> None:
        if self.sup.run != run or self.sup.phase != Phase.PUSHING:
            return  # an answer to a push sent again since
        res = future.result()
        now = time.monotonic()
        accepted = res is not None and res.accepted
        reason = '' if res is None else res.reason
        actions = self.sup.model_answer(accepted, reason, now)
        if self.sup.phase != Phase.STARTING:
            self._do(actions)  # deferred or failed
            return
        if accepted:
            self.run_model = self.candidate
            detail = {'method': self.method}
            if self.kept_reason:
                detail['kept'] = self.kept_reason
            self._event(BatchEvent.MODEL_ACCEPTED, run, detail)
        else:
            self.get_logger().error(f'model for batch {run[0]} rejected: {reason}; '
                                    'the MPC keeps the old model')
            self.failures.append({'batch': run[0], 'stage': 'update', 'reason': reason})
            self.kept_reason = reason
            kept = self.ran_on.copy(batch=run[0]) if self.ran_on is not None \
                else self.estimator.initial_model()
            self.run_model = (kept, self.candidate[1])
            self._event(BatchEvent.MODEL_KEPT, run, {'reason': reason})
        self._do(actions)

    def _act_start(self, a) -> None:
        run = (a.batch, a.attempt)
        self.run_started_wall = time.time()
        self.measurements.follow(run)
        self.proposals.follow(run)
        self.report = {}
        self.last_stamp = None
        if not self.start_client.service_is_ready():
            self._do(self.sup.start_answer(False, 'no answer: the plant service is not up',
                                           time.monotonic()))
            return
        req = self.auth.sign(StartBatch.Request(batch=a.batch, attempt=a.attempt,
                                                scenario_json=''))
        self.start_client = self._fresh_client(self.start_client, StartBatch,
                                               names.START_BATCH, self.calls.get('start'))
        future = self.calls['start'] = self.start_client.call_async(req)
        future.add_done_callback(lambda f: self._on_started(run, f))

    def _fresh_client(self, client, srv_type, name: str, last_call):
        """The client again, or a new one if its last call was never answered: a client
        whose first requests crossed discovery can stay deaf to the answers."""
        if last_call is None or last_call.done():
            return client
        self.get_logger().warn(f'no answer on {name}: calling through a new client')
        self.destroy_client(client)
        return self.create_client(srv_type, name)

    def _on_started(self, run, future) -> None:
        if self.sup.run != run or self.sup.phase != Phase.STARTING:
            return
        res = future.result()
        if res is not None and res.accepted and res.n_samples != self.K:
            self._do(self.sup.fail(f'plant runs {res.n_samples} samples per batch, config '
                                   f'says {self.K}', time.monotonic()))
            return
        self._do(self.sup.start_answer(res is not None and res.accepted,
                                       '' if res is None else res.reason, time.monotonic()))

    def _act_abort(self, a) -> None:
        """Set the cut run's log aside as an incomplete attempt; the batch runs again."""
        self.get_logger().error(f'batch {a.batch} attempt {a.attempt} aborted: {a.reason}')
        tmp = self.writer.close_incomplete(a.reason)
        self.writer = None
        dest = next_attempt_path(self.out_dir, a.batch)
        tmp.replace(dest)
        self.faults.append({'kind': 'aborted_attempt', 'attempt': a.attempt,
                            'reason': a.reason, 'log': dest.name,
                            'dropped': self.drops.take()})
        self.measurements.follow((0, 0))
        self.proposals.follow((0, 0))
        self._event(BatchEvent.ABORTED, (a.batch, a.attempt), {'reason': a.reason,
                                                                'log': dest.name})
        self._do(self.sup.aborted(time.monotonic()))

    def _act_finish(self, a) -> None:
        run = (a.batch, a.attempt)
        path = self.writer.close()
        self.writer = None
        try:
            log = read_batch_log(path)
            data, results, end = batch_from_log(log, self.cfg, a.batch)
        except Exception as exc:  # a broken log must not end the campaign silently
            self._do(self.sup.fail(f'batch {a.batch}: cannot read back {path}: {exc}',
                                   time.monotonic()))
            return
        if a.reason:
            self.faults.append({'kind': 'missing_end', 'reason': a.reason})
        entry = self._record(run, data, results, end, path)
        self.get_logger().info(f'batch {a.batch}/{self.B}: error_norm {entry["error_norm"]:.6g}')
        self.ran_on = self.run_model[0]
        self.candidate = self._estimate(data, self.ran_on, a.batch)
        actions = self.sup.learned(time.monotonic())
        if self.sup.phase == Phase.DONE:
            self._do(actions)
            return
        self._event(BatchEvent.END, run, {'entry': entry})
        self._do(actions)

    def _estimate(self, data, ran_on, batch: int | None = None):
        """(model, memory) for the batch after `data`; the old model if the estimator fails."""
        self.kept_reason = ''
        try:
            model = self.estimator.update(data, ran_on)
        except Exception as exc:  # the estimator failed: keep the model, go on
            self.kept_reason = f'{type(exc).__name__}: {exc}'
            self.get_logger().error(f'estimator failed after batch {data.batch}: '
                                    f'{self.kept_reason}')
            self.failures.append({'batch': data.batch + 1, 'stage': 'estimate',
                                  'reason': self.kept_reason})
            model = ran_on.copy(batch=data.batch + 1)
        return model, np.asarray(data.u, float)[:, 0].copy()

    def _record(self, run, data, results, end, path) -> dict:
        """The summary entry of the run: the batch as the plant ran it, and every fault."""
        truth = end.pop('truth', None)
        held, late = end.get('held_samples', []), end.get('late_inputs', [])
        faults = list(self.faults)
        if held:
            faults.append({'kind': 'held_samples', 'count': len(held), 'samples': held})
        if late:
            faults.append({'kind': 'late_inputs', 'count': len(late), 'samples': late})
        unrecorded = [k for k, r in enumerate(results) if r.status == UNRECORDED]
        if unrecorded:  # not degraded: the MPC ran those samples, only its copy is lost
            faults.append({'kind': 'unrecorded_proposals', 'count': len(unrecorded),
                           'samples': unrecorded})
        joined = self.report.get('joined_at')
        if joined is not None:
            faults.append({'kind': 'mpc_joined', 'sample': joined})
        dropped = {node: counts for node, counts in (
            ('plant', end.get('dropped')), ('mpc', self.report.get('dropped')),
            ('learner', self.drops.take())) if counts}
        if dropped:
            faults.append({'kind': 'dropped_messages', 'total': sum(
                sum(c.values()) for c in dropped.values()), 'by_node': dropped})
        # degraded: the run learned from was itself hit (a restart before it began, which
        # aborted an earlier attempt or came between batches, is in the faults only)
        degraded = bool(held or late or joined is not None
                        or any(f['kind'] == 'missing_end' or (
                            f['kind'] == 'node_restart'
                            and f.get('restarted_at_wall', 0) >= self.run_started_wall)
                            for f in self.faults))
        extra = {'loop_latency_ms': end.get('loop_latency_ms'),
                 'missed_samples': end.get('missed_samples', 0),
                 'rejected_inputs': end.get('rejected_inputs', 0),
                 # the model this batch ran on: the new one, or the old one kept (and why)
                 'model_update': f'kept: {self.kept_reason}' if self.kept_reason else 'accepted',
                 'log': path.name, 'attempt': run[1], 'faults': faults, 'degraded': degraded,
                 'dropped': merge_counts(*dropped.values())}
        # qp_solve_us and fallback_count come from `results` (batch_entry): the held
        # samples' results have no solve time and count as fallbacks
        entry = self.recorder.record(data, self.run_model[0], results, truth, extra=extra)
        self.faults = []
        self.recorded_at = time.time()
        return entry

    def _aborted_attempts(self, batch: int) -> list[dict]:
        """Faults of the attempts of `batch` that a learner before this one set aside."""
        return [{'kind': 'aborted_attempt', 'attempt': i + 1, 'log': p.name,
                 'reason': 'set aside when the campaign was picked up'}
                for i, p in enumerate(attempts_recorded(self.out_dir, batch))]

    def _act_fail(self, a) -> None:
        self.get_logger().error(a.reason)
        self.failures.append({'batch': a.batch, 'stage': 'campaign', 'reason': a.reason})
        self._event(BatchEvent.CAMPAIGN_DONE, (a.batch, a.attempt),
                    {'error': a.reason, 'failures': self.failures})
        # a learner that gave up has nothing left to do: it ends (exit code 1) once the
        # event had time to reach the launcher, also when no launcher is there to stop it
        self.create_timer(2.0, self._exit_failed, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _exit_failed(self) -> None:
        raise SystemExit(1)

    def _act_done(self, a) -> None:
        entry = self.recorder.entries[-1] if self.recorder.entries else None
        self._event(BatchEvent.CAMPAIGN_DONE, (a.batch, a.attempt),
                    {'entry': entry, 'failures': self.failures})

    def _event(self, kind: int, run, detail: dict) -> None:
        # out_dir names the campaign, so a launcher follows only its own learner
        detail = {**detail, 'out_dir': str(self.out_dir)}
        ev = BatchEvent(batch=run[0], attempt=run[1], event=kind, n_samples=self.K,
                        detail_json=json.dumps(detail, default=float))
        ev.header.stamp = self.get_clock().now().to_msg()
        if not self.supervise:
            ev.header.frame_id = PASSIVE_FRAME
        self.pub_event.publish(self.auth.sign(ev))

    # --- an MPC that (re)starts ----------------------------------------------------------
    def on_get_model(self, request, response):
        if not self.active:
            response.ok, response.reason = False, f'waiting: the learner is {self.lifecycle_state}'
            return response
        if self.sup.phase in (Phase.DONE, Phase.FAILED) or (
                self.fresh_start and self.sup.phase == Phase.WAITING_FOR_GRAPH):
            response.ok, response.reason = False, f'campaign {self.sup.phase.value}'
            return response
        model, u_prev = self.run_model if self.sup.phase in (
            Phase.STARTING, Phase.RUNNING) else self.candidate
        response.ok = True
        response.running = self.sup.phase in (Phase.STARTING, Phase.RUNNING)
        response.model = self._signed_model(self.sup.run, model, u_prev)
        return response

    # --- passive: a replay -------------------------------------------------------------
    def _passive_record(self, topic, msg, raw, log_ns, pub_ns) -> None:
        header = getattr(msg, 'header', None)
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

    def _passive_open(self, batch: int) -> None:
        """A message of a later batch: that batch's log starts here (the live learner's
        batch b file begins with its /learner/model for b)."""
        if self.writer is not None:
            self.get_logger().error(f'batch {self.batch}: batch {batch} began before its END '
                                    f'({self.counts}); learning from what was recorded')
            self._passive_finish()
        self.writer = BatchLogWriter(batch_log_path(self.out_dir, batch), batch=batch)
        for topic, (_, type_name, profile) in RECORDED.items():
            self.writer.add_topic(topic, type_name, qos.describe(profile))
        self.counts = {'measurements': 0, 'inputs': 0}
        self.end_seen_at = None
        self.batch = batch
        self.state = 'recording'

    def _passive_tick(self) -> None:
        if self.writer is None or self.end_seen_at is None:
            return
        complete = self.counts['measurements'] >= self.K + 1
        if complete or time.monotonic() - self.end_seen_at > \
                self.get_parameter('end_timeout_s').value:
            self._passive_finish()

    def _passive_finish(self) -> None:
        """The live learner's step after a batch, without the plant or the MPC."""
        batch = self.batch
        path = self.writer.close()
        self.writer = None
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
        entry = self.recorder.record(data, ran_on, results, truth, extra=extra)
        try:
            model = self.estimator.update(data, ran_on)
        except Exception as exc:
            reason = f'{type(exc).__name__}: {exc}'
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
        self._event(BatchEvent.END, (batch, 1), {'entry': entry, 'estimate': out.name})

    # --- status, shutdown ----------------------------------------------------------------
    def on_status(self, request, response):
        response.node = self.get_fully_qualified_name()
        if self.supervise:
            response.state = self.sup.phase.value
            model = self.run_model[0]
        else:
            response.state, model = self.state, self.model
        response.batch = self.batch
        response.sample = max(self.measurements.last + 1, 0)
        response.detail_json = json.dumps({'failures': self.failures,
                                           'attempt': self.sup.attempt if self.supervise else 1,
                                           'dropped': self.drops.total(),
                                           'model_batch': model.batch,
                                           'theta_hat_mean': float(np.mean(model.theta_hat))})
        return response

    def _close_log(self, reason: str) -> None:
        """An unfinished batch's log is finished under its .tmp name, marked incomplete,
        so nothing recorded is lost and every batch_NNN.mcap stays a whole batch; the next
        pick-up of this folder sets it aside as an aborted attempt."""
        if self.writer is not None:
            self.writer.close_incomplete(reason)
            self.writer = None


def main(args=None):
    return run_node(LearnerNode, args)


if __name__ == '__main__':
    import sys
    sys.exit(main())
