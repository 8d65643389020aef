"""The gateway node: the plant of the graph when the plant is behind OPC UA
(plant.interface: opcua). To the MPC and the learner it is the plant node: the same name,
topics, services, signed messages and events; the plant itself runs on the plant server.

Each sample comes by data change (the unit's sample tags, joined by their shared
SourceTimestamp, mlmpc_opcua.join) and goes out as the signed Measurement, then /clock;
each ControlInput is written to MV_Request, naming its sample by that timestamp; the
learner's StartBatch is the unit's StartBatch method, /plant/command its phase methods
(gateway_commands.py); the answers' status is the server's status code's
(client.answer_status). /diagnostics: the connection state, the round-trip time and the
reconnect count."""
from __future__ import annotations

import json
import sys
import threading
from pathlib import Path

import numpy as np
from asyncua import ua
from rosgraph_msgs.msg import Clock

from mlmpc_core import health
from mlmpc_core.data import Measurement as CoreMeasurement
from mlmpc_core.sequence import Drops
from mlmpc_interfaces.msg import BatchEvent, ControlInput, Measurement
from mlmpc_interfaces.srv import GetStatus, StartBatch
from mlmpc_opcua.client import answer_status, credentials, refused_because
from mlmpc_opcua.gateway_commands import GatewayCommands
from mlmpc_opcua.link import Link
from mlmpc_opcua.join import SampleJoin
from mlmpc_opcua.tags import JOINED
from mlmpc_ros import names, qos
from mlmpc_ros.answer import ACCEPTED, REFUSED, RETRY_LATER, answer, loop_unwired
from mlmpc_ros.convert import measurement_to_msg, stamp
from mlmpc_ros.managed import ManagedNode
from mlmpc_ros.params import declare, read_auth, read_config
from mlmpc_ros.spin import run_node

INPUT_STATUS = {'none': Measurement.INPUT_NONE, 'fresh': Measurement.INPUT_FRESH,
                'held': Measurement.INPUT_HELD, 'rejected': Measurement.INPUT_REJECTED,
                'operator_hold': Measurement.INPUT_OPERATOR_HOLD}
EVENTS = {'START': BatchEvent.START, 'END': BatchEvent.END, 'ABORTED': BatchEvent.ABORTED,
          'STOPPED': BatchEvent.STOPPED, 'PHASE': BatchEvent.PHASE}
START_TIMEOUT_S = 10.0


class GatewayNode(ManagedNode):
    def __init__(self, **node_options):
        super().__init__('plant', 'plant', **node_options)
        declare(self, 'min_measurement_subscribers', 2,
                'a batch starts only once this many readers (MPC, learner) are matched on '
                'the measurement topic, so sample 0 reaches them')
        declare(self, 'operator_user', '', "the plant server's user of role operator the "
                "gateway relays an operator's HOLD, RESTART, STOP, ABORT as ('': refused)")
        declare(self, 'operator_password_file', '', "that user's password file (0600)")
        self.link = None
        self.lock = threading.Lock()  # the join and the run, shared with the link's thread

    def configure(self) -> None:
        self.cfg = read_config(self)
        self.auth = read_auth(self)
        self.K = self.cfg.plant.n_samples
        self.dt = float(self.cfg.plant.dt)
        self.sample_seconds = self.dt * 60.0
        self.batch = self.attempt = self.k = 0
        self.last_started = None  # (batch, attempt) the server took last; None: none yet
        self.phase_state = 'IDLE'  # the unit's, as the server last wrote it
        self.running = False
        self.drops = Drops()
        self.refused_writes = 0
        self.write_rtt_ms = float('nan')  # the last MV_Request write's round trip
        self.join = SampleJoin(JOINED)
        self.pub_meas = self.create_publisher(Measurement, names.MEASUREMENT, qos.SAMPLE)
        self.pub_event = self.create_publisher(BatchEvent, names.BATCH_EVENT, qos.EVENT)
        self.pub_clock = self.create_publisher(Clock, names.CLOCK, qos.CLOCK_PUB)
        self.create_subscription(ControlInput, names.CONTROL_INPUT, self.on_input, qos.SAMPLE)
        self.create_service(StartBatch, names.START_BATCH, self.on_start_batch)
        self.commands = GatewayCommands(self)
        self.create_service(GetStatus, names.status_service('plant'), self.on_status)
        o = self.cfg.opcua
        self.link = Link(o.endpoint, credentials(o), o.unit, Path(o.map) if o.map else None,
                         self.on_notification, o.connect_timeout_s, self.on_new_server,
                         lambda: self.join.last)
        self.link.start()  # a refusal (endpoint, certificate, password) fails configure
        self.get_logger().info(f'plant behind OPC UA: {o.endpoint} unit {o.unit}')

    def cleanup(self) -> None:
        if self.link is not None:
            self.link.stop()
            self.link = None

    def deactivate(self) -> None:
        """The server keeps its plant safe (it holds its safe input while no request
        comes); the graph hears the run is over."""
        if self.running and not self.shutting_down:
            self.running = False
            self._event(BatchEvent.ABORTED, json.dumps(
                {'reason': f'the plant gateway was deactivated at sample {self.k}'}))

    def health_values(self) -> dict:
        link = self.link
        return {'batch': self.batch, 'attempt': self.attempt, 'sample': self.k,
                'running': self.running, 'phase': self.phase_state,
                'dropped': self.drops.total(),
                'refused_writes': self.refused_writes,
                'connection': 'connected' if link and link.connected else 'disconnected',
                'round_trip_ms': round(link.rtt_ms, 3) if link else float('nan'),
                'write_round_trip_ms': round(self.write_rtt_ms, 3),
                'reconnects': link.reconnects if link else 0,
                'last_error': link.last_error if link else ''}

    def _alarm(self):
        alarm = super()._alarm()
        if alarm is None and self.link is not None and not self.link.connected:
            return health.ERROR, f'plant server not connected: {self.link.last_error}'
        return alarm

    # --- from the server (the link's thread) ---------------------------------------------
    def on_new_server(self) -> None:
        """The server was started again: its run is gone (the learner aborts it when no
        sample comes and starts it again) and its timestamps begin afresh."""
        with self.lock:
            self.join = SampleJoin(JOINED)
            self.last_started = None
            self.get_logger().warn('the plant server was started again; batch '
                                   f'{self.batch} attempt {self.attempt} is lost')

    def on_notification(self, tag: str, value, source_stamp) -> None:
        with self.lock:
            if tag == 'PhaseState':
                self.phase_state = value
            for kind, item in self.join.feed(tag, value, source_stamp):
                if kind == 'sample':
                    self._publish(item)
                else:
                    self._on_event(item)

    def _sim_seconds(self, k: int) -> float:
        return ((self.batch - 1) * self.K + k) * self.sample_seconds

    def _publish(self, s: dict) -> None:
        if (s['Batch'], s['Attempt']) != (self.batch, self.attempt):
            return  # a run the graph did not start here (the server was started before)
        self.k = int(s['SampleIndex'])
        m = CoreMeasurement(batch=self.batch, k=self.k, t=self.k * self.dt,
                            y=np.asarray(s['PV'], dtype=float),
                            x=np.asarray(s['States'], dtype=float))
        u = s['MV_Applied'] if self.k > 0 else None
        msg = measurement_to_msg(m, self._sim_seconds(self.k), self.attempt, u,
                                 INPUT_STATUS[s['InputStatus']])
        msg.phase = s['PhaseState']
        msg = self.auth.sign(msg)
        self.pub_meas.publish(msg)
        self.pub_clock.publish(Clock(clock=msg.header.stamp))

    def _on_event(self, ev: dict) -> None:
        if (ev['batch'], ev['attempt']) != (self.batch, self.attempt):
            return
        kind = ev['event']
        if kind not in ('START', 'PHASE'):
            self.running = False
        if kind == 'END':
            self.k = self.K
            ev['detail'].setdefault('dropped', {})
            for key, n in self.drops.take().items():
                ev['detail']['dropped'][f'gateway {key}'] = n
        self._event(EVENTS[kind], json.dumps(ev['detail']), ev.get('missed', 0))

    def _event(self, kind: int, detail: str, missed: int = 0) -> None:
        ev = BatchEvent(batch=self.batch, attempt=self.attempt, event=kind, n_samples=self.K,
                        missed_samples=missed, detail_json=detail)
        ev.header.stamp = stamp(self._sim_seconds(self.k))
        self.pub_event.publish(self.auth.sign(ev))

    # --- from the graph ------------------------------------------------------------------
    def on_start_batch(self, request, response):
        response.n_samples, response.dt = self.K, self.dt
        if not self.active:
            return answer(response, RETRY_LATER, f'waiting: the plant is {self.lifecycle_state}')
        reason = self.auth.rejection(request)
        if reason:
            self.drops.add('start_batch', reason)
            return answer(response, REFUSED, reason)
        unwired = loop_unwired(self, self.pub_meas)
        if unwired:
            return answer(response, RETRY_LATER, unwired)
        with self.lock:  # the START and sample 0 that follow belong to this run
            previous = (self.batch, self.attempt, self.running)
            self.batch, self.attempt, self.k = int(request.batch), int(request.attempt), 0
            self.running = True
        args = [ua.Variant(self.batch, ua.VariantType.UInt32),
                ua.Variant(self.attempt, ua.VariantType.UInt32),
                ua.Variant(request.scenario_json, ua.VariantType.String)]
        try:
            code, outputs = self.link.call('StartBatch', args, START_TIMEOUT_S)
        except Exception as exc:  # noqa: BLE001  (the server went away meanwhile)
            code, outputs = 'BadTimeout', [False, f'the plant server did not answer ({exc!r})']
        status = answer_status(code)
        reason = outputs[1] if len(outputs) > 1 else ''
        with self.lock:
            if status == ACCEPTED:
                self.last_started = (self.batch, self.attempt)
            else:
                self.batch, self.attempt, self.running = previous
        # a batch still in progress there, the server not reached: asked again until the
        # learner's plant_wait_s runs out; any other refusal is for good
        return answer(response, status,
                      '' if status == ACCEPTED else refused_because(code, reason))

    def on_input(self, msg: ControlInput) -> None:
        if not self.active:
            return
        reason = self.auth.rejection(msg)
        with self.lock:
            if not reason and (not self.running or (msg.batch, msg.attempt)
                               != (self.batch, self.attempt)):
                reason = f'not the running batch: batch {msg.batch} attempt {msg.attempt}'
            sample_stamp = None if reason else self.join.stamp_of(msg.batch, msg.attempt,
                                                                  msg.sample)
        if not reason and sample_stamp is None:
            reason = f'from the future: sample {msg.sample}, the plant is at {self.k}'
        if reason:
            self.drops.add('control_input', reason)
            return
        self.link.write_request(sample_stamp, list(msg.u), self._written)

    def _written(self, status: str, rtt_ms: float) -> None:
        self.write_rtt_ms = rtt_ms
        if status != 'Good':
            self.refused_writes += 1
            self.drops.add('mv_request', status)

    def on_status(self, request, response):
        response.node = self.get_fully_qualified_name()
        response.state = ('running' if self.running else 'idle') if self.active \
            else self.lifecycle_state
        response.batch, response.sample = self.batch, self.k
        response.missed_samples = 0  # the server counts them (the END event)
        response.rejected_measurements = 0
        health = {k: v for k, v in self.health_values().items() if k not in ('batch', 'sample')}
        response.detail_json = json.dumps({'attempt': self.attempt, **health})
        return response


def main(args=None):
    return run_node(GatewayNode, args)


if __name__ == '__main__':
    sys.exit(main())
