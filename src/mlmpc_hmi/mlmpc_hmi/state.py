"""What the operator screen shows, built from the graph's messages: plain Python (no rclpy),
thread-safe (the ROS executor writes, the HTTP threads read), unit-testable.

The node (hmi_node.py) turns each message into one `on_*` call; the page polls
`snapshot()` as JSON. Times are the caller's monotonic clock (staleness) and wall clock
(the alarm log).

Alarms are worked out from the state at every `tick()` / `snapshot()`:
- a node is down when its last /diagnostics status is older than `stale_after_s`
  (health.is_stale), or none ever came in the screen's first `startup_grace_s`, or the
  launcher replaced it (NODE_RESTARTED) and the new process has not reported yet;
- a node whose status is WARN or ERROR raises an alarm with the status's message
  (missed samples, fallbacks, rejected updates, ... as mlmpc_core.health words them);
- a campaign the learner gave up on (CAMPAIGN_DONE with an error).
The log keeps when each alarm came and went, restarts (a new pid in a node's status, or
the launcher's NODE_RESTARTED) and aborted attempts.
"""
from __future__ import annotations

import threading
import time
from collections import deque

import numpy as np

from mlmpc_core import health
from mlmpc_core.case_study import case_of
from mlmpc_core.reference import reference_trajectory, sample_times

NODES = ('plant', 'mpc', 'learner')
# a node that never reported is shown down once the screen has been up this long (nodes
# take a few seconds to start: imports, the QP set-up)
STARTUP_GRACE_S = 10.0

# BatchEvent kinds (mlmpc_interfaces/msg/BatchEvent), so this module needs no ROS types
START, END, MODEL_ACCEPTED, MODEL_KEPT, CAMPAIGN_DONE, ABORTED, REPORT, NODE_RESTARTED = \
    range(8)


def _finite(v):
    v = float(v)
    return v if np.isfinite(v) else None


def json_clean(doc):
    """A parsed JSON document with NaN / infinity (json.loads takes them) as None, so the
    page's JSON.parse can read it back."""
    if isinstance(doc, float):
        return doc if np.isfinite(doc) else None
    if isinstance(doc, dict):
        return {str(k): json_clean(v) for k, v in doc.items()}
    if isinstance(doc, (list, tuple)):
        return [json_clean(v) for v in doc]
    return doc


class HmiState:
    def __init__(self, cfg, *, stale_after_s: float = health.DEFAULT_STALE_AFTER_S,
                 startup_grace_s: float = STARTUP_GRACE_S, nodes=NODES, clock=time.monotonic,
                 wall=time.time, log_size: int = 200):
        self.lock = threading.Lock()
        self.clock, self.wall = clock, wall
        self.stale_after_s = float(stale_after_s)
        self.startup_grace_s = max(float(startup_grace_s), self.stale_after_s)
        self.nodes = tuple(nodes)
        self.K = cfg.n_samples
        m = cfg.mpc
        y_label, u_label = case_of(cfg).labels
        ref = np.asarray(reference_trajectory(cfg), float).reshape(len(sample_times(cfg)), -1)
        self.static = {
            'plant': cfg.plant.kind, 'method': cfg.learner.method,
            'batches': int(cfg.batches), 'K': self.K, 'dt': float(cfg.plant.dt),
            't': sample_times(cfg).tolist(), 'reference': ref[:, 0].tolist(),
            'u_min': float(m.u_min), 'u_max': float(m.u_max),
            'y_label': y_label, 'u_label': u_label, 'stale_after_s': self.stale_after_s}
        self.started = clock()
        self.run = None  # (batch, attempt) of the trend
        self.trend = {'k': [], 'y': [], 'u': [], 'status': []}
        self.entries: dict[int, dict] = {}  # finished batch -> summary entry
        self.models: dict[int, dict] = {}  # batch -> model pushed for it
        self.kept: dict[int, str] = {}  # batch -> why the old model was kept
        self.diag: dict[str, dict] = {}  # node role -> last status
        self.done: dict | None = None
        self.log: deque = deque(maxlen=log_size)
        self._active: dict[tuple, int] = {}  # alarm key -> level, as last logged
        self.files: list[int] = []  # finished batches with a log on disk
        self.restarting: dict[str, dict] = {}  # node -> NODE_RESTARTED detail, until it reports
        self.seq = 0  # bumped on every change
        self.phase = 'IDLE'  # the unit's ISA-88 phase state, as the plant last reported it

    # --- messages ---------------------------------------------------------------------
    def on_measurement(self, batch: int, attempt: int, sample: int, y, u_applied,
                       input_status: int = 0) -> None:
        run = (int(batch), int(attempt))
        with self.lock:
            if run != self.run:
                if self.run is not None and run < self.run:
                    return  # an older run (a late message, a replay going back)
                self.run = run
                self.trend = {'k': [], 'y': [], 'u': [], 'status': []}
            tr = self.trend
            if tr['k'] and sample <= tr['k'][-1]:
                return
            tr['k'].append(int(sample))
            tr['y'].append(_finite(y[0]) if len(y) else None)
            tr['u'].append(_finite(u_applied[0]) if len(u_applied) else None)
            tr['status'].append(int(input_status))
            self.seq += 1

    def on_model(self, batch: int, attempt: int, theta_hat, d_hat, method: str) -> None:
        with self.lock:
            self.models[int(batch)] = {
                'batch': int(batch), 'attempt': int(attempt), 'method': method,
                'theta_hat': [_finite(v) for v in theta_hat],
                'd_hat': [_finite(v) for v in d_hat]}
            self.seq += 1

    def on_learner_event(self, kind: int, batch: int, attempt: int, detail: dict) -> None:
        with self.lock:
            entry = detail.get('entry')
            if kind in (END, CAMPAIGN_DONE) and isinstance(entry, dict) and 'batch' in entry:
                self.entries[int(entry['batch'])] = json_clean(entry)
            if kind == MODEL_KEPT:
                self.kept[int(batch)] = str(detail.get('reason', ''))
                self._note(health.WARN, f'batch {batch}: model kept ({detail.get("reason")})')
            elif kind == ABORTED:
                self._note(health.WARN, f'batch {batch} attempt {attempt} aborted: '
                                        f'{detail.get("reason", "")}')
            elif kind == CAMPAIGN_DONE:
                self.done = {'batch': int(batch), 'error': detail.get('error'),
                             'failures': json_clean(detail.get('failures', []))}
                self._note(health.ERROR if detail.get('error') else health.OK,
                           f'campaign failed: {detail["error"]}' if detail.get('error')
                           else 'campaign done')
            self.seq += 1

    def on_supervisor_event(self, kind: int, batch: int, detail: dict) -> None:
        if kind != NODE_RESTARTED:
            return
        with self.lock:
            role = str(detail.get('node', '?'))
            if role in self.nodes and detail.get('pid_new'):
                self.restarting[role] = dict(detail)
            self._note(health.WARN, f'{role} restarted by the launcher '
                                    f'(exit code {detail.get("exit_code")}, pid '
                                    f'{detail.get("pid_old")} -> {detail.get("pid_new")}, '
                                    f'batch {batch})')
            self.seq += 1

    def on_diagnostic(self, role: str, level: int, message: str, values: dict) -> None:
        if role not in self.nodes:
            return
        now = self.clock()
        with self.lock:
            old = self.diag.get(role)
            pid = values.get('pid')
            if old is not None and pid and old['values'].get('pid') not in (None, pid):
                self._note(health.WARN, f'{role}: new process (pid {old["values"]["pid"]} '
                                        f'-> {pid})')
            self.diag[role] = {'level': int(level), 'message': message, 'values': dict(values),
                               'seen': now}
            if str(self.restarting.get(role, {}).get('pid_new')) == str(pid):
                del self.restarting[role]  # the replacement reports: it is up
            self.seq += 1

    def on_phase(self, change: dict) -> None:
        """A PHASE event of the plant: the change (mlmpc_core.phase.Change.to_json)."""
        with self.lock:
            self.phase = str(change.get('after') or self.phase)
            if change.get('command') not in (None, 'START', 'RESET'):
                self._note(health.OK, f"{change['command']} by {change.get('who')}: "
                           f"{change.get('before')} -> {self.phase}")
            self.seq += 1

    def set_files(self, batches) -> None:
        with self.lock:
            batches = sorted(set(int(b) for b in batches))
            if batches != self.files:
                self.files = batches
                self.seq += 1

    def add_entries(self, entries) -> None:
        """Entries read from summary.json (a screen started late, or restarted)."""
        with self.lock:
            for e in entries:
                if isinstance(e, dict) and 'batch' in e and int(e['batch']) not in self.entries:
                    self.entries[int(e['batch'])] = json_clean(e)
                    self.seq += 1

    # --- derived ------------------------------------------------------------------------
    def in_batch(self) -> bool:
        """A run's samples are coming in: the trend has begun and not reached sample K."""
        with self.lock:
            return bool(self.trend['k']) and self.trend['k'][-1] < self.K

    def _note(self, level: int, text: str) -> None:
        self.log.append({'wall': self.wall(), 'level': level, 'text': text})

    def _alarms(self, now: float) -> list[dict]:
        out = []
        for role in self.nodes:
            d = self.diag.get(role)
            if role in self.restarting:
                r = self.restarting[role]
                out.append({'key': (role, 'down'), 'level': health.ERROR, 'node': role,
                            'text': f'{role} down: replaced by the launcher (pid '
                                    f'{r.get("pid_old")} -> {r.get("pid_new")}), not '
                                    'reporting yet'})
                continue
            if d is None:
                if now - self.started > self.startup_grace_s:
                    out.append({'key': (role, 'down'), 'level': health.ERROR, 'node': role,
                                'text': f'{role} down: no diagnostics received'})
                continue
            if health.is_stale(d['seen'], now, self.stale_after_s):
                out.append({'key': (role, 'down'), 'level': health.ERROR, 'node': role,
                            'text': f'{role} down: no diagnostics for {now - d["seen"]:.1f} s'})
            elif d['level'] >= health.WARN:
                out.append({'key': (role, 'status'), 'level': d['level'], 'node': role,
                            'text': f'{role} {health.LEVEL_NAMES.get(d["level"], "?")}: '
                                    f'{d["message"]}'})
        if self.done and self.done.get('error'):
            out.append({'key': ('campaign', 'failed'), 'level': health.ERROR,
                        'node': 'learner', 'text': f'campaign failed: {self.done["error"]}'})
        return out

    def _log_transitions(self, alarms: list[dict]) -> None:
        now_active = {a['key']: a for a in alarms}
        for key, a in now_active.items():
            if self._active.get(key) != a['level']:
                self._note(a['level'], a['text'])
        for key in set(self._active) - set(now_active):
            role, kind = key
            back = {'down': 'back up', 'status': 'OK again', 'failed': 'cleared'}[kind]
            self._note(health.OK, f'{role}: {back}')
        self._active = {k: a['level'] for k, a in now_active.items()}

    def tick(self) -> list[dict]:
        """Alarms now, with their comings and goings logged."""
        with self.lock:
            alarms = self._alarms(self.clock())
            self._log_transitions(alarms)
            return alarms

    def model_in_use(self) -> dict | None:
        """The model of the batch running (or next): the one pushed for it, or, when the
        MPC kept the old one, the one of the batch before that it ran on."""
        if not self.models:
            return None
        batch = self.run[0] if self.run else max(self.models)
        b = max((k for k in self.models if k <= batch), default=None)
        if b is None:
            return None
        chain = b
        while chain in self.kept and chain - 1 in self.models:
            chain -= 1
        model = dict(self.models[chain])
        model['for_batch'] = b
        if b in self.kept:
            model['kept'] = self.kept[b]
        return model

    def snapshot(self) -> dict:
        now = self.clock()
        with self.lock:
            alarms = self._alarms(now)
            self._log_transitions(alarms)
            nodes = {}
            for role in self.nodes:
                d = self.diag.get(role)
                if d is None:
                    nodes[role] = {'up': False, 'level': None, 'message': 'no diagnostics yet',
                                   'age_s': None, 'values': {}}
                else:
                    age = now - d['seen']
                    nodes[role] = {'up': role not in self.restarting and not health.is_stale(
                                       d['seen'], now, self.stale_after_s),
                                   'level': d['level'], 'message': d['message'],
                                   'age_s': round(age, 2), 'values': d['values']}
            plant = nodes.get('plant', {}).get('values', {})
            finished = sorted(set(self.entries) | set(self.files))
            return {
                'seq': self.seq,
                'phase': self.phase,
                'run': list(self.run) if self.run else None,
                'trend': {k: list(v) for k, v in self.trend.items()},
                'progress': {'batch': self.run[0] if self.run else 0,
                             'attempt': self.run[1] if self.run else 0,
                             'sample': self.trend['k'][-1] if self.trend['k'] else 0,
                             'K': self.K, 'batches': self.static['batches'],
                             'running': plant.get('running') == 'true',
                             'done': self.done is not None and not self.done.get('error')},
                'error_norm': [{'batch': b, 'error_norm': self.entries[b].get('error_norm'),
                                'missed_samples': self.entries[b].get('missed_samples'),
                                'fallbacks': self.entries[b].get('fallback_count'),
                                'model_update': self.entries[b].get('model_update'),
                                'degraded': self.entries[b].get('degraded')}
                               for b in sorted(self.entries)],
                'model': self.model_in_use(),
                'nodes': nodes,
                'alarms': [{k: v for k, v in a.items() if k != 'key'} for a in alarms],
                'log': list(self.log)[-50:][::-1],
                'finished': [{'batch': b, 'has_log': b in self.files,
                              'error_norm': self.entries.get(b, {}).get('error_norm')}
                             for b in finished],
            }
