"""The plant node: simulates the configured batch plant (mlmpc_core.plants) and publishes a
measurement and /clock every sample; applies the MPC's input with a zero-order hold.

Timing modes (parameter `timing_mode`):
- lockstep: sim time; after publishing sample k the plant waits for the input of sample k
  before integrating to k+1. If none arrives within `input_timeout_s` of wall time it holds
  the last input and counts a missed sample. Same seed, same numbers as the offline loop.
- realtime: a wall timer advances one sample every dt / rate_factor; the plant holds the
  last input it has; a sample whose own input had not arrived is counted as missed.
"""
from __future__ import annotations

import json
import sys
import time

import numpy as np
from rclpy.clock import Clock as RosClock, ClockType
from rclpy.node import Node
from rosgraph_msgs.msg import Clock

from mlmpc_core.plants import make_plant
from mlmpc_core.summary import jsonable
from mlmpc_core.trajectory_stats import median_p99
from mlmpc_interfaces.msg import BatchEvent, ControlInput, Measurement
from mlmpc_interfaces.srv import GetStatus, StartBatch
from mlmpc_ros import names, qos
from mlmpc_ros.convert import measurement_to_msg, stamp
from mlmpc_ros.params import declare, declare_config, enforce
from mlmpc_ros.spin import run_node

TIMING_MODES = ('lockstep', 'realtime')


def latency_stats(latencies_ms: list[float]) -> dict:
    return {**median_p99(latencies_ms), 'count': len(latencies_ms)}


class PlantNode(Node):
    def __init__(self):
        super().__init__('plant')
        self.cfg = declare_config(self)
        declare(self, 'timing_mode', 'lockstep', 'lockstep | realtime',
                constraints='one of: ' + ', '.join(TIMING_MODES))
        declare(self, 'input_timeout_s', 5.0,
                'lockstep: wall seconds to wait for an input before holding the last')
        declare(self, 'rate_factor', 1.0, 'realtime: sim seconds per wall second')
        declare(self, 'min_measurement_subscribers', 2,
                'a batch starts only once this many readers (MPC, learner) are matched on '
                'the measurement topic, so sample 0 reaches them')
        checks = {
            'timing_mode': (lambda v: v in TIMING_MODES and not self.running,
                            f'must be one of {TIMING_MODES}, and not changed mid-batch'),
            'input_timeout_s': (lambda v: v > 0, 'must be > 0'),
            'rate_factor': (lambda v: v > 0 and not self.running,
                            'must be > 0, and not changed mid-batch'),
            'min_measurement_subscribers': (lambda v: v >= 0, 'must be >= 0'),
        }
        self.running = False
        enforce(self, checks)

        self.plant = make_plant(self.cfg)
        self.K = self.plant.n_samples
        self.sample_seconds = self.plant.dt * 60.0  # dt is in minutes; ROS time in seconds
        self.batch = 0
        self.k = 0
        self.u_last = np.array([float(self.cfg['mpc']['u_init'])])
        self.u_fresh = None  # input received for the current sample, if any
        self.published_at = 0.0  # perf_counter of the current sample's measurement
        self.latencies_ms: list[float] = []
        self.missed = 0
        self.rejected_inputs = 0
        self.stale_inputs = 0
        self.timer = None
        self.wall = RosClock(clock_type=ClockType.STEADY_TIME)  # the plant drives sim time

        self.pub_meas = self.create_publisher(Measurement, names.MEASUREMENT, qos.SAMPLE)
        self.pub_event = self.create_publisher(BatchEvent, names.BATCH_EVENT, qos.EVENT)
        self.pub_clock = self.create_publisher(Clock, names.CLOCK, qos.CLOCK_PUB)
        self.create_subscription(ControlInput, names.CONTROL_INPUT, self.on_input, qos.SAMPLE)
        self.create_service(StartBatch, names.START_BATCH, self.on_start_batch)
        self.create_service(GetStatus, names.status_service('plant'), self.on_status)
        self.get_logger().info(
            f'plant {self.cfg["plant"]["kind"]}: {self.K} samples of {self.plant.dt} min, '
            f'timing {self.get_parameter("timing_mode").value}')

    # --- batch life cycle ------------------------------------------------------------
    def on_start_batch(self, request, response):
        response.n_samples, response.dt = self.K, float(self.plant.dt)
        if self.running:
            response.accepted, response.reason = False, f'batch {self.batch} is still running'
            return response
        need = self.get_parameter('min_measurement_subscribers').value
        have = self.pub_meas.get_subscription_count()
        if have < need:  # 'waiting' tells the caller to retry
            response.accepted = False
            response.reason = f'waiting for subscribers on {names.MEASUREMENT}: {have} of {need}'
            return response
        if self.count_publishers(names.CONTROL_INPUT) < 1:
            response.accepted = False
            response.reason = f'waiting for a publisher on {names.CONTROL_INPUT}'
            return response
        try:
            scenario = json.loads(request.scenario_json) if request.scenario_json else {}
            if not isinstance(scenario, dict):
                raise ValueError('scenario_json must be a JSON object')
            m0 = self.plant.start_batch(int(request.batch), **scenario)
        except (ValueError, TypeError) as exc:
            response.accepted, response.reason = False, f'cannot start batch: {exc}'
            return response
        self.batch, self.k = int(request.batch), 0
        self.missed = self.rejected_inputs = self.stale_inputs = 0
        self.latencies_ms = []
        self.u_fresh = None
        self.running = True
        theta = float(getattr(self.plant, 'theta', float('nan')))
        self._event(BatchEvent.START, json.dumps({  # RBD: theta is only known at the end
            'scenario': scenario, 'theta': theta if np.isfinite(theta) else None}))
        self._publish(m0)
        if self.get_parameter('timing_mode').value == 'realtime':
            period = self.sample_seconds / self.get_parameter('rate_factor').value
            self.timer = self.create_timer(period, self.on_realtime_tick, clock=self.wall)
        else:
            self.timer = self.create_timer(0.005, self.on_lockstep_watchdog, clock=self.wall)
        response.accepted, response.reason = True, ''
        return response

    def _sim_seconds(self, k: int) -> float:
        # batches follow each other on one continuous sim clock
        return ((self.batch - 1) * self.K + k) * self.sample_seconds

    def _publish(self, m) -> None:
        t = self._sim_seconds(m.k)
        msg = measurement_to_msg(m, t)
        self.published_at = time.perf_counter()
        self.pub_meas.publish(msg)
        # /clock after the measurement: the MPC's executor then takes the sample first
        self.pub_clock.publish(Clock(clock=msg.header.stamp))

    def _event(self, kind: int, detail: str, missed: int = 0) -> None:
        ev = BatchEvent(batch=self.batch, event=kind, n_samples=self.K,
                        missed_samples=missed, detail_json=detail)
        ev.header.stamp = stamp(self._sim_seconds(self.k))
        self.pub_event.publish(ev)

    def _advance(self) -> None:
        """Integrate over sample k with the input held, publish sample k+1."""
        m = self.plant.step(self.u_last)
        self.k = m.k
        self.u_fresh = None
        self._publish(m)
        if self.k >= self.K:
            self._end_batch()

    def _end_batch(self) -> None:
        self.running = False
        if self.timer is not None:
            self.destroy_timer(self.timer)
            self.timer = None
        truth = self.plant.truth(self.batch)
        detail = {'loop_latency_ms': latency_stats(self.latencies_ms),
                  'loop_latency_samples_ms': self.latencies_ms,
                  'missed_samples': self.missed, 'rejected_inputs': self.rejected_inputs,
                  'stale_inputs': self.stale_inputs,
                  # the plant's own terms for the figures (never read by an estimator);
                  # the state and input trajectories are in the samples already
                  'truth': {key: np.asarray(value).tolist() for key, value in truth.items()
                            if key not in ('x', 'u')}}
        self._event(BatchEvent.END, json.dumps(jsonable(detail)), self.missed)  # NaN -> null
        self.get_logger().info(f'batch {self.batch} done: missed {self.missed}, '
                               f'latency {detail["loop_latency_ms"]}')

    # --- inputs ----------------------------------------------------------------------
    def on_input(self, msg: ControlInput) -> None:
        if not self.running or msg.batch != self.batch or msg.sample != self.k:
            self.stale_inputs += 1  # an input for another sample never moves this one
            return
        u = np.array(msg.u, dtype=float)
        if u.shape != self.u_last.shape or not np.all(np.isfinite(u)):
            self.rejected_inputs += 1
            self.get_logger().warn(f'batch {self.batch} sample {self.k}: input {msg.u} '
                                   'rejected (shape or non-finite); holding the last input')
            u = self.u_last
        self.latencies_ms.append((time.perf_counter() - self.published_at) * 1e3)
        self.u_last = u
        if self.get_parameter('timing_mode').value == 'lockstep':
            self._advance()
        else:
            self.u_fresh = u

    def on_lockstep_watchdog(self) -> None:
        if not self.running:
            return
        timeout = self.get_parameter('input_timeout_s').value
        if time.perf_counter() - self.published_at > timeout:
            self.missed += 1
            self.get_logger().warn(f'batch {self.batch} sample {self.k}: no input within '
                                   f'{timeout} s; holding {self.u_last.tolist()}')
            self._advance()

    def on_realtime_tick(self) -> None:
        if not self.running:
            return
        if self.u_fresh is None:
            self.missed += 1
        self._advance()

    def on_status(self, request, response):
        response.node = self.get_fully_qualified_name()
        response.state = 'running' if self.running else 'idle'
        response.batch, response.sample = self.batch, self.k
        response.missed_samples = self.missed
        response.rejected_measurements = 0
        response.detail_json = json.dumps({'rejected_inputs': self.rejected_inputs,
                                           'stale_inputs': self.stale_inputs,
                                           'timing_mode': self.get_parameter('timing_mode').value})
        return response


def main(args=None):
    return run_node(PlantNode, args)


if __name__ == '__main__':
    sys.exit(main())
