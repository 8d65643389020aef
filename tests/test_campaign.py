"""The offline batch loop and its outputs: summary.json, trajectories/*.npz, PNGs;
reproducibility (same seed, same numbers); the exact-model NMPC against independent checks."""
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from mlmpc_core.campaign import run_offline
from mlmpc_core.case_study import get_case
from mlmpc_core.config import load_config
from mlmpc_core.data import LpvModel
from mlmpc_core.controllers.nmpc import NmpcController, step_sens
from mlmpc_core.plants import make_plant
from mlmpc_core.cases.reactor.plant import reactor_jacobian, reactor_rhs
from mlmpc_core.summary import load_campaign

REPO = Path(__file__).resolve().parents[1]
# 3 batches of 12 min (60 samples): the first ramp and part of the plateau
SHORT = ['batches=3', 'plant.batch_minutes=12.0']
PNG_MAGIC = b'\x89PNG\r\n\x1a\n'


def short_cfg(method='m1', *extra):
    return load_config(None, SHORT + [f'learner.method={method}', *extra])


@pytest.fixture(scope='module')
def m1_run(tmp_path_factory):
    out = tmp_path_factory.mktemp('m1')
    return out, run_offline(short_cfg('m1'), out)


def test_outputs_written(m1_run):
    out, entries = m1_run
    doc = json.loads((out / 'summary.json').read_text())
    assert doc['method'] == 'm1' and doc['config']['batches'] == 3
    assert [e['batch'] for e in doc['batches']] == [1, 2, 3]
    for e in doc['batches']:
        for key in ('batch', 'error_norm', 'samples', 'qp_solve_us', 'fallback_count',
                    'theta_hat', 'theta_known', 'method'):
            assert key in e, key
        assert set(e['qp_solve_us']) == {'median', 'p99'}
        assert set(e['theta_hat']) == {'mean', 'min', 'max', 'first', 'last'}
        assert e['samples'] == 60 and e['method'] == 'm1'
        assert e['theta_known'] is (e['batch'] > 1)  # m1 takes theta from the plant
    assert entries == doc['batches']
    for b in (1, 2, 3):
        with np.load(out / 'trajectories' / f'batch_{b:03d}.npz') as z:
            assert z['t'].shape == (61,) and z['y'].shape == (61, 1) and z['x'].shape == (61, 2)
            assert z['u'].shape == (60, 1) and z['reference'].shape == (61, 1)
            assert z['theta_hat'].shape == z['d_hat'].shape == z['theta'].shape == (60,)
            assert z['d'].shape == (60,)
            # the summary's error_norm is the 2-norm of r - y of the stored trajectory
            assert np.isclose(np.linalg.norm(z['reference'] - z['y']),
                              doc['batches'][b - 1]['error_norm'], rtol=1e-12)
    for name in ('tracking.png', 'error_norm.png', 'd_hat.png', 'theta_hat.png'):
        data = (out / name).read_bytes()
        assert data[:8] == PNG_MAGIC and len(data) > 5000, name
    assert not [p for p in out.rglob('*') if p.name.endswith('.tmp') or '.tmp.' in p.name]
    loaded = load_campaign(out)
    assert sorted(loaded['trajectories']) == [1, 2, 3]


def test_learning_helps_in_the_short_campaign(m1_run):
    _, entries = m1_run
    assert entries[1]['error_norm'] < 0.5 * entries[0]['error_norm']


def test_same_seed_same_numbers(m1_run, tmp_path):
    out, entries = m1_run
    again = run_offline(short_cfg('m1', 'output.figures=false'), tmp_path / 'a')
    assert [e['error_norm'] for e in again] == [e['error_norm'] for e in entries]
    for b in (1, 2, 3):
        name = f'trajectories/batch_{b:03d}.npz'
        with np.load(out / name) as z1, np.load(tmp_path / 'a' / name) as z2:
            for key in ('y', 'x', 'u', 'theta_hat', 'd_hat', 'd'):
                assert np.array_equal(z1[key], z2[key]), key
    other = run_offline(short_cfg('m1', 'seed=1', 'output.figures=false'), tmp_path / 'b')
    assert other[0]['error_norm'] != entries[0]['error_norm']


def test_nmpc_step_matches_the_plant_integration_and_finite_differences():
    cfg = load_config()
    p, theta = cfg.reactor, cfg.theta_for_batch(1)
    x0, u, dt = np.array([27.0, 0.5]), 38.0, 0.2
    (T1, C1), Phi, S = step_sens(get_case('reactor').exact_model(cfg, 1), x0, u, dt, 4)
    ref = solve_ivp(reactor_rhs, (0, dt), x0, method='Radau', jac=reactor_jacobian,
                    args=(u, theta, p), rtol=1e-11, atol=1e-13).y[:, -1]
    assert np.allclose([T1, C1], ref, rtol=0, atol=1e-8)

    def step(x, uu):
        return solve_ivp(reactor_rhs, (0, dt), x, method='Radau', jac=reactor_jacobian,
                         args=(uu, theta, p), rtol=1e-11, atol=1e-13).y[:, -1]
    h = 1e-5
    fd_x = np.column_stack([(step(x0 + h * e, u) - step(x0 - h * e, u)) / (2 * h)
                            for e in np.eye(2)])
    fd_u = (step(x0, u + h) - step(x0, u - h)) / (2 * h)
    assert np.allclose(np.array(Phi), fd_x, atol=1e-6)
    assert np.allclose(np.array(S), fd_u, atol=1e-6)


def test_nmpc_respects_bounds_and_beats_the_unlearned_mpc(tmp_path):
    """Noise-free: the exact model tracks far better than ML-MPC with theta_hat0 = 3, d = 0
    ('none'), and every input satisfies the u, delta u and Delta u bounds."""
    over = ['reactor.noise_std=0', 'reactor.ca_noise_std=0', 'output.figures=false',
            'output.trajectories=false']
    cfg = short_cfg('nmpc', *over)
    ctrl = NmpcController(cfg)
    plant = make_plant(cfg)
    m = cfg.mpc
    u_prev = np.full(plant.n_samples, m.u_init)
    errs = []
    for batch in (1, 2):
        ctrl.start_batch(LpvModel(batch, np.zeros(60), np.zeros(60)))
        meas = plant.start_batch(batch)
        us, last, err = [], m.u_init, []
        for k in range(plant.n_samples):
            res = ctrl.compute(k, meas.y, meas.x)
            assert not res.fallback and res.status == 'solved'
            u = float(res.u[0])
            assert m.u_min - 1e-9 <= u <= m.u_max + 1e-9
            assert m.du_min - 1e-9 <= u - last <= m.du_max + 1e-9
            assert m.Du_min - 1e-9 <= u - u_prev[k] <= m.Du_max + 1e-9
            us.append(u)
            last = u
            meas = plant.step(res.u)
            err.append(ctrl.r[k + 1] - meas.y[0])
        ctrl.end_batch()
        u_prev = np.array(us)
        errs.append(np.linalg.norm(err))
    none = run_offline(short_cfg('none', *over), tmp_path)
    assert errs[0] < 0.2 * none[0]['error_norm']
    assert errs[1] <= errs[0] + 1e-9


def test_nmpc_without_state_uses_its_ca_prediction():
    cfg = short_cfg('nmpc', 'reactor.ca_noise_std=0')
    plant = make_plant(cfg)
    with_x, without_x = NmpcController(cfg), NmpcController(cfg)
    model = LpvModel(1, np.zeros(60), np.zeros(60))
    with_x.start_batch(model)
    without_x.start_batch(model)
    meas = plant.start_batch(1)
    for k in range(20):
        a = with_x.compute(k, meas.y, meas.x)
        b = without_x.compute(k, meas.y)
        # the open-loop CA prediction is almost exact, so the inputs nearly agree
        assert abs(a.u[0] - b.u[0]) < 0.05
        meas = plant.step(a.u)


def test_run_campaign_script(tmp_path):
    proc = subprocess.run([sys.executable, str(REPO / 'scripts' / 'run_campaign.py'),
                           '--config', str(REPO / 'config' / 'reactor_m2.yaml'),
                           '--set', 'batches=2', '--set', 'plant.batch_minutes=6.0',
                           '--offline', '--out', str(tmp_path / 'o')],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert 'batch 1/2  error_norm=' in proc.stdout and 'batch 2/2  error_norm=' in proc.stdout
    doc = json.loads((tmp_path / 'o' / 'summary.json').read_text())
    assert doc['method'] == 'm2'
    # another process, same seed: the same numbers as in this one
    cfg = load_config(REPO / 'config' / 'reactor_m2.yaml',
                      ['batches=2', 'plant.batch_minutes=6.0', 'output.figures=false'])
    here = run_offline(cfg, tmp_path / 'here')
    assert [e['error_norm'] for e in here] == [e['error_norm'] for e in doc['batches']]
    assert [e['theta_hat'] for e in here] == [e['theta_hat'] for e in doc['batches']]


def test_without_workspace_exits_2(tmp_path):
    """Without the built workspace on PYTHONPATH, the launcher says what to do and exits 2."""
    env = {k: v for k, v in os.environ.items() if k not in ('PYTHONPATH', 'AMENT_PREFIX_PATH')}
    proc = subprocess.run([sys.executable, str(REPO / 'scripts' / 'run_campaign.py'),
                           '--set', 'batches=1', '--out', str(tmp_path / 'o')],
                          capture_output=True, text=True, timeout=120, env=env)
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert 'is not installed: run scripts/setup.sh and source scripts/env.sh' in proc.stderr
