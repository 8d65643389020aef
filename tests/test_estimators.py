"""Estimators (Methods 1-3, IL-MPC, ILC) against independent computations.

Data come from an LPV simulation written out here (not lpv.py) or from the reactor plant.

One file over 400 lines: the tests of one subject, sharing its helpers and fixtures.
"""
import copy
import math

import numpy as np
import pytest
from scipy import optimize, signal

from mlmpc_core import config
from mlmpc_core.controllers.ilc import IlcFeedforward
from mlmpc_core.data import BatchData, LpvModel
from mlmpc_core.methods import METHODS, make_learner
from mlmpc_core.estimators.m2 import Method2
from mlmpc_core.estimators.m3 import prediction_error, theta_direction
from mlmpc_core.estimators.projection import f_bound, proj
from mlmpc_core.plants import make_plant

THETA = 0.09


def cfg_for(method='m1', minutes=80.0, **learner):
    cfg = config.load_config(None, [f'learner.method={method}',
                                    f'plant.batch_minutes={minutes}'])
    return config.override(cfg, {'learner.' + key.replace('__', '.'): value
                                 for key, value in learner.items()})


def heat(T, CA, p):
    """Eq. 17 written out independently of the package."""
    return -p.dHV_MCp * p.k0 * np.exp(-p.E_R / (np.asarray(T) + 273.15)) \
        * np.asarray(CA) ** 2


def input_profile(K, dt):
    """A fixed, exciting jacket-temperature trajectory within the rate bounds."""
    t = np.arange(K) * dt
    return 20.0 + 8.0 * np.sin(2 * np.pi * t / 23.0) + 3.0 * np.sin(2 * np.pi * t / 7.0)


def lpv_batch(cfg, batch=1, theta=THETA, d=None, u=None, noise=0.0, seed=0):
    """Batch of the exact ZOH LPV model; x[:, 1] is a decaying concentration."""
    K, dt = cfg.n_samples, cfg.plant.dt
    u = input_profile(K, dt) if u is None else u
    t = np.arange(K + 1) * dt
    if d is None:
        d = 0.4 * np.exp(-t[:-1] / 3.0)
    a = math.exp(-theta * dt)
    y = np.empty(K + 1)
    y[0] = 20.0
    for k in range(K):
        y[k + 1] = a * y[k] + (1 - a) * u[k] + (1 - a) / theta * d[k]
    rng = np.random.default_rng(seed)
    y_meas = y + noise * rng.standard_normal(K + 1)
    CA = 0.9 * np.exp(-t / 5.0)
    return BatchData(batch=batch, dt=dt, t=t, y=y_meas.reshape(-1, 1),
                     x=np.column_stack([y_meas, CA]), u=u.reshape(-1, 1),
                     reference=np.full((K + 1, 1), 25.0))


def plant_batch(cfg, batch=1, feedback=0.0):
    """One batch of the reactor plant under a fixed input plus optional P feedback."""
    plant = make_plant(cfg)
    K, dt = plant.n_samples, plant.dt
    u_ff = input_profile(K, dt)
    m = plant.start_batch(batch)
    ys, xs, us = [m.y.copy()], [m.x.copy()], []
    for k in range(K):
        u = float(np.clip(u_ff[k] + feedback * (25.0 - m.y[0]), 10.0, 50.0))
        m = plant.step(np.array([u]))
        us.append(u)
        ys.append(m.y.copy())
        xs.append(m.x.copy())
    data = BatchData(batch=batch, dt=dt, t=np.arange(K + 1) * dt, y=np.array(ys),
                     x=np.array(xs), u=np.array(us).reshape(-1, 1),
                     reference=np.full((K + 1, 1), 25.0))
    return data, plant.truth(batch)


@pytest.fixture(scope='module')
def noisy_plant_data():
    cfg = cfg_for('m2')
    return cfg, plant_batch(cfg, feedback=2.0)


# ---------------------------------------------------------------- Method 1
@pytest.mark.parametrize('interval', ['mean', 'point'])
def test_m1_d_hat_is_reaction_heat_of_measured_states(interval):
    cfg = cfg_for('m1', minutes=8.0, m1__d_interval=interval)
    rng = np.random.default_rng(3)
    data = lpv_batch(cfg, batch=7)
    data.x[:, 0] = 20 + 15 * rng.random(data.x.shape[0])
    data.x[:, 1] = 0.9 * rng.random(data.x.shape[0])
    model = make_learner(cfg).update(data, LpvModel(7, np.full(40, 3.0), np.zeros(40)))
    f = heat(data.x[:, 0], data.x[:, 1], cfg.reactor)
    expected = 0.5 * (f[:-1] + f[1:]) if interval == 'mean' else f[:-1]
    np.testing.assert_allclose(model.d_hat, expected, rtol=1e-13, atol=0)
    assert model.batch == 8 and model.theta_known
    np.testing.assert_array_equal(model.theta_hat, np.full(40, 0.05))  # schedule, batch 7


@pytest.mark.parametrize('prefilter,rel', [(1.0, 1e-6), (0.2, 1e-3)])
def test_m1_ls_recovers_theta_on_exact_lpv_data(prefilter, rel):
    # no prefilter: exact up to the ridge pull (1e-9 of the regressor energy towards
    # theta_hat0 = 3); with it, only the filter's edge transients remain
    cfg = cfg_for('m1_ls', minutes=40.0, m1__d_interval='point',
                  m1_ls__prefilter_cutoff=prefilter)
    K, dt = cfg.n_samples, cfg.plant.dt
    t = np.arange(K + 1) * dt
    CA = 0.9 * np.exp(-t / 5.0)
    u = input_profile(K, dt)
    y = np.empty(K + 1)
    y[0] = 20.0
    a = math.exp(-THETA * dt)
    for k in range(K):  # d_k = f(T_k, CA_k), held over the interval (ZOH)
        d = heat(y[k], CA[k], cfg.reactor)
        y[k + 1] = a * y[k] + (1 - a) * u[k] + (1 - a) / THETA * d
    data = BatchData(1, dt, t, y.reshape(-1, 1), np.column_stack([y, CA]), u.reshape(-1, 1),
                     np.full((K + 1, 1), 25.0))
    est = make_learner(cfg)
    model = est.update(data, est.initial_model())
    assert model.theta_hat == pytest.approx(np.full(K, THETA), rel=rel)
    assert not model.theta_known


def test_m1_ls_recovers_theta_on_noise_free_reactor():
    cfg = config.override(cfg_for('m1_ls', minutes=40.0),
                          {'reactor.noise_std': 0.0, 'reactor.ca_noise_std': 0.0})
    data, truth = plant_batch(cfg, feedback=1.0)
    est = make_learner(cfg)
    assert est.update(data, est.initial_model()).theta_hat[0] == \
        pytest.approx(truth['theta'], rel=0.01)
    # the interval mean of the reaction heat is what the ZOH step needs: without the
    # prefilter (whose edge effects would mask it) it beats the left-point value by far
    errs = {}
    for interval in ('mean', 'point'):
        c = config.override(cfg, {'learner.m1.d_interval': interval,
                                  'learner.m1_ls.prefilter_cutoff': 1.0})
        est = make_learner(c)
        errs[interval] = abs(est.update(data, est.initial_model()).theta_hat[0] - truth['theta'])
    assert errs['mean'] < 0.1 * errs['point'] and errs['mean'] < 1e-4 * truth['theta']


def test_m1_ls_is_close_on_noisy_reactor(noisy_plant_data):
    cfg, (data, truth) = noisy_plant_data
    cfg = config.override(cfg, {'learner.method': 'm1_ls'})
    est = make_learner(cfg)
    model = est.update(data, est.initial_model())
    assert model.theta_hat[0] == pytest.approx(truth['theta'], rel=0.1)


# ---------------------------------------------------------------- Method 2
def lasso_reference(est, y, u, lam):
    """Independent solution of min ||A g - b||^2 + lam ||D g||_1 (scipy, smooth forms)."""
    A, b = est.regression(y, u)
    A = A.toarray()
    K = u.size
    dt = est.dt
    g_lo = 2 / dt * math.tanh(est.theta_min * dt / 2)
    g_hi = 2 / dt * math.tanh(est.theta_max * dt / 2)
    if est.opts.penalty == 'l1':  # gamma = p - m, p, m >= 0 (the sign of g: g >= 0 here)
        def fun(z):
            g, p, m = z[0], z[1:K + 1], z[K + 1:]
            gamma = np.concatenate([[g], p - m])
            r = A @ gamma - b
            val = r @ r + lam * (abs(g) + p.sum() + m.sum())
            grad_gamma = 2 * A.T @ r
            return val, np.concatenate([[grad_gamma[0] + lam], grad_gamma[1:] + lam,
                                        -grad_gamma[1:] + lam])
        z0 = np.concatenate([[0.5], np.zeros(2 * K)])
        bounds = [(max(g_lo, 0.0), g_hi)] + [(0, None)] * (2 * K)
        res = optimize.minimize(fun, z0, jac=True, method='L-BFGS-B', bounds=bounds,
                                options=dict(ftol=1e-15, gtol=1e-12, maxiter=50000,
                                             maxfun=100000))
        return res.x[0], res.x[1:K + 1] - res.x[K + 1:], res.fun
    assert est.opts.penalty == 'tv'  # q = q0 + cumsum(p - m)
    def unpack(z):
        g, q0, p, m = z[0], z[1], z[2:K + 1], z[K + 1:]
        return g, q0 + np.concatenate([[0.0], np.cumsum(p - m)]), p, m
    def fun(z):
        g, q, p, m = unpack(z)
        r = A @ np.concatenate([[g], q]) - b
        gg = 2 * A.T @ r
        gq = gg[1:]
        tail = np.cumsum(gq[::-1])[::-1][1:]  # d q_j / d p_i = 1 for j > i
        val = r @ r + lam * (p.sum() + m.sum())
        return val, np.concatenate([[gg[0], gq.sum()], tail + lam, -tail + lam])
    z0 = np.concatenate([[0.5, 0.0], np.zeros(2 * (K - 1))])
    bounds = [(g_lo, g_hi), (None, None)] + [(0, None)] * (2 * (K - 1))
    res = optimize.minimize(fun, z0, jac=True, method='L-BFGS-B', bounds=bounds,
                            options=dict(ftol=1e-15, gtol=1e-12, maxiter=50000, maxfun=100000))
    g, q, _, _ = unpack(res.x)
    return g, q, res.fun


@pytest.mark.parametrize('penalty,lam', [('tv', 0.05), ('l1', 0.02)])
def test_m2_qp_matches_independent_lasso(penalty, lam):
    cfg = cfg_for('m2', minutes=8.0, m2__penalty=penalty)
    est = Method2(cfg)
    data = lpv_batch(cfg, noise=0.05, seed=1)
    y, u = data.y[:, 0], data.u[:, 0]
    g, q, status = est.solve_qp(y, u, lam)
    g_ref, q_ref, f_ref = lasso_reference(est, y, u, lam)
    A, b = est.regression(y, u)
    gamma = np.concatenate([[g], q])
    r = A @ gamma - b
    pen = np.abs(np.diff(q)).sum() if penalty == 'tv' else np.abs(gamma).sum()
    f_qp = r @ r + lam * pen
    assert f_qp == pytest.approx(f_ref, rel=1e-7)
    assert g == pytest.approx(g_ref, rel=1e-4, abs=1e-6)
    np.testing.assert_allclose(q, q_ref, atol=1e-4 * np.abs(q_ref).max())


def test_m2_fused_qp_satisfies_optimality():
    """Fused lasso: no small move of the OSQP solution lowers the objective."""
    cfg = cfg_for('m2', minutes=8.0)
    est = Method2(cfg)
    data = lpv_batch(cfg, noise=0.05, seed=2)
    y, u = data.y[:, 0], data.u[:, 0]
    lam = 0.05
    g, q, _ = est.solve_qp(y, u, lam)
    A, b = est.regression(y, u)
    def obj(gamma):
        r = A @ gamma - b
        qq = gamma[1:]
        return r @ r + lam * (np.abs(np.diff(qq)).sum() + est.opts.rho * np.abs(qq).sum())
    gamma = np.concatenate([[g], q])
    f0 = obj(gamma)
    rng = np.random.default_rng(0)
    for _ in range(200):
        step = 1e-4 * rng.standard_normal(gamma.size)
        assert obj(gamma + step) >= f0 - 1e-10
    # an independent derivative-free polish does not find a better point either
    res = optimize.minimize(obj, gamma, method='Powell',
                            options=dict(xtol=1e-10, ftol=1e-14, maxfev=20000))
    assert res.fun >= f0 - 1e-8 * abs(f0)


def test_m2_noise_free_lpv_recovers_theta():
    cfg = cfg_for('m2', minutes=40.0)
    data = lpv_batch(cfg)
    est = make_learner(cfg)
    model = est.update(data, est.initial_model())
    assert model.theta_hat[0] == pytest.approx(THETA, rel=0.02)


def test_m2_default_lambda_on_noisy_closed_loop_reactor(noisy_plant_data):
    cfg, (data, truth) = noisy_plant_data
    est = make_learner(cfg)
    model = est.update(data, est.initial_model())
    assert model.theta_hat[0] == pytest.approx(truth['theta'], rel=0.1)
    d_true = truth['d']
    d_err = np.sqrt(np.mean((model.d_hat - d_true) ** 2))
    assert d_err < 0.6 * np.sqrt(np.mean(d_true ** 2))  # better than d_hat = 0


def test_m2_theta_is_bounded():
    cfg = cfg_for('m2', minutes=8.0)
    cfg = config.override(cfg, {'learner.theta_max': 0.05,  # below the true 0.09
                                'learner.theta_hat0': 0.05})
    est = make_learner(cfg)
    model = est.update(lpv_batch(cfg), est.initial_model())
    assert model.theta_hat[0] <= 0.05 + 1e-9


# ---------------------------------------------------------------- projection
BOUNDS = (0.0, 5.0, 0.1)


def test_proj_is_identity_inside_and_for_inward_y():
    lo, hi, eps = BOUNDS
    theta = np.linspace(lo, hi, 1001)
    y = np.random.default_rng(0).normal(scale=10, size=theta.size)
    p = proj(theta, y, lo, hi, eps)
    f = f_bound(theta, lo, hi, eps)
    inside = f <= 0
    np.testing.assert_array_equal(p[inside], y[inside])
    inward = (theta - 2.5) * y <= 0
    np.testing.assert_array_equal(p[inward], y[inward])
    assert f_bound(hi, lo, hi, eps) == pytest.approx(1.0)
    assert f_bound(lo, lo, hi, eps) == pytest.approx(1.0)


def test_proj_convexity_property_and_no_outward_motion():
    lo, hi, eps = BOUNDS
    rng = np.random.default_rng(1)
    theta = rng.uniform(lo, hi, 5000)
    y = rng.normal(scale=5, size=theta.size)
    star = rng.uniform(lo, hi, theta.size)
    star = star[f_bound(star, lo, hi, eps) <= 0][:1000]
    th, yy = theta[:star.size], y[:star.size]
    # Hovakimyan & Cao, Lemma B.2: (theta - theta*)^T (Proj(theta, y) - y) <= 0
    # (the projection only removes an outward part, so Proj - y points towards theta*)
    assert np.all((th - star) * (proj(th, yy, lo, hi, eps) - yy) <= 1e-12)
    outside = f_bound(th, lo, hi, eps) > 0
    assert np.any((th - star)[outside] * (proj(th, yy, lo, hi, eps) - yy)[outside] < 0)
    # on the boundary (f = 1) nothing points outwards
    assert proj(hi, 7.0, lo, hi, eps) == pytest.approx(0.0, abs=1e-12)
    assert proj(lo, -7.0, lo, hi, eps) == pytest.approx(0.0, abs=1e-12)
    assert proj(hi, -7.0, lo, hi, eps) == -7.0


def test_proj_keeps_theta_bounded_under_any_y():
    lo, hi, eps = BOUNDS
    rng = np.random.default_rng(2)
    theta = np.full(200, 2.5)
    h = 1e-4  # steps of ~0.02, small against the 0.23-wide band where 0 < f <= 1
    for _ in range(5000):  # Euler flow of theta' = Proj(theta, y) with wild, biased y
        y = rng.normal(loc=100.0, scale=200, size=theta.size) * np.sign(theta - 2.5 + 1e-9)
        theta = theta + h * proj(theta, y, lo, hi, eps)
        assert np.all(f_bound(theta, lo, hi, eps) <= 1.2)
    assert theta.min() >= lo - 0.03 and theta.max() <= hi + 0.03
    assert theta.max() > 4.7 and theta.min() < 0.3  # it was pushed to both bounds
    # the Method 3 update clips the discrete step: exactly inside, whatever the error
    cfg = cfg_for('m3', minutes=8.0, m3__gamma_theta=1e6)
    est = make_learner(cfg)
    model = est.update(lpv_batch(cfg, noise=1.0), est.initial_model())
    assert np.all(model.theta_hat >= 0.0) and np.all(model.theta_hat <= 5.0)


# ---------------------------------------------------------------- Method 3
def test_m3_theta_direction_is_minus_gradient_of_prediction_error():
    cfg = cfg_for('m3', minutes=4.0)
    data = lpv_batch(cfg, noise=0.1)
    y, u, dt = data.y[:, 0], data.u[:, 0], data.dt
    rng = np.random.default_rng(4)
    theta = rng.uniform(0.05, 2.0, u.size)
    d = rng.normal(scale=0.3, size=u.size)
    def J(th):
        x = np.empty(u.size + 1)
        x[0] = y[0]
        for k in range(u.size):
            a = math.exp(-th[k] * dt)
            x[k + 1] = a * x[k] + (1 - a) * u[k] + (1 - a) / th[k] * d[k]
        return 0.5 * np.sum((y - x) ** 2)
    g = theta_direction(y, u, theta, d, dt)
    fd = np.empty(u.size)
    for j in range(u.size):
        e = np.zeros(u.size)
        e[j] = 1e-6
        fd[j] = -(J(theta + e) - J(theta - e)) / 2e-6
    np.testing.assert_allclose(g, fd, rtol=1e-5, atol=1e-8)


def test_m3_prediction_error_falls_batch_to_batch_on_fixed_plant():
    cfg = cfg_for('m3', minutes=40.0)
    est = make_learner(cfg)
    model = est.initial_model()
    norms = []
    for batch in range(1, 7):
        data = lpv_batch(cfg, batch=batch, noise=0.1, seed=batch)
        ebar, _ = prediction_error(data.y[:, 0], data.u[:, 0], model.theta_hat,
                                   model.d_hat, data.dt)
        norms.append(np.linalg.norm(ebar))
        model = est.update(data, model)
    assert all(b < a for a, b in zip(norms, norms[1:])), norms
    assert norms[-1] < 0.3 * norms[0]
    assert model.theta_hat.mean() < 3.0  # theta moves towards the plant's 0.09


def test_m3_d_update_contracts_error_by_one_minus_lambda():
    cfg = cfg_for('m3', minutes=8.0, m3__gamma_theta=0.0, m3__smooth_cutoff=1.0)
    est = make_learner(cfg)
    data = lpv_batch(cfg, noise=0.1)
    model = est.initial_model()
    e0, _ = prediction_error(data.y[:, 0], data.u[:, 0], model.theta_hat, model.d_hat, data.dt)
    new = est.update(data, model)
    e1, _ = prediction_error(data.y[:, 0], data.u[:, 0], new.theta_hat, new.d_hat, data.dt)
    np.testing.assert_allclose(e1, 0.75 * e0, atol=1e-10)


# ---------------------------------------------------------------- IL-MPC
def test_ilmpc_keeps_theta_and_cancels_one_step_residual():
    cfg = cfg_for('ilmpc', minutes=8.0, ilmpc__smooth_cutoff=1.0)
    est = make_learner(cfg)
    data = lpv_batch(cfg, noise=0.1)
    model = est.update(data, est.initial_model())
    np.testing.assert_array_equal(model.theta_hat, np.full(40, 3.0))
    y, u, dt = data.y[:, 0], data.u[:, 0], data.dt
    a = math.exp(-3.0 * dt)
    pred = a * y[:-1] + (1 - a) * u + (1 - a) / 3.0 * model.d_hat
    np.testing.assert_allclose(pred, y[1:], atol=1e-10)  # lambda_d = 1: whole mismatch


def test_ilmpc_one_step_error_falls_on_fixed_plant():
    cfg = cfg_for('ilmpc', minutes=40.0, ilmpc__lambda_d=0.5)
    est = make_learner(cfg)
    model = est.initial_model()
    res = []
    for batch in range(1, 5):
        data = lpv_batch(cfg, batch=batch, noise=0.1, seed=batch)
        r, _ = est.one_step_residual(data.y[:, 0], data.u[:, 0], model.theta_hat, model.d_hat)
        res.append(np.linalg.norm(r))
        model = est.update(data, model)
    assert all(b < a for a, b in zip(res, res[1:])), res


# ---------------------------------------------------------------- ILC
def test_ilc_q_filter_is_zero_phase():
    cfg = cfg_for('ilc')
    est = make_learner(cfg)
    K = cfg.n_samples
    k = np.arange(K)
    # a sine well inside the pass band comes out with no shift (a causal filter would lag)
    s = np.sin(2 * np.pi * k / 80.0)
    out = est.q_filter(s)
    mid = slice(50, K - 50)
    lags = np.arange(-10, 11)
    corr = [np.dot(out[mid], np.roll(s, lag)[mid]) for lag in lags]
    assert lags[int(np.argmax(corr))] == 0
    np.testing.assert_allclose(out[mid], s[mid], atol=0.02)
    # impulse response is symmetric about the impulse
    imp = np.zeros(K)
    imp[K // 2] = 1.0
    h = est.q_filter(imp)
    np.testing.assert_allclose(h[K // 2 - 40:K // 2], h[K // 2 + 40:K // 2:-1], atol=1e-12)


def test_ilc_update_is_arimoto_with_q_filter():
    cfg = cfg_for('ilc', minutes=8.0)
    est = make_learner(cfg)
    data = lpv_batch(cfg, noise=0.1)
    data.reference[:, 0] = np.linspace(20, 45, 41)
    m1 = est.initial_model()
    np.testing.assert_array_equal(m1.u_ff, np.full(40, 20.0))
    model = est.update(data, m1)
    e = data.reference[:, 0] - data.y[:, 0]
    b, a = signal.butter(2, 0.2)
    expected = np.clip(signal.filtfilt(b, a, data.u[:, 0] + 0.5 * e[1:]), 10, 50)
    np.testing.assert_allclose(model.u_ff, expected, rtol=1e-12, atol=1e-12)
    assert model.batch == 2


def test_ilc_feedforward_controller():
    cfg = cfg_for('ilc', minutes=8.0)
    ctl = IlcFeedforward(cfg)
    u_ff = np.concatenate([np.full(10, 60.0), np.full(10, 5.0), np.full(20, 22.0)])
    ctl.start_batch(LpvModel(1, np.full(40, 3.0), np.zeros(40), u_ff=u_ff))
    us = []
    for k in range(40):
        res = ctl.compute(k, np.array([np.nan]))
        assert res.status == 'ilc' and res.solve_us == 0.0 and not res.fallback
        us.append(res.u[0])
    us = np.array(us)
    assert us.min() >= 10 and us.max() <= 50
    assert np.all(np.abs(np.diff(np.concatenate([[20.0], us]))) <= 1.0 + 1e-12)
    assert us[0] == 21.0 and us[-1] == 22.0
    ctl.end_batch()
    st = ctl.stats()
    assert st == {'qp_solve_us': {'median': 0.0, 'p99': 0.0}, 'fallback_count': 0,
                  'samples': 40}
    with pytest.raises(ValueError):
        ctl.compute(40, np.array([20.0]))


# ---------------------------------------------------------------- all estimators
@pytest.mark.parametrize('method', sorted(METHODS))
def test_every_estimator_is_pure_and_returns_next_batch_model(method):
    cfg = cfg_for(method, minutes=8.0)
    est = make_learner(cfg)
    m0 = est.initial_model()
    assert m0.batch == 1 and m0.theta_hat.shape == (40,) and m0.d_hat.shape == (40,)
    # the exact-model bound's learner reports the plant's true theta; the others start
    # from learner.theta_hat0
    np.testing.assert_array_equal(m0.theta_hat, cfg.theta_for_batch(1) if method == 'nmpc'
                                  else cfg.learner.theta_hat0)
    assert m0.theta_known == (method == 'nmpc')
    np.testing.assert_array_equal(m0.d_hat, 0.0)
    data = lpv_batch(cfg, noise=0.1)
    before = copy.deepcopy((data, m0))
    a = est.update(data, m0)
    b = make_learner(copy.deepcopy(cfg)).update(copy.deepcopy(before[0]),
                                                  copy.deepcopy(before[1]))
    assert a.batch == 2
    np.testing.assert_array_equal(a.theta_hat, b.theta_hat)
    np.testing.assert_array_equal(a.d_hat, b.d_hat)
    np.testing.assert_array_equal(data.y, before[0].y)  # inputs not modified
    np.testing.assert_array_equal(m0.d_hat, before[1].d_hat)
    assert np.all(np.isfinite(a.theta_hat)) and np.all(np.isfinite(a.d_hat))
    if method in ('none', 'nmpc'):
        np.testing.assert_array_equal(a.theta_hat, m0.theta_hat)
        np.testing.assert_array_equal(a.d_hat, m0.d_hat)


def _broken(data, what):
    d = copy.deepcopy(data)
    if what == 'nan_y':
        d.y[5, 0] = np.nan
    elif what == 'inf_u':
        d.u[3, 0] = np.inf
    elif what == 'nan_x':
        d.x[2, 1] = np.nan
    elif what == 'short_u':
        d.u = d.u[:-1]
    elif what == 'flat_y':
        d.y = d.y[:, 0]
    elif what == 'no_ca':
        d.x = d.x[:, :1]
    elif what == 'dt':
        d.dt = 0.3
    return d


@pytest.mark.parametrize('method', sorted(METHODS))
@pytest.mark.parametrize('what', ['nan_y', 'inf_u', 'nan_x', 'short_u', 'flat_y', 'dt',
                                  'model_len', 'model_nan', 'no_ca'])
def test_every_estimator_rejects_bad_input(method, what):
    cfg = cfg_for(method, minutes=8.0)
    est = make_learner(cfg)
    data = lpv_batch(cfg)
    model = est.initial_model()
    if what == 'no_ca' and method not in ('m1', 'm1_ls'):
        est.update(_broken(data, what), model)  # only Method 1 needs the concentration
        return
    if what == 'model_len':
        model = LpvModel(1, np.full(39, 3.0), np.zeros(39))
    elif what == 'model_nan':
        model.d_hat[4] = np.nan
    else:
        data = _broken(data, what)
    with pytest.raises(ValueError):
        est.update(data, model)


def test_an_unknown_method_is_refused():
    cfg = cfg_for('m1', minutes=8.0)
    with pytest.raises(config.ConfigError, match="learner.method.*'m4'"):
        config.override(cfg, {'learner.method': 'm4'})
