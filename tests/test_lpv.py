import numpy as np
from scipy.integrate import solve_ivp
from scipy.linalg import expm

from mlmpc_core.config import default_config
from mlmpc_core.lpv import simulate, step, zoh
from mlmpc_core.reference import reference_trajectory


def test_zoh_matches_matrix_exponential():
    dt = 0.2
    for theta in (3.0, 0.09, 0.05, 1e-3):
        # augmented system [x, u, d]' with u, d constant: exact discretisation by expm
        M = np.array([[-theta, theta, 1.0], [0, 0, 0], [0, 0, 0]])
        E = expm(M * dt)
        a, b, bd = zoh(theta, dt)
        np.testing.assert_allclose([a, b, bd], E[0], rtol=1e-12, atol=1e-15)


def test_zoh_small_theta_limit_and_vectorised():
    a, b, bd = zoh(np.array([0.0, 1e-12, 1e-6, 2.0]), 0.2)
    assert a.shape == (4,)
    assert a[0] == 1.0 and b[0] == 0.0 and bd[0] == 0.2
    np.testing.assert_allclose(bd[:3], 0.2, rtol=1e-6)
    np.testing.assert_allclose(bd[3], (1 - np.exp(-0.4)) / 2.0, rtol=1e-14)


def test_simulate_matches_fine_integration_time_varying():
    rng = np.random.default_rng(1)
    K, dt = 10, 0.2
    theta = rng.uniform(0.02, 3.0, K)
    d = rng.uniform(-1, 1, K)
    u = rng.uniform(10, 50, K)
    x = simulate(20.0, u, theta, d, dt)
    xr = 20.0
    for k in range(K):
        sol = solve_ivp(lambda t, s: -theta[k] * (s - u[k]) + d[k], (0, dt), [xr],
                        method='DOP853', rtol=1e-13, atol=1e-13)
        xr = sol.y[0, -1]
        assert abs(x[k + 1] - xr) < 1e-9
        assert abs(step(x[k], u[k], theta[k], d[k], dt) - x[k + 1]) < 1e-12


def test_reference_trajectory():
    cfg = default_config()
    r = reference_trajectory(cfg)
    assert r.shape == (401,)
    assert r[0] == 20.0 and r[100] == 30.0 and r[250] == 30.0 and r[300] == 35.0
    assert r[-1] == 25.0 and abs(r[50] - 25.0) < 1e-12 and abs(r[375] - 30.0) < 1e-12
