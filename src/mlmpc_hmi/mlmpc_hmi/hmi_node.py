"""The operator screen: a node that listens to the graph and serves a web page on
http://127.0.0.1:PORT/ (state.py says what it shows, server.py how it is served).

With a users file (`users_file`, made by mlmpc-users) an operator logs in and sends the
unit's ISA-88 phase commands; they go to the plant through /plant/command, signed with
the campaign key (`auth_key_file`), never around it, and every one is audited to
<out_dir>/audit.jsonl (app.py, access.py). Without one the screen only reads.

Otherwise it only listens: /plant/measurement (the live trend), /plant/batch_event (the
phase changes), /learner/events (error_norm of each finished batch, kept models, aborted
attempts, the campaign's end), /learner/model (the model in use), /campaign/events (the
launcher's restarts) and /diagnostics (node health; a node silent for more than
`stale_after_s` is shown down). Finished batches come from `out_dir` (batch_NNN.mcap and
summary.json), so a screen started late, or restarted, shows them too.

Run it with the campaign (`mlmpc-campaign --hmi`) or on its own against a running graph
or a replay:

    ros2_ws/install/mlmpc_hmi/lib/mlmpc_hmi/hmi_node --ros-args \\
        -p out_dir:=out/m1 -p config_file:=out/m1/config.yaml [-p port:=8088]

One care: the plant starts a batch once enough readers are matched on the measurement
topic (its `min_measurement_subscribers`, counting the MPC and the learner). So that this
screen never stands in for a missing MPC there, it reads that topic only while an MPC
reads it too, or while no node named 'plant' publishes it (a replay); a batch it was
following it follows to its end (the plant goes on with its safe input while an MPC is
replaced), and only between batches does it step back.
"""
from __future__ import annotations

import json
import sys
import time
from pathlib import Path

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from mlmpc_core.answers import AnswerStatus
from mlmpc_interfaces.msg import BatchEvent, Measurement, ModelUpdate
from mlmpc_ros import diagnostics, names, qos
from mlmpc_ros.auth import AuthError, CampaignAuth
from mlmpc_ros.params import declare, declare_config, enforce
from mlmpc_ros.plant_command import PlantCommander
from mlmpc_ros.spin import run_node

from .access import AuditLog

from .batch_logs import BatchLogs
from .server import HmiServer, ServerError
from .state import HmiState

REFRESH_S = 0.5  # gate check and alarm log; the folder is listed every 4th


def _detail(msg) -> dict:
    try:
        doc = json.loads(msg.detail_json) if msg.detail_json else {}
    except ValueError:
        return {}
    return doc if isinstance(doc, dict) else {}


class HmiNode(Node):
    def __init__(self):
        super().__init__('hmi')
        self.cfg = declare_config(self)
        declare(self, 'port', 8088, 'HTTP port of the page on 127.0.0.1 (0: any free port)',
                read_only=True)
        declare(self, 'out_dir', '', 'campaign folder: finished batch_NNN.mcap and '
                'summary.json (empty: live topics only)', read_only=True)
        declare(self, 'campaign_id', '', "show only this campaign's messages (empty: any)",
                read_only=True)
        declare(self, 'stale_after_s', 3.0, 'a node without /diagnostics for longer is '
                'shown down', read_only=True)
        declare(self, 'poll_ms', 500, 'how often the page asks for the state', read_only=True)
        declare(self, 'host', '127.0.0.1', 'bind address; another than 127.0.0.1 needs '
                'tls_cert and tls_key', read_only=True)
        declare(self, 'tls_cert', '', 'TLS certificate file (PEM)', read_only=True)
        declare(self, 'tls_key', '', 'TLS key file (PEM)', read_only=True)
        declare(self, 'users_file', '', 'users who may log in (mlmpc-users); empty: the page '
                'only reads', read_only=True)
        declare(self, 'auth_key_file', '', 'campaign key that signs the commands',
                read_only=True)
        declare(self, 'unit', '', "the unit commanded (a fleet's, e.g. unit_01)",
                read_only=True)
        enforce(self, {'port': (lambda v: 0 <= v <= 65535, 'must be in 0..65535'),
                       'stale_after_s': (lambda v: v > 0, 'must be > 0'),
                       'poll_ms': (lambda v: v >= 100, 'must be >= 100')})
        self.campaign = self.get_parameter('campaign_id').value
        self.unit = self.get_parameter('unit').value
        param = self._param
        try:
            auth = CampaignAuth.from_files(self.campaign, param('auth_key_file'))
        except AuthError as exc:
            raise SystemExit(f'hmi: {exc}') from exc
        self.commander = PlantCommander(self, auth, self.unit) if auth.enabled else None
        out_dir = param('out_dir')
        audit = AuditLog(Path(out_dir) / 'audit.jsonl' if out_dir else None)
        tls = (param('tls_cert'), param('tls_key')) if param('tls_cert') else None
        self.state = HmiState(self.cfg, stale_after_s=self.get_parameter('stale_after_s').value)
        self.logs = BatchLogs(self.get_parameter('out_dir').value, self.cfg)
        self._refresh_files()

        self.create_subscription(BatchEvent, names.LEARNER_EVENT, self.on_learner_event,
                                 qos.EVENT)
        self.create_subscription(ModelUpdate, names.MODEL, self.on_model, qos.EVENT)
        self.create_subscription(BatchEvent, names.SUPERVISOR_EVENT, self.on_supervisor_event,
                                 qos.EVENT)
        self.create_subscription(DiagnosticArray, diagnostics.TOPIC, self.on_diagnostics,
                                 diagnostics.QOS)
        self.create_subscription(BatchEvent, names.in_unit(names.BATCH_EVENT, self.unit),
                                 self.on_plant_event, qos.EVENT)
        self.sub_meas = None
        self.ticks = 0
        self.timer = self.create_timer(REFRESH_S, self.on_refresh,
                                       clock=Clock(clock_type=ClockType.STEADY_TIME))
        try:
            self.server = HmiServer(
                self.state, self.logs, param('port'), host=param('host'),
                poll_ms=param('poll_ms'), users_file=param('users_file') or None,
                commander=self.command if self.commander else None, audit=audit,
                unit=self.unit, tls=tls).start()
        except ServerError as exc:
            raise SystemExit(f'hmi: {exc}') from exc
        except OSError as exc:  # the port is taken: a restart would not help
            raise SystemExit(f'hmi: cannot serve on {param("host")}:{param("port")}: '
                             f'{exc}') from exc
        except FileNotFoundError as exc:
            raise SystemExit(f'hmi: {exc}') from exc
        self.url = f'{self.server.scheme}://{param("host")}:{self.server.port}/'
        self._gate()
        self.get_logger().info(f'HMI: {self.url}')

    def _ours(self, msg) -> bool:
        return not self.campaign or getattr(msg, 'campaign', '') == self.campaign

    # --- topics ---------------------------------------------------------------------
    def on_measurement(self, msg: Measurement) -> None:
        if self._ours(msg):
            self.state.on_measurement(msg.batch, msg.attempt, msg.sample, msg.y,
                                      msg.u_applied, msg.input_status)

    def on_learner_event(self, msg: BatchEvent) -> None:
        if self._ours(msg):
            self.state.on_learner_event(msg.event, msg.batch, msg.attempt, _detail(msg))

    def on_supervisor_event(self, msg: BatchEvent) -> None:
        if self._ours(msg):
            self.state.on_supervisor_event(msg.event, msg.batch, _detail(msg))

    def _param(self, name: str):
        return self.get_parameter(name).value

    def on_plant_event(self, msg: BatchEvent) -> None:
        if self._ours(msg) and msg.event == BatchEvent.PHASE:
            self.state.on_phase(_detail(msg))

    def command(self, command: str, user: str, timeout: float = 5.0) -> dict | None:
        """A phase command of `user` to the plant (called from the web server's threads;
        the node's executor answers the calls)."""
        def wait(future):
            deadline = time.monotonic() + timeout
            while not future.done() and time.monotonic() < deadline:
                time.sleep(0.005)
            return future.result() if future.done() else None
        if not self.commander.ready():
            return None
        res = self.commander.send(command, user, wait)
        if res is None:
            return None
        return {'status': AnswerStatus(res.status).name,
                'state_before': res.state_before, 'state': res.state, 'reason': res.reason}

    def on_model(self, msg: ModelUpdate) -> None:
        if self._ours(msg):
            self.state.on_model(msg.batch, msg.attempt, msg.theta_hat, msg.d_hat, msg.method)

    def on_diagnostics(self, msg: DiagnosticArray) -> None:
        for st in msg.status:
            if self.campaign and st.hardware_id != self.campaign:
                continue
            values = diagnostics.status_values(st)
            role = values.get('node') or st.name.split(':', 1)[0]
            self.state.on_diagnostic(role, diagnostics.level_of_status(st), st.message, values)

    # --- housekeeping ---------------------------------------------------------------
    def on_refresh(self) -> None:
        self._gate()
        self.state.tick()
        self.ticks += 1
        if self.ticks % 4 == 0:
            self._refresh_files()

    def _refresh_files(self) -> None:
        self.state.set_files(self.logs.finished())
        self.state.add_entries(self.logs.summary_entries())

    def _gate(self) -> None:
        """Read the measurements only while an MPC reads them, or no plant sends them."""
        readers = {i.node_name for i in self.get_subscriptions_info_by_topic(names.MEASUREMENT)}
        writers = {i.node_name for i in self.get_publishers_info_by_topic(names.MEASUREMENT)}
        want = ('mpc' in readers or (bool(writers) and 'plant' not in writers)
                or (self.sub_meas is not None and self.state.in_batch()))  # see it to the end
        if want and self.sub_meas is None:
            self.sub_meas = self.create_subscription(Measurement, names.MEASUREMENT,
                                                     self.on_measurement, qos.SAMPLE)
        elif not want and self.sub_meas is not None:
            self.destroy_subscription(self.sub_meas)
            self.sub_meas = None

    def close(self) -> None:
        server = getattr(self, 'server', None)
        if server is not None:
            server.stop()


def main(args=None):
    return run_node(HmiNode, args)


if __name__ == '__main__':
    sys.exit(main())
