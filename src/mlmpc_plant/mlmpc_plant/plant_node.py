"""The plant node: simulates the configured batch plant (mlmpc_core.plants) and publishes a
measurement and /clock every sample; applies the MPC's input with a zero-order hold.

Each measurement also says what the plant applied over the interval that just ended
(u_applied, input_status): the MPC's input, fresh, or its safe input when none came in time
(missed) or the one that came was malformed. The record is built from that.

Timing modes (parameter `timing_mode`):
- lockstep: sim time; after publishing sample k the plant waits for the input of sample k
  before integrating to k+1. If none arrives within `input_timeout_s` of wall time it applies
  its safe input and counts a missed sample. Same seed, same numbers as the offline loop.
- realtime: a wall timer advances one sample every dt / rate_factor; a sample whose input
  had not arrived by then gets the safe input and is counted as missed. `sample_phase` in
  [0, 1) puts the samples at that fraction of the sample period on the wall clock (a batch
  begins at the next such instant): units that share a control host then spread their
  samples over the period instead of all sampling at once.

Safe input (`safe_input`): 'hold' keeps the last applied input; a number moves towards that
value as fast as the delta u bounds allow, inside the input bounds.

ISA-88 phase state (phase_commands.py): the plant owns the unit's state and serves
/plant/command (HOLD, RESTART, STOP, ABORT, RESET); StartBatch is START, from IDLE.
Each measurement carries the state, so the MPC pauses while the unit is held.

Lifecycle (mlmpc_ros.managed): configure builds the plant from the config; only an active
plant starts batches and takes inputs. Deactivated mid-batch it holds its safe input,
aborts the run (ABORTED), and the learner runs the batch again.
"""
from __future__ import annotations

import json
import sys
import time

import numpy as np
from rclpy.clock import Clock as RosClock, ClockType
from rosgraph_msgs.msg import Clock

from mlmpc_core.phase import Command, State
from mlmpc_core.plants import make_plant
from mlmpc_core.safe_input import parse_safe_input, safe_input
from mlmpc_core.sequence import Drops, start_rejection
from mlmpc_core.summary import jsonable
from mlmpc_core.run_end import end_detail
from mlmpc_interfaces.msg import BatchEvent, ControlInput, Measurement
from mlmpc_interfaces.srv import GetStatus, PlantCommand, StartBatch
from mlmpc_ros import names, qos
from mlmpc_ros.answer import ACCEPTED, REFUSED, RETRY_LATER, answer, loop_unwired
from mlmpc_ros.convert import measurement_to_msg, stamp
from mlmpc_ros.managed import ManagedNode
from mlmpc_ros.params import check_parameters, declare, read_auth, read_config, \
    watch_parameters
from mlmpc_ros.spin import run_node

from .phase_commands import PhaseCommands

TIMING_MODES = ('lockstep', 'realtime')


def phase_delay(phase: float, period: float, now: float) -> float:
    """Wall seconds from `now` (epoch s) to the next instant at `phase` of the period
    (0 for a phase < 0: no phase)."""
    if phase < 0:
        return 0.0
    return (phase * period - now) % period


class PlantNode(PhaseCommands, ManagedNode):
    def __init__(self, **node_options):
        super().__init__('plant', 'plant', **node_options)
        declare(self, 'timing_mode', 'lockstep', 'lockstep | realtime',
                constraints='one of: ' + ', '.join(TIMING_MODES))
        declare(self, 'input_timeout_s', 5.0,
                'lockstep: wall seconds to wait for an input before applying the safe one')
        declare(self, 'rate_factor', 1.0, 'realtime: sim seconds per wall second')
        declare(self, 'sample_phase', -1.0, 'realtime: where in the sample period, as a '
                'fraction in [0, 1) of the wall clock, the samples fall; < 0: wherever the '
                'batch starts')
        declare(self, 'min_measurement_subscribers', 2,
                'a batch starts only once this many readers (MPC, learner) are matched on '
                'the measurement topic, so sample 0 reaches them')
        declare(self, 'safe_input', 'hold', "input applied when none came in time: 'hold' "
                '(the last applied) or a value inside the input bounds')
        declare(self, 'held_sample_s', 0.5, 'lockstep: wall seconds per sample while an '
                'operator holds the unit (the process keeps evolving)')
        self.u_bounds = (-np.inf, np.inf)  # the config's, once configured

        def safe_ok(v):
            try:
                parse_safe_input(v, *self.u_bounds)
                return True
            except ValueError:
                return False
        self.checks = {
            'timing_mode': (lambda v: v in TIMING_MODES and not self.running,
                            f'must be one of {TIMING_MODES}, and not changed mid-batch'),
            'input_timeout_s': (lambda v: v > 0, 'must be > 0'),
            'held_sample_s': (lambda v: v > 0, 'must be > 0'),
            'rate_factor': (lambda v: v > 0 and not self.running,
                            'must be > 0, and not changed mid-batch'),
            'min_measurement_subscribers': (lambda v: v >= 0, 'must be >= 0'),
            'sample_phase': (lambda v: v < 1.0, 'must be < 1 (a fraction of the period; < 0: '
                             'off)'),
            'safe_input': (safe_ok, "must be 'hold' or a number inside the input bounds"),
        }
        self.running = False
        self.lockstep = True  # set from timing_mode at each batch start
        self.timer = None
        watch_parameters(self, self.checks)

    def configure(self) -> None:
        self.cfg = read_config(self)
        self.auth = read_auth(self)
        m = self.cfg.mpc
        self.u_bounds = (float(m.u_min), float(m.u_max))
        self.du_bounds = (float(m.du_min), float(m.du_max))
        check_parameters(self, self.checks)
        self.plant = make_plant(self.cfg)
        self.K = self.plant.n_samples
        self.sample_seconds = self.plant.dt * 60.0  # dt is in minutes; ROS time in seconds
        self.batch = self.attempt = 0
        self.last_started = None  # (batch, attempt) of the last run; None: a fresh plant
        self.k = 0
        self.u_last = np.array([float(m.u_init)])
        self.u_fresh = None  # input received for the current sample, if any
        self.published_at = 0.0  # perf_counter of the current sample's measurement
        self.drops = Drops()
        self._init_phase()
        self._reset_counts()
        self.wall = RosClock(clock_type=ClockType.STEADY_TIME)  # the plant drives sim time

        self.pub_meas = self.create_publisher(Measurement, names.MEASUREMENT, qos.SAMPLE)
        self.pub_event = self.create_publisher(BatchEvent, names.BATCH_EVENT, qos.EVENT)
        self.pub_clock = self.create_publisher(Clock, names.CLOCK, qos.CLOCK_PUB)
        self.create_subscription(ControlInput, names.CONTROL_INPUT, self.on_input, qos.SAMPLE)
        self.create_service(StartBatch, names.START_BATCH, self.on_start_batch)
        self.create_service(PlantCommand, names.PLANT_COMMAND, self.on_command)
        self.create_service(GetStatus, names.status_service('plant'), self.on_status)
        self.get_logger().info(
            f'plant {self.cfg.plant.kind}: {self.K} samples of {self.plant.dt} min, '
            f'timing {self.get_parameter("timing_mode").value}')

    def health_values(self) -> dict:  # /diagnostics, 1 Hz
        return {'batch': self.batch, 'attempt': self.attempt, 'sample': self.k,
                'running': self.running, 'phase': self.phase.state.value,
                'missed_samples': self.missed,
                'held_inputs': len(self.held), 'rejected_inputs': self.rejected_inputs,
                'late_inputs': len(self.late), 'dropped': self.drops.total()}

    def deactivate(self) -> None:
        """Leave a running batch safely: an ABORT by the lifecycle (the safe input is what
        the plant holds from now on; the learner runs the batch again). A plant that shuts
        down only stops: its process ends, which the launcher reports."""
        if not self.running:
            return
        if self.shutting_down:
            self.u_last = self._safe_input()
            self._stop()
            return
        self._changed(self.phase.command(Command.ABORT, 'lifecycle', self.k, time.time()))
        self._cut('lifecycle', f'the plant was deactivated at sample {self.k}')
        self.get_logger().warn(f'batch {self.batch} attempt {self.attempt}: deactivated at '
                               f'sample {self.k}; holding {self.u_last.tolist()}')

    def cleanup(self) -> None:
        self._stop()

    def _stop(self) -> None:
        self.running = False
        if self.timer is not None:
            self.destroy_timer(self.timer)
            self.timer = None

    def _replace_timer(self, period: float, callback) -> None:
        if self.timer is not None:
            self.destroy_timer(self.timer)
        self.timer = self.create_timer(period, callback, clock=self.wall)

    @property
    def missed(self) -> int:
        """Intervals of the batch that got the safe input because no input came in time."""
        return len(self.held) - self.rejected_inputs

    def _reset_counts(self) -> None:
        """Counts of one batch; what comes between batches goes to the next one's END."""
        self.latencies_ms: list[float] = []
        self.held: list[int] = []  # intervals that got the safe input
        self.operator_held: list[int] = []  # intervals an operator held (ISA-88 HELD)
        self.late: list[int] = []  # samples whose input came after the plant moved on
        self.rejected_inputs = 0

    # --- batch life cycle ------------------------------------------------------------
    def on_start_batch(self, request, response):
        response.n_samples, response.dt = self.K, float(self.plant.dt)
        if not self.active:  # configured, not (yet, or no longer) taking part
            return answer(response, RETRY_LATER, f'waiting: the plant is {self.lifecycle_state}')
        reason = self.auth.rejection(request)
        run = (int(request.batch), int(request.attempt))
        if not reason and self.running:  # the learner asks again once it has ended
            return answer(response, RETRY_LATER,
                          f'batch {self.batch} attempt {self.attempt} is still running')
        if not reason:
            reason = start_rejection(run, self.last_started)
        if not reason and (busy := self._start_allowed()):
            return answer(response, RETRY_LATER, busy)
        if reason:
            self.drops.add('start_batch', reason)
            self.get_logger().warn(f'start of batch {run[0]} attempt {run[1]} refused: '
                                   f'{reason}')
            return answer(response, REFUSED, reason)
        unwired = loop_unwired(self, self.pub_meas)
        if unwired:
            return answer(response, RETRY_LATER, unwired)
        try:
            scenario = json.loads(request.scenario_json) if request.scenario_json else {}
            if not isinstance(scenario, dict):
                raise ValueError('scenario_json must be a JSON object')
            m0 = self.plant.start_batch(run[0], **scenario)
        except (ValueError, TypeError) as exc:
            return answer(response, REFUSED, f'cannot start batch: {exc}')
        self.batch, self.attempt = run
        self.last_started = run
        self.k = 0
        self.u_last = np.array([float(self.cfg.mpc.u_init)])
        self.u_fresh = None
        self.running = True
        self._changed(self.phase.command(Command.START, 'learner', 0, time.time()))
        theta = float(self.plant.theta)  # NaN where the plant knows it only at the end
        start = json.dumps({'scenario': scenario,
                            'theta': theta if np.isfinite(theta) else None})
        self.lockstep = self.get_parameter('timing_mode').value == 'lockstep'
        if not self.lockstep:
            period = self.sample_seconds / self.get_parameter('rate_factor').value
            delay = phase_delay(self.get_parameter('sample_phase').value, period, time.time())
            if delay > 0.0:  # the batch begins at the unit's phase
                self.timer = self.create_timer(
                    delay, lambda: self._begin(start, m0, period), clock=self.wall)
            else:
                self._begin(start, m0, period)
        else:
            self._begin(start, m0)
        return answer(response, ACCEPTED)

    def _begin(self, start: str, m0, period: float | None = None) -> None:
        """START and sample 0; then the realtime tick every period, or (lockstep) the
        timeout that fires only when an input is late (reset at every measurement)."""
        self._event(BatchEvent.START, start)
        self._publish(m0, None, Measurement.INPUT_NONE)
        if period is not None:
            self._replace_timer(period, self.on_realtime_tick)
        else:
            self._replace_timer(self.get_parameter('input_timeout_s').value,
                                self.on_input_timeout)

    def _sim_seconds(self, k: int) -> float:
        # batches follow each other on one continuous sim clock
        return ((self.batch - 1) * self.K + k) * self.sample_seconds

    def _publish(self, m, u_applied, input_status: int) -> None:
        t = self._sim_seconds(m.k)
        msg = measurement_to_msg(m, t, self.attempt, u_applied, input_status)
        msg.phase = self.phase.state.value
        msg = self.auth.sign(msg)
        self.published_at = time.perf_counter()
        self.pub_meas.publish(msg)
        # /clock after the measurement: the MPC's executor then takes the sample first
        self.pub_clock.publish(Clock(clock=msg.header.stamp))

    def _event(self, kind: int, detail: str, missed: int = 0) -> None:
        ev = BatchEvent(batch=self.batch, attempt=self.attempt, event=kind, n_samples=self.K,
                        missed_samples=missed, detail_json=detail)
        ev.header.stamp = stamp(self._sim_seconds(self.k))
        self.pub_event.publish(self.auth.sign(ev))

    def _safe_input(self) -> np.ndarray:
        target = parse_safe_input(self.get_parameter('safe_input').value, *self.u_bounds)
        return safe_input(target, self.u_last, self.u_bounds, self.du_bounds)

    def _advance(self, u: np.ndarray, input_status: int) -> None:
        """Integrate over sample k with u held, publish sample k+1 with what was applied."""
        if input_status == Measurement.INPUT_OPERATOR_HOLD:
            self.operator_held.append(self.k)
        elif input_status != Measurement.INPUT_FRESH:
            self.held.append(self.k)
        self.u_last = u
        m = self.plant.step(u)
        self.k = m.k
        self.u_fresh = None
        if self.k >= self.K:  # the batch's time is up: COMPLETING -> COMPLETE
            self._phase_step(self.phase.complete)
            self._phase_step(self.phase.done)
        elif self.phase.state == State.RESTARTING:
            self._rejoined()
        if self.timer is not None and self.lockstep:
            self.timer.reset()
        self._publish(m, u, input_status)
        if self.k >= self.K:
            self._end_batch()

    def _end_batch(self) -> None:
        self._stop()
        missed = self.missed
        detail = end_detail(self, self.plant.truth(self.batch))
        self._event(BatchEvent.END, json.dumps(jsonable(detail)), missed)  # NaN -> null
        self.get_logger().info(f'batch {self.batch} attempt {self.attempt} done: missed '
                               f'{missed}, latency {detail["loop_latency_ms"]}')
        self._reset_counts()

    # --- inputs ----------------------------------------------------------------------
    def on_input(self, msg: ControlInput) -> None:
        if not self.active:
            return
        reason = self.auth.rejection(msg)
        if not reason and (not self.running or (msg.batch, msg.attempt)
                           != (self.batch, self.attempt)):
            reason = f'not the running batch: batch {msg.batch} attempt {msg.attempt}'
        if not reason and msg.sample > self.k:
            reason = f'from the future: sample {msg.sample}, the plant is at {self.k}'
        if reason:
            self.drops.add('control_input', reason)
            return
        if msg.sample < self.k:  # a real input that came after the plant moved on
            if msg.sample in self.held and msg.sample not in self.late:
                self.late.append(int(msg.sample))
            else:  # that sample had its input already: a copy (a replay)
                self.drops.add('control_input', f'duplicate: sample {msg.sample} already '
                               'had its input')
            return
        if self.held_by_operator:  # proposed before the MPC saw the hold
            self.drops.add('control_input', f'held by the operator: sample {msg.sample}')
            return
        u = np.array(msg.u, dtype=float)
        status = Measurement.INPUT_FRESH
        if u.shape != self.u_last.shape or not np.all(np.isfinite(u)):
            self.rejected_inputs += 1
            self.get_logger().warn(f'batch {self.batch} sample {self.k}: input {list(msg.u)} '
                                   'rejected (shape or non-finite); applying the safe input')
            u, status = self._safe_input(), Measurement.INPUT_REJECTED
        self.latencies_ms.append((time.perf_counter() - self.published_at) * 1e3)
        if self.lockstep:
            self._advance(u, status)
        else:
            self.u_fresh = (u, status)

    def on_input_timeout(self) -> None:
        if not self.running or self.held_by_operator:
            return
        u = self._safe_input()
        self.get_logger().warn(f'batch {self.batch} sample {self.k}: no input within '
                               f'{self.get_parameter("input_timeout_s").value} s; '
                               f'applying {u.tolist()}')
        self._advance(u, Measurement.INPUT_HELD)

    def on_realtime_tick(self) -> None:
        if not self.running:
            return
        if self.held_by_operator:
            self._advance(self._safe_input(), Measurement.INPUT_OPERATOR_HOLD)
        elif self.u_fresh is None:
            self._advance(self._safe_input(), Measurement.INPUT_HELD)
        else:
            self._advance(*self.u_fresh)

    def on_status(self, request, response):
        answer(response, ACCEPTED)
        response.node = self.get_fully_qualified_name()
        response.state = ('running' if self.running else 'idle') if self.active \
            else self.lifecycle_state
        response.batch, response.sample = self.batch, self.k
        response.missed_samples = self.missed
        response.rejected_measurements = 0
        response.detail_json = json.dumps({'attempt': self.attempt,
                                           'rejected_inputs': self.rejected_inputs,
                                           'late_inputs': len(self.late),
                                           'phase': self.phase.state.value,
                                           'dropped': self.drops.total(),
                                           'timing_mode': self.get_parameter('timing_mode').value})
        return response


def main(args=None):
    return run_node(PlantNode, args)


if __name__ == '__main__':
    sys.exit(main())
