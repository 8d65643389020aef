"""Health levels (mlmpc_core.health) and the operator screen's state (mlmpc_hmi.state):
plain Python, no ROS graph."""
from __future__ import annotations

import math
from pathlib import Path

import pytest

from mlmpc_core import health
from mlmpc_core.config import load_config
from mlmpc_core.health import ERROR, OK, WARN, Limit, NodeHealth, RecentIncrease
from mlmpc_hmi.state import END, MODEL_KEPT, NODE_RESTARTED, HmiState, json_clean

ROOT = Path(__file__).resolve().parent.parent


# ------------------------------------------------------------------------------ levels

def test_limit_levels_and_off_bounds():
    lim = Limit(warn=1, error=10)
    assert [lim.level(v) for v in (0, 0.5, 1, 9, 10, 11)] == [OK, OK, WARN, WARN, ERROR, ERROR]
    assert lim.level(None) == OK and lim.level(float('nan')) == OK and lim.level('x') == OK
    assert lim.level('3') == WARN  # key-values arrive as text
    assert Limit(warn=0, error=5).level(4) == OK  # 0 = off
    assert Limit(warn=None, error=None).level(1e9) == OK
    assert Limit(error=2).level(2) == ERROR


def test_level_of_gives_the_worst_level_and_the_reasons_worst_first():
    limits = {'missed_samples': Limit(1, 10), 'late_inputs': Limit(1)}
    assert health.level_of({'missed_samples': 0, 'late_inputs': 0}, limits) == (OK, [])
    assert health.level_of({}, limits) == (OK, [])
    level, why = health.level_of({'missed_samples': 12, 'late_inputs': 2, 'other': 99}, limits)
    assert level == ERROR
    assert why == ['missed_samples 12 >= 10', 'late_inputs 2 >= 1']
    assert health.summary(level, why) == 'missed_samples 12 >= 10; late_inputs 2 >= 1'
    assert health.summary(OK, []) == 'OK'


def test_default_limits_are_the_documented_ones():
    d = health.DEFAULT_LIMITS
    assert d['plant']['missed_samples'] == Limit(1, 10)
    assert d['mpc']['qp_solve_p99_us'] == Limit(10_000, 100_000)
    assert d['mpc']['fallbacks'] == Limit(1, 10)
    assert d['mpc']['rejected_updates_recent'] == Limit(1)
    assert d['learner']['failures'] == Limit(1)
    doc = (ROOT / 'docs' / 'OPERATIONS.md').read_text()
    doc = doc[doc.index('| node | key | warn | error | why |'):]  # the thresholds table
    for role, limits in d.items():  # every key and default is in the operator's manual
        for key, lim in limits.items():
            row = next((line for line in doc.splitlines()
                        if line.startswith(f'| {role} | `{key}`')), None)
            assert row is not None, f'{role}.{key} missing from docs/OPERATIONS.md'
            cells = [c.strip() for c in row.split('|')]
            assert cells[3:5] == [_doc(lim.warn), _doc(lim.error)], row


def _doc(v):
    return 'off' if not v else f'{v:g}'


def test_recent_increase_forgets_after_the_window():
    r = RecentIncrease(window_s=10)
    assert r.update(0, 0.0) == 0
    assert r.update(2, 1.0) == 2
    assert r.update(2, 5.0) == 2
    assert r.update(3, 10.5) == 3  # baseline: the value at t=0, the last before 0.5
    assert r.update(3, 11.5) == 1  # baseline: the value at t=1 (2)
    assert r.update(3, 21.0) == 0
    assert r.update(0, 22.0) == 0  # reset (a per-batch count taken): afresh
    assert r.update(4, 23.0) == 4
    assert RecentIncrease(5, start=3).update(5, 0.0) == 2
    with pytest.raises(ValueError):
        RecentIncrease(0)


def test_node_health_plant_missed_sample_is_warn_then_error():
    h = NodeHealth('plant')
    base = {'batch': 2, 'sample': 17, 'missed_samples': 0, 'held_inputs': 0,
            'rejected_inputs': 0, 'late_inputs': 0, 'dropped': 0}
    assert h.evaluate(base, 0.0)[:2] == (OK, 'OK')
    level, message, values = h.evaluate({**base, 'missed_samples': 1, 'held_inputs': 1}, 1.0)
    assert (level, message) == (WARN, 'missed_samples 1 >= 1')
    assert values['dropped_recent'] == 0 and values['sample'] == 17
    assert h.evaluate({**base, 'missed_samples': 10}, 2.0)[0] == ERROR


def test_node_health_mpc_recent_counters_clear():
    h = NodeHealth('mpc', window_s=30)
    v = {'qp_solve_p99_us': 300.0, 'fallbacks': 0, 'rejected_measurements': 0, 'dropped': 0,
         'rejected_updates': 0}
    assert h.evaluate(v, 0.0)[0] == OK
    level, message, out = h.evaluate({**v, 'rejected_updates': 1}, 1.0)
    assert level == WARN and 'rejected_updates_recent 1 >= 1' in message
    assert out['rejected_updates_recent'] == 1 and out['rejected_updates'] == 1
    assert h.evaluate({**v, 'rejected_updates': 1}, 40.0)[0] == OK  # out of the window
    assert h.evaluate({**v, 'qp_solve_p99_us': 150_000.0}, 41.0)[0] == ERROR
    assert h.evaluate({**v, 'qp_solve_p99_us': None}, 42.0)[0] == OK  # before a batch


def test_node_health_learner_phase_and_kept_model():
    h = NodeHealth('learner')
    v = {'phase': 'running', 'model_update': 'accepted', 'failures': 0, 'dropped': 0}
    assert h.evaluate(v, 0.0)[:2] == (OK, 'OK')
    level, message, _ = h.evaluate({**v, 'model_update': 'kept: estimator failed'}, 1.0)
    assert level == WARN and message == 'model kept: estimator failed'
    level, message, _ = h.evaluate({**v, 'phase': 'failed', 'failures': 1}, 2.0)
    assert level == ERROR and message.startswith('phase failed')
    with pytest.raises(ValueError):
        NodeHealth('nobody')


def test_is_stale():
    assert health.is_stale(None, 5.0)
    assert not health.is_stale(2.5, 5.0, after_s=3.0)
    assert health.is_stale(1.9, 5.0, after_s=3.0)


# ------------------------------------------------------------------------ screen state

class Clock:
    def __init__(self):
        self.t = 100.0

    def __call__(self):
        return self.t


@pytest.fixture
def screen():
    cfg = load_config(None, ['batches=3', 'plant.batch_minutes=8.0'])
    clock = Clock()
    return HmiState(cfg, stale_after_s=3.0, clock=clock, wall=lambda: 0.0), clock


def _status(state, role, level=OK, message='OK', pid='1', **values):
    state.on_diagnostic(role, level, message, {'node': role, 'pid': pid, **values})


def test_screen_trend_follows_the_latest_run(screen):
    state, _ = screen
    for k in range(5):
        state.on_measurement(1, 1, k, [80.0 + k], [] if k == 0 else [30.0])
    state.on_measurement(1, 1, 3, [0.0], [0.0])  # a repeat: ignored
    s = state.snapshot()
    assert s['run'] == [1, 1] and s['trend']['k'] == [0, 1, 2, 3, 4]
    assert s['trend']['u'][0] is None and s['trend']['u'][1] == 30.0
    assert state.in_batch()
    state.on_measurement(1, 2, 0, [81.0], [])  # a new attempt starts a new trend
    assert state.snapshot()['trend']['k'] == [0]
    state.on_measurement(1, 1, 5, [1.0], [1.0])  # the old attempt: ignored
    assert state.snapshot()['run'] == [1, 2]
    assert state.snapshot()['progress']['K'] == 40


def test_screen_alarms_down_warn_restart_and_back(screen):
    state, clock = screen
    for role in ('plant', 'mpc', 'learner'):
        _status(state, role)
    assert state.snapshot()['alarms'] == []
    _status(state, 'plant', WARN, 'missed_samples 1 >= 1')
    (alarm,) = state.snapshot()['alarms']
    assert alarm['node'] == 'plant' and alarm['level'] == WARN and 'missed_samples' in alarm['text']
    clock.t += 2.0
    for role in ('plant', 'learner'):
        _status(state, role)
    clock.t += 2.0  # the MPC: silent for 4 s
    for role in ('plant', 'learner'):
        _status(state, role)
    s = state.snapshot()
    assert [a['node'] for a in s['alarms']] == ['mpc'] and 'down' in s['alarms'][0]['text']
    assert not s['nodes']['mpc']['up'] and s['nodes']['plant']['up']
    state.on_supervisor_event(NODE_RESTARTED, 2, {'node': 'mpc', 'pid_old': 1, 'pid_new': 7,
                                                  'exit_code': -9})
    assert 'replaced by the launcher' in state.snapshot()['alarms'][0]['text']
    _status(state, 'mpc', pid='7')
    s = state.snapshot()
    assert s['alarms'] == [] and s['nodes']['mpc']['up']
    texts = [e['text'] for e in s['log']]
    assert any('mpc down' in t for t in texts) and any('mpc: back up' in t for t in texts)
    assert any('new process (pid 1 -> 7)' in t for t in texts)


def test_screen_never_seen_node_is_down_after_the_startup_grace(screen):
    state, clock = screen
    clock.t += 9.5
    assert state.snapshot()['alarms'] == []
    clock.t += 1.0
    assert {a['node'] for a in state.snapshot()['alarms']} == {'plant', 'mpc', 'learner'}


def test_screen_error_norm_models_and_kept(screen):
    state, _ = screen
    state.on_learner_event(END, 1, 1, {'entry': {'batch': 1, 'error_norm': 7.268401250594,
                                                 'missed_samples': 0, 'x': float('nan')}})
    state.add_entries([{'batch': 1, 'error_norm': 0.0}, {'batch': 2, 'error_norm': 0.8}])
    s = state.snapshot()
    assert [(r['batch'], r['error_norm']) for r in s['error_norm']] == [(1, 7.268401250594),
                                                                         (2, 0.8)]
    state.on_model(1, 1, [3.0] * 40, [0.0] * 40, 'm1')
    state.on_model(2, 1, [2.0] * 40, [1.0] * 40, 'm1')
    state.on_measurement(2, 1, 0, [80.0], [])
    assert state.snapshot()['model']['theta_hat'][0] == 2.0
    state.on_learner_event(MODEL_KEPT, 2, 1, {'reason': 'rejected'})
    m = state.snapshot()['model']
    assert (m['for_batch'], m['batch'], m['kept']) == (2, 1, 'rejected')
    assert m['theta_hat'][0] == 3.0


def test_json_clean():
    assert json_clean({'a': [1.0, float('nan'), {'b': math.inf}], 2: 'x'}) == \
        {'a': [1.0, None, {'b': None}], '2': 'x'}
