"""The live learner, the campaign's batch engine: records every topic of a batch into one
MCAP file per batch (recorder.py), runs the configured estimator between batches on the
batch read back from that file, pushes the model for the next batch (with the MPC's
memory: the input the plant applied) to the MPC, and starts the next batch.

It wires the campaign's batch supervisor (mlmpc_core.supervision, which decides) to the
graph: it records only messages that are signed by the campaign and fit the run in
progress (mlmpc_core.sequence), counts the rest, and carries out the supervisor's actions.
At start-up it rebuilds where the campaign stands from its run folder (recovery.py), so a
replaced learner, or a resumed campaign, goes on after the last finished batch. A run cut
short (the plant died, or a coordinator said its host was lost: coordinated.py) is set
aside as an incomplete attempt and the batch runs again; under a coordinator no new run
begins while it is away. An MPC that (re)starts asks it for the model of the batch in
progress (/learner/get_model).

As the batch engine of the unit's ISA-88 phase model (mlmpc_core.phase) it sends RESET
(/plant/command) and START (StartBatch) for every run; the plant owns the state. A run an
operator STOPped or ABORTed is kept as a cut attempt, never learned from, and the batch
runs again; a run an operator held is learned from, marked degraded (mlmpc_core.faults).
"""
from __future__ import annotations

import json
import time

import numpy as np

from mlmpc_core.answers import status_of
from mlmpc_core.campaign import CampaignRecorder
from mlmpc_core.faults import Fault
from mlmpc_core.methods import make_learner
from mlmpc_core.plants import io_sizes
from mlmpc_core.supervision import Abort, BatchSupervisor, Done, Fail, Finish, Phase, Push, \
    Start
from mlmpc_interfaces.msg import BatchEvent, Measurement, ModelUpdate
from mlmpc_interfaces.srv import GetModel, GetStatus, UpdateModel
from mlmpc_learner.bag import BatchLogError, read_batch_log
from mlmpc_learner.coordinated import Coordinated, declare_coordinator
from mlmpc_learner.events import learner_event
from mlmpc_learner.learner_params import declare_out_dir, declare_timeouts, read_setup, \
    read_timeouts
from mlmpc_learner.log_tools import batch_from_log
from mlmpc_learner.recorder import BatchRecorder
from mlmpc_learner.recovery import attempts_recorded, batch_log_path, next_attempt_path, \
    recover
from mlmpc_learner.run_entry import run_extra
from mlmpc_learner.run_filter import RunFilter
from mlmpc_learner.run_models import RunModels
from mlmpc_learner.run_start import RunStarter
from mlmpc_learner.service_call import ServiceCall
from mlmpc_learner.tick import TickTimer, steady_timer
from mlmpc_learner.warm_start import batch1_candidate
from mlmpc_ros import diagnostics, names, qos
from mlmpc_ros.answer import ACCEPTED, REFUSED, RETRY_LATER, answer
from mlmpc_ros.convert import model_to_msg, stamp_ns
from mlmpc_ros.managed import ManagedNode
from mlmpc_ros.params import declare, watch_parameters


class LiveLearnerNode(ManagedNode):
    def __init__(self, **node_options):
        super().__init__('learner', 'learner', **node_options)
        self.checks = {**declare_out_dir(self), **declare_timeouts(self)}
        declare(self, 'launcher_events', False, 'a launcher supervises the nodes: wait for '
                f'its {names.SUPERVISOR_EVENT} before the first batch, so restarts it reported '
                'before this learner started are in the record', read_only=True)
        declare(self, 'supervise', True, 'true: this live learner; false: the passive '
                'learner (passive_learner_node), which learner_node starts instead',
                read_only=True)
        self.checks['supervise'] = (lambda v: v is True, 'false runs passive_learner_node')
        self.checks.update(declare_coordinator(self))
        watch_parameters(self, self.checks)
        self.recorder: BatchRecorder | None = None
        self.picked_up = False
        # the supervisor's actions, by type
        self.handlers = {Push: self._push, Start: self._start, Finish: self._finish,
                         Abort: self._abort, Fail: self._fail, Done: self._done}

    def configure(self) -> None:
        self.cfg, self.auth, self.out_dir = read_setup(self)

        self.method = self.cfg.learner.method
        self.B = int(self.cfg.batches)
        self.K = self.cfg.n_samples
        self.io_sizes = io_sizes(self.cfg)
        self.estimator = make_learner(self.cfg)
        self._fresh_records()
        self._pick_up()

        self.pub_model = self.create_publisher(ModelUpdate, names.MODEL, qos.EVENT)
        self.pub_event = self.create_publisher(BatchEvent, names.LEARNER_EVENT,
                                               qos.EVENT)
        self.recorder = BatchRecorder(self, self._heard)
        self.starter = RunStarter(self, self.auth, self._on_started)
        self.update_call = ServiceCall(self, UpdateModel, names.UPDATE_MODEL)
        self.create_service(GetStatus, names.status_service('learner'), self.on_status)
        self.create_service(GetModel, names.GET_MODEL, self.on_get_model)
        self.ticks = TickTimer(self, self.on_tick)
        self.coordinated = Coordinated(self, self._do, self.starter.reset_call)
        self.get_logger().info(f'learner: method {self.method}, {self.B} batches -> '
                               f'{self.out_dir}')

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
        self.summary = CampaignRecorder(self.cfg, self.out_dir, standing.entries)
        self.models = RunModels(self.estimator, standing.ran_on)
        if standing.last_data is None:  # batch 1: cold, or learner.warm_start's source
            initial = self.estimator.initial_model()
            model, u_prev, self.summary.warm_start = batch1_candidate(self.cfg, initial)
            self.models.candidate = (model, u_prev)
        else:
            self._estimated(self.models.estimate(standing.last_data), standing.last_data.batch)
        self.models.accepted()  # what the MPC has for the run in progress
        self.fresh_start = standing.next_batch == 1 and standing.next_attempt == 1
        # faults of the batch in progress: attempts a learner before this one set aside
        self.faults = [Fault.set_aside(i + 1, p.name) for i, p in
                       enumerate(attempts_recorded(self.out_dir, standing.next_batch))]
        self.sup = BatchSupervisor(self.B, self.K, read_timeouts(self), standing.next_batch,
                                   standing.next_attempt, time.monotonic())
        self.batch = standing.next_batch
        summary = self.out_dir / 'summary.json'
        self.filter = RunFilter(self.auth, self.K, *self.io_sizes,
                                summary.stat().st_mtime if summary.is_file() else 0.0)
        self.picked_up = True
        if standing.next_batch > 1 or standing.next_attempt > 1:
            self.get_logger().info(f'picked up the campaign at batch {standing.next_batch} '
                                   f'attempt {standing.next_attempt}')

    def _fresh_records(self) -> None:
        self.log_run = None  # (batch, attempt) the open log is of
        self.failures: list[dict] = []
        self.report: dict = {}
        self.last_stamp = None  # sim time of the run's last sample
        self.cut_stopped = False  # the run being cut was STOPPED by an operator
        self.run_started_wall = 0.0
        self.batch = 0

    def activate(self) -> None:
        if not self.picked_up:  # deactivated since: from the folder again
            self._fresh_records()
            self._pick_up()
            self.update_call.last = None
            self.starter.forget()
        self.coordinated.activated()
        self.recorder.release_held()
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
        return {'phase': self.sup.phase.value, 'batch': self.batch,
                'log': self.recorder.tmp_path,
                'log_bytes': diagnostics.file_bytes(self.recorder.tmp_path),
                'last_estimate_batch': self.models.candidate[0].batch,
                'model_update': self.models.model_update,
                'failures': len(self.failures), 'dropped': self.filter.drops.total()}

    # --- recording -------------------------------------------------------------------
    def _heard(self, topic: str, msg, raw: bytes, log_ns: int, pub_ns: int) -> None:
        if topic == names.SUPERVISOR_EVENT and msg.event == BatchEvent.ABORTED:
            reason = self.coordinated.host_cut(msg, self.sup.run, self._recording())
            if reason:  # a lost host cut the run: it runs again, as after the plant's death
                self.recorder.write(topic, raw, log_ns, pub_ns)
                self._do(self.sup.abort_now(reason, time.monotonic()))
            return
        if not self.filter.fits(topic, msg, self.sup.run, self._recording()):
            return
        self.recorder.write(topic, raw, log_ns, pub_ns)
        self._feed(topic, msg)

    def _recording(self) -> bool:
        return self.recorder.is_open and self.sup.phase in (Phase.STARTING, Phase.RUNNING)

    def _feed(self, topic: str, msg) -> None:
        """What the supervisor is told of a recorded message."""
        now = time.monotonic()
        if topic == names.MEASUREMENT:
            self.filter.measurements.accept(msg.sample)
            if msg.sample == self.K:
                self.last_stamp = stamp_ns(msg.header.stamp)
            self._do(self.sup.measurement(msg.sample, msg.input_status ==
                                          Measurement.INPUT_FRESH, now))
        elif topic == names.CLOCK:
            if stamp_ns(msg.clock) == self.last_stamp:
                self._do(self.sup.clock_of_last_sample(now))
        elif topic == names.CONTROL_INPUT:
            self.filter.proposals.accept(msg.sample)
            self._do(self.sup.proposal(msg.sample, now))
        elif topic == names.BATCH_EVENT and msg.event == BatchEvent.END:
            self._do(self.sup.end(now))
        elif topic == names.BATCH_EVENT and msg.event in (BatchEvent.ABORTED,
                                                          BatchEvent.STOPPED):  # run cut
            reason = json.loads(msg.detail_json or '{}').get('reason', 'the plant aborted')
            self.cut_stopped = msg.event == BatchEvent.STOPPED
            self._do(self.sup.abort_now(reason, now))
        elif topic == names.MPC_EVENT and msg.event == BatchEvent.REPORT:
            self.report = json.loads(msg.detail_json or '{}')
            self._do(self.sup.report(now))
        elif topic == names.SUPERVISOR_EVENT and msg.event == BatchEvent.NODE_RESTARTED:
            detail = json.loads(msg.detail_json or '{}')
            self.faults.append(Fault.node_restart(detail))
            if detail.get('node') == 'plant':  # the run died with the plant
                self._do(self.sup.abort_now('the plant was replaced', now))

    # --- what the supervisor decided ---------------------------------------------------
    def on_tick(self) -> None:
        if not self.active:
            return
        now = time.monotonic()
        if self.sup.phase == Phase.WAITING_FOR_GRAPH and self._graph_ready():
            self._do(self.sup.graph_ready(now))
        self._do(self.sup.tick(now))

    def _do(self, actions) -> None:
        for a in actions:
            self.handlers[type(a)](a)
        self._arm_tick()

    def _arm_tick(self) -> None:
        if self.configured:
            self.ticks.arm(self.sup, self.active)

    def _graph_ready(self) -> bool:
        """Services up and the sample topics wired: plant -> (MPC, learner) and
        MPC -> (plant, learner). Volatile samples published before discovery is done
        would be lost, and a lockstep plant would wait for an input that never comes."""
        return (self.starter.ready() and self.update_call.ready()
                and self.count_publishers(names.MEASUREMENT) >= 1
                and self.count_subscribers(names.MEASUREMENT) >= 2
                and self.count_publishers(names.CONTROL_INPUT) >= 1
                and self.count_subscribers(names.CONTROL_INPUT) >= 2
                and (not self.get_parameter('launcher_events').value
                     or self.count_publishers(names.SUPERVISOR_EVENT) >= 1))

    def signed_model(self, run, model, u_prev) -> ModelUpdate:
        msg = model_to_msg(model.copy(batch=run[0]), self.method, run[1], u_prev)
        msg.header.stamp = self.get_clock().now().to_msg()
        return self.auth.sign(msg)

    def _push(self, a: Push) -> None:
        """Open the run's log, publish the model (it is recorded there), send it."""
        run = (a.batch, a.attempt)
        self.batch = a.batch
        if not (self.recorder.is_open and self.log_run == run):  # not a push sent again
            self.recorder.open(batch_log_path(self.out_dir, run[0]), run[0],
                               custom_data={'attempt': run[1]})
            self.log_run = run
        msg = self.signed_model(run, *self.models.candidate)
        self.pub_model.publish(msg)
        if not self.update_call.ready():
            self._do(self.sup.model_answer(RETRY_LATER, 'no answer: the MPC service is not up',
                                           time.monotonic()))
            return
        self.update_call.call(UpdateModel.Request(model=msg),
                              lambda f: self._on_model_answer(run, f))

    def _on_model_answer(self, run, future) -> None:
        if self.sup.run != run or self.sup.phase != Phase.PUSHING:
            return  # an answer to a push sent again since
        res = future.result()
        status = status_of(res)
        reason = '' if res is None else res.reason
        actions = self.sup.model_answer(status, reason, time.monotonic())
        if self.sup.phase != Phase.STARTING:
            self._do(actions)  # deferred or failed
            return
        if status == ACCEPTED:
            self.models.accepted()
            detail = {'method': self.method}
            if self.models.kept_reason:
                detail['kept'] = self.models.kept_reason
            self._event(BatchEvent.MODEL_ACCEPTED, run, detail)
        else:
            self.get_logger().error(f'model for batch {run[0]} rejected: {reason}; '
                                    'the MPC keeps the old model')
            self.failures.append({'batch': run[0], 'stage': 'update', 'reason': reason})
            self.models.refused(reason, run[0])
            self._event(BatchEvent.MODEL_KEPT, run, {'reason': reason})
        self._do(actions)

    def _start(self, a: Start) -> None:
        run = (a.batch, a.attempt)
        self.run_started_wall = time.time()
        self.filter.follow(run)
        self.report = {}
        self.last_stamp = None
        self.starter.start(run)  # RESET, then START (run_start.py)

    def _on_started(self, run, status, reason: str, res) -> None:
        if self.sup.run != run or self.sup.phase != Phase.STARTING:
            return
        if status == ACCEPTED and res.n_samples != self.K:
            self._do(self.sup.fail(f'plant runs {res.n_samples} samples per batch, config '
                                   f'says {self.K}', time.monotonic()))
            return
        self._do(self.sup.start_answer(status, reason, time.monotonic()))

    def _abort(self, a: Abort) -> None:
        """Set the cut run's log aside as an incomplete attempt; the batch runs again."""
        self.get_logger().error(f'batch {a.batch} attempt {a.attempt} aborted: {a.reason}')
        tmp = self.recorder.close_incomplete(a.reason)
        dest = next_attempt_path(self.out_dir, a.batch)
        tmp.replace(dest)
        self.faults.append(Fault.aborted_attempt(a.attempt, a.reason, dest.name,
                                                 self.filter.drops.take(), self.cut_stopped))
        self.cut_stopped = False
        self.filter.follow((0, 0))
        self._event(BatchEvent.ABORTED, (a.batch, a.attempt), {'reason': a.reason,
                                                                'log': dest.name})
        self.coordinated.next_run(self.sup.aborted)

    def _finish(self, a: Finish) -> None:
        run = (a.batch, a.attempt)
        path = self.recorder.close()
        try:
            log = read_batch_log(path)
            data, results, end = batch_from_log(log, self.cfg, a.batch)
        except Exception as exc:  # a broken log must not end the campaign silently
            self._do(self.sup.fail(f'batch {a.batch}: cannot read back {path}: {exc}',
                                   time.monotonic()))
            return
        if a.reason:
            self.faults.append(Fault.missing_end(a.reason))
        entry = self._record(run, data, results, end, path)
        self.get_logger().info(f'batch {a.batch}/{self.B}: error_norm {entry["error_norm"]:.6g}')
        self._estimated(self.models.learned(data), data.batch)
        if a.batch < self.B:  # the last one's entry goes with CAMPAIGN_DONE
            self._event(BatchEvent.END, run, {'entry': entry})
        self.coordinated.next_run(self.sup.learned)

    def _estimated(self, failure: str, batch: int) -> None:
        """An estimator that failed after `batch` kept the model: the campaign goes on."""
        if failure:
            self.get_logger().error(f'estimator failed after batch {batch}: {failure}')
            self.failures.append({'batch': batch + 1, 'stage': 'estimate', 'reason': failure})

    def _record(self, run, data, results, end, path) -> dict:
        """The summary entry of the run: the batch as the plant ran it, and every fault."""
        truth = end.pop('truth', None)
        extra = run_extra(run[1], end, self.report, self.filter.drops.take(), results,
                          self.faults, self.run_started_wall, self.models.model_update, path.name)
        # qp_solve_us and fallback_count come from `results` (batch_entry): the held
        # samples' results have no solve time and count as fallbacks
        entry = self.summary.record(data, self.models.run[0], results, truth, extra=extra)
        self.faults = []
        self.filter.recorded_at = time.time()
        return entry

    def _fail(self, a: Fail) -> None:
        self.get_logger().error(a.reason)
        self.failures.append({'batch': a.batch, 'stage': 'campaign', 'reason': a.reason})
        self._event(BatchEvent.CAMPAIGN_DONE, (a.batch, a.attempt),
                    {'error': a.reason, 'failures': self.failures})
        # a learner that gave up has nothing left to do: it ends (exit code 1) once the
        # event had time to reach the launcher, also when no launcher is there to stop it
        steady_timer(self, 2.0, self._exit_failed)

    def _exit_failed(self) -> None:
        raise SystemExit(1)

    def _done(self, a: Done) -> None:
        entry = self.summary.entries[-1] if self.summary.entries else None
        self._event(BatchEvent.CAMPAIGN_DONE, (a.batch, a.attempt),
                    {'entry': entry, 'failures': self.failures})

    def _event(self, kind: int, run, detail: dict) -> None:
        self.pub_event.publish(learner_event(self, kind, run, self.K, detail, self.out_dir))

    # --- an MPC that (re)starts ----------------------------------------------------------
    def on_get_model(self, request, response):
        if not self.active:
            return answer(response, RETRY_LATER, f'waiting: the learner is '
                                                 f'{self.lifecycle_state}')
        if self.sup.phase in (Phase.DONE, Phase.FAILED) or (
                self.fresh_start and self.sup.phase == Phase.WAITING_FOR_GRAPH):
            return answer(response, REFUSED, f'campaign {self.sup.phase.value}')
        running = self.sup.phase in (Phase.STARTING, Phase.RUNNING)
        model, u_prev = self.models.run if running else self.models.candidate
        answer(response, ACCEPTED)
        response.running = running
        response.model = self.signed_model(self.sup.run, model, u_prev)
        return response

    # --- status, shutdown ----------------------------------------------------------------
    def on_status(self, request, response):
        answer(response, ACCEPTED)
        response.node = self.get_fully_qualified_name()
        response.state = self.sup.phase.value
        model = self.models.run[0]
        response.batch = self.batch
        response.sample = max(self.filter.measurements.last + 1, 0)
        response.detail_json = json.dumps({'failures': self.failures,
                                           'attempt': self.sup.attempt,
                                           'dropped': self.filter.drops.total(),
                                           'model_batch': model.batch,
                                           'theta_hat_mean': float(np.mean(model.theta_hat))})
        return response

    def _close_log(self, reason: str) -> None:
        """An unfinished batch's log is finished under its .tmp name, marked incomplete;
        the next pick-up of this folder sets it aside as an aborted attempt."""
        if self.recorder is not None:
            self.recorder.close_incomplete(reason)
