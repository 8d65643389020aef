import numpy as np
import pytest
from scipy.integrate import solve_ivp

from mlmpc_core.config import default_config, override
from mlmpc_core.plants import make_plant
from mlmpc_core.cases.reactor.plant import reaction_heat, reactor_jacobian, reactor_rhs


def _cfg(batch_minutes=80.0, **reactor):
    return override(default_config(), {'plant.batch_minutes': batch_minutes,
                                       **{f'reactor.{k}': v for k, v in reactor.items()}})


def _tj(k):
    return 20.0 + 15.0 * np.sin(0.05 * k)  # an input that moves through the range


def test_integration_matches_independent_explicit_solver():
    cfg = _cfg(noise_std=0.0, ca_noise_std=0.0, batch_minutes=16.0)  # 80 samples, reacting
    plant = make_plant(cfg)
    plant.start_batch(1)
    for k in range(plant.n_samples):
        plant.step(_tj(k))
    x = plant.truth(1)['x']
    # reference: DOP853 over the whole batch piecewise, very tight, no Jacobian
    p = cfg.reactor
    xr = np.array([p.T0, p.CA0])
    for k in range(plant.n_samples):
        sol = solve_ivp(lambda t, s: reactor_rhs(t, s, _tj(k), 0.09, p), (0, plant.dt), xr,
                        method='DOP853', rtol=1e-13, atol=1e-14)
        xr = sol.y[:, -1]
        np.testing.assert_allclose(x[k + 1], xr, rtol=0, atol=1e-7)
    assert x[-1, 1] < 0.5 * p.CA0  # the reaction did run


def test_no_reaction_exact_exponential_approach():
    cfg = _cfg(CA0=1e-300, noise_std=0.0, ca_noise_std=0.0, batch_minutes=4.0)
    plant = make_plant(cfg)
    plant.start_batch(1)
    for _ in range(plant.n_samples):
        plant.step(45.0)
    t = np.arange(plant.n_samples + 1) * plant.dt
    expected = 45.0 + (20.0 - 45.0) * np.exp(-0.09 * t)
    np.testing.assert_allclose(plant.truth(1)['x'][:, 0], expected, rtol=0, atol=1e-9)


def test_jacobian_matches_finite_differences():
    p = default_config().reactor
    for x in ([20.0, 0.9], [35.0, 0.3], [28.0, 0.05]):
        x = np.array(x)
        J = reactor_jacobian(0.0, x, 25.0, 0.09, p)
        Jfd = np.empty((2, 2))
        for j in range(2):
            h = 1e-6 * max(1.0, abs(x[j]))
            e = np.zeros(2)
            e[j] = h
            Jfd[:, j] = (reactor_rhs(0, x + e, 25.0, 0.09, p) - reactor_rhs(0, x - e, 25.0, 0.09, p)) / (2 * h)
        np.testing.assert_allclose(J, Jfd, rtol=1e-6, atol=1e-9)


def test_reaction_heat_vectorised_and_consistent_with_rhs():
    p = default_config().reactor
    T = np.array([20.0, 30.0, 35.0])
    CA = np.array([0.9, 0.5, 0.1])
    d = reaction_heat(T, CA, p)
    assert d.shape == (3,) and np.all(d > 0)  # exothermic: heats the reactor
    for i in range(3):  # with Tj = T only the reaction heat is left in dT/dt
        assert d[i] == pytest.approx(reactor_rhs(0, [T[i], CA[i]], T[i], 0.09, p)[0], rel=1e-14)


def _noisy_batch(cfg, batch, n=20):
    plant = make_plant(cfg)
    ms = [plant.start_batch(batch)]
    for _ in range(n):
        ms.append(plant.step(np.array([25.0])))
    return np.array([m.x for m in ms]), np.array([m.y for m in ms]), plant.truth(batch)


def test_noise_deterministic_per_seed_and_batch():
    cfg = _cfg()
    x1, y1, tr = _noisy_batch(cfg, 2)
    x2, y2, _ = _noisy_batch(cfg, 2)  # a fresh plant, as a separate process would be
    np.testing.assert_array_equal(x1, x2)
    np.testing.assert_array_equal(y1[:, 0], x1[:, 0])  # y is the measured T
    x3, _, _ = _noisy_batch(cfg, 3)
    assert not np.allclose(x1 - tr['x'][:21], x3 - tr['x'][:21])  # other batch, other noise
    noise = x1[:, 0] - tr['x'][:21, 0]
    assert 0.03 < noise.std() < 0.3  # noise_std 0.1


def test_theta_schedule_and_measurement_shapes():
    cfg = _cfg()
    plant = make_plant(cfg)
    m = plant.start_batch(7)
    assert m.y.shape == (1,) and m.x.shape == (2,) and m.k == 0 and m.t == 0.0
    m = plant.step(30.0)
    assert m.k == 1 and m.t == pytest.approx(plant.dt)
    assert plant.truth(7)['theta'] == 0.05
    with pytest.raises(ValueError):
        plant.step(np.nan)
    with pytest.raises(ValueError):
        plant.truth(6)
