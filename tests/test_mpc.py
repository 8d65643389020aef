import math

import numpy as np
import pytest
from scipy.optimize import minimize

from mlmpc_core.config import default_config, override
from mlmpc_core.controllers.input_constraints import InputBounds, accept_status
from mlmpc_core.controllers.mpc import MlMpc
from mlmpc_core.data import LpvModel
from mlmpc_core.lpv import simulate
from mlmpc_core.plants import make_plant
from mlmpc_core.reference import reference_trajectory

TOL = 1e-9  # bounds are enforced exactly (the applied input is clipped into the box)


def _cfg(batch_minutes=80.0, noise=0.1, **mpc):
    values = {'plant.batch_minutes': batch_minutes, 'reactor.noise_std': noise,
              'reactor.ca_noise_std': noise / 50}
    for key, value in mpc.items():
        if key == 'osqp':
            values.update({f'mpc.osqp.{k}': v for k, v in value.items()})
        else:
            values[f'mpc.{key}'] = value
    return override(default_config(), values)


def _model(K, theta, d=0.0, batch=1):
    return LpvModel(batch, np.broadcast_to(theta, (K,)).copy(), np.broadcast_to(d, (K,)).copy())


def _run_batch(cfg, mpc, plant, model, batch):
    mpc.start_batch(model)
    m = plant.start_batch(batch)
    ys, us, results = [m.y[0]], [], []
    for k in range(plant.n_samples):
        res = mpc.compute(k, m.y)
        results.append(res)
        us.append(res.u[0])
        m = plant.step(res.u)
        ys.append(m.y[0])
    u_prev = mpc.u_prev_batch.copy()
    mpc.end_batch()
    return np.array(ys), np.array(us), u_prev, results


def _assert_bounds(cfg, u, u_prev_batch):
    mc = cfg.mpc
    du = np.diff(np.concatenate([[mc.u_init], u]))
    assert np.all(u >= mc.u_min - TOL) and np.all(u <= mc.u_max + TOL)
    assert np.all(du >= mc.du_min - TOL) and np.all(du <= mc.du_max + TOL)
    Du = u - u_prev_batch
    assert np.all(Du >= mc.Du_min - TOL) and np.all(Du <= mc.Du_max + TOL)


def test_condensed_prediction_matches_step_by_step():
    cfg = _cfg()
    K = 400
    rng = np.random.default_rng(3)
    theta = rng.uniform(0.03, 3.0, K)
    d = rng.uniform(-0.5, 1.5, K)
    mpc = MlMpc(cfg)
    mpc.start_batch(LpvModel(1, theta, d))
    for k in (0, 123, K - 30, K - 7):
        z = rng.uniform(10, 50, mpc.N)
        qp = mpc.qp_data(k, 27.3, 22.0)
        Nk = qp['Nk']
        x = simulate(27.3, z[:Nk], theta[k:k + Nk], d[k:k + Nk], mpc.dt)
        np.testing.assert_allclose((qp['f'] + qp['G'] @ z)[:Nk], x[1:], rtol=0, atol=1e-10)


def _dense_objective(qp, z):
    return 0.5 * z @ qp['H'] @ z + qp['g'] @ z


def _slsqp(qp, A, z0):
    fin_lo = qp['lo'] > -1e29
    fin_hi = qp['hi'] < 1e29
    cons = [{'type': 'ineq', 'fun': lambda z: (A @ z - qp['lo'])[fin_lo], 'jac': lambda z: A[fin_lo]},
            {'type': 'ineq', 'fun': lambda z: (qp['hi'] - A @ z)[fin_hi], 'jac': lambda z: -A[fin_hi]}]
    res = minimize(lambda z: _dense_objective(qp, z), z0, jac=lambda z: qp['H'] @ z + qp['g'],
                   constraints=cons, method='SLSQP', options={'ftol': 1e-13, 'maxiter': 500})
    assert res.success, res.message
    return res.x


@pytest.mark.parametrize('k', [3, 40, 395])
def test_osqp_solution_matches_slsqp(k):
    # theta_hat = 0.09 with d_hat = 0 and tight delta u bounds: the slow model asks for fast
    # input moves, so bounds are active and the comparison covers the constrained QP
    cfg = _cfg(noise=0.0, du_min=-0.2, du_max=0.2)
    plant = make_plant(cfg)
    mpc = MlMpc(cfg)
    K = plant.n_samples
    mpc.start_batch(_model(K, 0.09))
    m = plant.start_batch(1)
    for j in range(k + 1):
        qp = mpc.qp_data(j, m.y[0], mpc.u_applied[j - 1] if j else cfg.mpc.u_init)
        res = mpc.compute(j, m.y)
        if j < k:
            m = plant.step(res.u)
    z_osqp = mpc.last_plan
    A = mpc.dense_A(qp['G'])
    z_ref = _slsqp(qp, A, np.full(mpc.N, mpc.u_applied[k - 1]))  # holding u is feasible
    f_osqp, f_ref = _dense_objective(qp, z_osqp), _dense_objective(qp, z_ref)
    assert abs(f_osqp - f_ref) <= 1e-6 * max(1.0, abs(f_ref))
    np.testing.assert_allclose(z_osqp, z_ref, atol=1e-4)
    Az = A @ z_osqp
    n_active = int(np.sum(np.isclose(Az, qp['lo'], atol=1e-5) & (qp['lo'] < qp['hi'])) +
                   np.sum(np.isclose(Az, qp['hi'], atol=1e-5) & (qp['lo'] < qp['hi'])))
    assert n_active >= 1 or k == 395
    if k == 395:  # shrinking horizon: past the batch end the input is held
        Nk = qp['Nk']
        assert Nk == 5
        np.testing.assert_allclose(z_osqp[Nk:], z_osqp[Nk - 1], atol=1e-6)


def test_bounds_hold_over_batches_and_one_setup_per_batch():
    cfg = _cfg()
    plant = make_plant(cfg)
    mpc = MlMpc(cfg)
    K = plant.n_samples
    prob = None
    model = _model(K, 3.0)
    for batch in (1, 2):
        ys, us, u_prev, results = _run_batch(cfg, mpc, plant, model, batch)
        _assert_bounds(cfg, us, u_prev)
        if prob is None:
            nnz = (mpc.P_nnz, mpc.A_nnz)
        # one OSQP setup per batch (no solver state crosses batches), none within a batch:
        # shrinking horizon included
        assert mpc._prob is not prob and mpc.setup_count == batch
        prob = mpc._prob
        st = mpc.stats()
        assert st['samples'] == K and st['fallback_count'] == 0
        assert st['qp_solve_us']['median'] > 0
        assert all(r.status == 'solved' for r in results)
        model = _model(K, 0.09, plant.truth(batch)['d'], batch + 1)
    assert (mpc.P_nnz, mpc.A_nnz) == nnz == (465, 89)
    np.testing.assert_array_equal(mpc.u_prev_batch, us)  # end_batch committed batch 2


def test_state_bounds_update_A_values_without_resetup():
    cfg = _cfg(batch_minutes=20.0, noise=0.0, x_max=29.0, terminal_x_min=19.0)
    plant = make_plant(cfg)
    mpc = MlMpc(cfg)
    K = plant.n_samples
    rng = np.random.default_rng(0)
    theta = rng.uniform(0.05, 0.15, K)  # time-varying theta_hat: A and P values change
    ys, us, u_prev, _ = _run_batch(cfg, mpc, plant, LpvModel(1, theta, np.zeros(K)), 1)
    assert mpc.setup_count == 1 and mpc.A_nnz == 89 + 465
    _assert_bounds(cfg, us, u_prev)
    assert mpc.stats()['fallback_count'] == 0


def test_fallback_when_osqp_stops_early():
    cfg = _cfg(batch_minutes=4.0, osqp={'max_iter': 1})
    plant = make_plant(cfg)
    mpc = MlMpc(cfg)
    K = plant.n_samples
    ys, us, u_prev, results = _run_batch(cfg, mpc, plant, _model(K, 3.0), 1)
    assert all(r.fallback and r.status.startswith('fallback:') for r in results)
    assert 'maximum iterations' in results[0].status
    assert mpc.stats()['fallback_count'] == K
    _assert_bounds(cfg, us, u_prev)
    np.testing.assert_allclose(us, cfg.mpc.u_init)  # u^0 = u_init is inside the box


def test_nonfinite_measurement_holds_last_input():
    cfg = _cfg(batch_minutes=4.0)
    mpc = MlMpc(cfg)
    K = 20
    mpc.start_batch(_model(K, 0.09))
    r0 = mpc.compute(0, np.array([20.0]))
    r1 = mpc.compute(1, np.array([np.nan]))
    assert r1.fallback and r1.status == 'fallback:nonfinite_measurement'
    assert r1.u[0] == r0.u[0]
    r2 = mpc.compute(2, 20.5)  # a float is accepted too
    assert not r2.fallback
    assert mpc.stats()['fallback_count'] == 1 and mpc.stats()['samples'] == 3
    with pytest.raises(ValueError):
        mpc.compute(5, 20.0)  # out of order
    with pytest.raises(ValueError):
        mpc.compute(3, np.array([1.0, 2.0]))


def test_start_batch_validates_model():
    cfg = _cfg(batch_minutes=4.0)
    mpc = MlMpc(cfg)
    with pytest.raises(ValueError, match='shape'):
        mpc.start_batch(_model(19, 0.09))
    bad = _model(20, 0.09)
    bad.d_hat[4] = np.nan
    with pytest.raises(ValueError, match='non-finite'):
        mpc.start_batch(bad)
    with pytest.raises(ValueError, match='>= 0'):
        mpc.start_batch(_model(20, -0.1))


def test_closed_loop_with_true_model_tracks_reference():
    cfg = _cfg(noise=0.0)
    plant = make_plant(cfg)
    mpc = MlMpc(cfg)
    K = plant.n_samples
    r = reference_trajectory(cfg)
    ys1, *_ = _run_batch(cfg, mpc, plant, _model(K, 0.09), 1)
    d_true = plant.truth(1)['d']
    ys2, *_ = _run_batch(cfg, mpc, plant, _model(K, 0.09, d_true, 2), 2)
    err1, err2 = np.linalg.norm(r - ys1), np.linalg.norm(r - ys2)
    assert err2 < 3.0, (err1, err2)
    assert err2 < 0.5 * err1  # knowing the reaction heat is what makes the difference


@pytest.mark.parametrize('case', ['reactor', 'input_gain_state_rows'])
def test_compute_hands_the_solver_the_dense_qp_exactly(case):
    # compute() builds q, l, u and P from per-batch tables; they must be qp_data's numbers to
    # the bit: OSQP's termination test turns rounding-level differences into 1e-7 changes of
    # the applied inputs
    extra = {} if case == 'reactor' else {'x_max': 29.0, 'terminal_x_min': 19.0}
    cfg = _cfg(batch_minutes=20.0, **extra)
    plant = make_plant(cfg)
    mpc = MlMpc(cfg)
    K = plant.n_samples
    rng = np.random.default_rng(5)
    theta = np.where(np.arange(K) < K // 2, 0.09, rng.uniform(0.05, 0.15, K))
    b_hat = None if case == 'reactor' else rng.uniform(0.05, 0.1, K)
    mpc.start_batch(LpvModel(1, theta, rng.uniform(0.0, 0.3, K), b_hat=b_hat))
    m = plant.start_batch(1)
    sent_P = mpc._last_Px.copy()
    n_P_updates = 0
    for k in range(K):
        u_last = mpc.u_applied[k - 1] if k else cfg.mpc.u_init
        qp = mpc.qp_data(k, m.y[0], u_last)
        res = mpc.compute(k, m.y)
        q, lo, hi = mpc.last_qp
        np.testing.assert_array_equal(q, qp['g'])
        np.testing.assert_array_equal(lo, qp['lo'])
        np.testing.assert_array_equal(hi, qp['hi'])
        Px = qp['H'][mpc._P_rows, mpc._P_cols]
        if not np.array_equal(Px, sent_P):
            n_P_updates += 1
            sent_P = Px
        np.testing.assert_array_equal(mpc._last_Px, sent_P)  # the P values OSQP holds
        if mpc.has_state_rows:
            np.testing.assert_array_equal(mpc._last_Ax, mpc._ax_values(qp['G']))
        assert not res.fallback
        m = plant.step(res.u)
    # P goes to OSQP only when its values changed: at every sample of the time-varying half,
    # in the constant half only where rounding of the cumulative theta_hat dt moved them
    assert K - K // 2 <= n_P_updates < K


def test_input_bounds_box_clip_and_fallback():
    """The rules every controller applies (controllers.input_constraints), on numbers
    worked by hand: u in [10, 50], delta u in [-1, 1], Delta u in [-10, 10]."""
    b = InputBounds(10.0, 50.0, -1.0, 1.0, -10.0, 10.0)
    assert b.box(30.0, 35.0) == (29.0, 31.0)
    assert b.box(30.0, 45.0) == (35.0, 31.0)  # empty: the previous batch is too far
    assert b.clip(40.0, 30.0, 35.0) == 31.0 and b.clip(20.0, 30.0, 35.0) == 29.0
    # an empty box keeps the u and delta u bounds, dropping Delta u
    assert b.clip(40.0, 30.0, 45.0) == 31.0
    assert b.fallback(30.0, 35.0) == 31.0 and b.fallback(30.0, 29.5) == 29.5
    assert b.clip_rate(60.0, 49.5) == 50.0 and b.clip_rate(5.0, 30.0) == 29.0
    # a last input no allowed step gets back from: the plant's u limits win
    assert b.clip_rate(20.0, 5.0) == 10.0 and b.clip_rate(20.0, 70.0) == 50.0
    assert b.clip(20.0, 5.0, 5.0) == 10.0
    assert accept_status('solved', math.nan, 1e-4)
    assert accept_status('solved inaccurate', 1e-5, 1e-4)
    assert not accept_status('solved inaccurate', 1e-3, 1e-4)
    assert not accept_status('solved inaccurate', math.nan, 1e-4)
    assert not accept_status('maximum iterations reached', 0.0, 1e-4)
