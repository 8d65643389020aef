import numpy as np
import pytest

from mlmpc_core.config import ConfigError, default_config, override
from mlmpc_core.controllers.mpc import MlMpc
from mlmpc_core.data import LpvModel
from mlmpc_core.plants import make_plant

pytest.importorskip('daqp')


def _cfg(solver, **mpc):
    return override(default_config(), {
        'plant.batch_minutes': 20.0, 'reactor.noise_std': 0.0, 'reactor.ca_noise_std': 0.0,
        'mpc.solver': solver, **{f'mpc.{k}': v for k, v in mpc.items()}})


def _objective(qp, z):
    return 0.5 * z @ qp['H'] @ z + qp['g'] @ z


@pytest.mark.parametrize('bounds', [
    # tight delta u bounds and a slow model: the input bounds are active
    {'du_min': -0.2, 'du_max': 0.2},
    # state rows in A (their values change with theta_hat) and a terminal bound
    {'x_max': 29.0, 'terminal_x_min': 19.0},
])
def test_daqp_solves_the_qps_osqp_solves(bounds):
    """Both backends on the QP of every sample of one closed-loop batch (OSQP's loop; the
    DAQP controller is aligned to the same inputs), shrinking horizon included."""
    c_osqp, c_daqp = _cfg('osqp', **bounds), _cfg('daqp', **bounds)
    plant = make_plant(c_osqp)
    osqp_mpc, daqp_mpc = MlMpc(c_osqp), MlMpc(c_daqp)
    K = plant.n_samples
    rng = np.random.default_rng(2)
    model = LpvModel(1, rng.uniform(0.05, 0.15, K), rng.uniform(0.0, 0.3, K))
    osqp_mpc.start_batch(model)
    daqp_mpc.start_batch(model)
    m = plant.start_batch(1)
    n_active = 0
    for k in range(K):
        if k:
            daqp_mpc.align(k, osqp_mpc.u_applied[k - 1])
        qp = osqp_mpc.qp_data(k, m.y[0], osqp_mpc.u_applied[k - 1] if k else
                              c_osqp.mpc.u_init)
        r_osqp = osqp_mpc.compute(k, m.y)
        r_daqp = daqp_mpc.compute(k, m.y)
        assert r_daqp.status == 'solved' and not r_daqp.fallback
        assert r_osqp.status == 'solved'
        z_o, z_d = osqp_mpc.last_plan, daqp_mpc.last_plan
        # the same QP: DAQP's solution satisfies its constraints, and the two agree to
        # OSQP's tolerance (eps 1e-7 on residuals of O(1) data)
        A = osqp_mpc.dense_A(qp['G'])
        Az = A @ z_d
        assert np.all(Az >= qp['lo'] - 1e-6) and np.all(Az <= qp['hi'] + 1e-6)
        np.testing.assert_allclose(z_d, z_o, rtol=0, atol=1e-4)
        f_o, f_d = _objective(qp, z_o), _objective(qp, z_d)
        assert f_d <= f_o + 1e-6 * max(1.0, abs(f_o))
        active = (np.isclose(Az, qp['lo'], atol=1e-7) | np.isclose(Az, qp['hi'], atol=1e-7))
        n_active += int(np.sum(active & (qp['lo'] < qp['hi'])))
        assert abs(r_daqp.u[0] - r_osqp.u[0]) <= 1e-4
        m = plant.step(r_osqp.u)
    assert n_active > 0  # the comparison covered constrained QPs
    assert osqp_mpc.setup_count == daqp_mpc.setup_count == 1


def test_solver_key_is_validated():
    cfg = default_config()
    assert cfg.mpc.solver == 'osqp'  # the design's solver stays the default
    with pytest.raises(ConfigError, match='mpc.solver'):
        override(cfg, {'mpc.solver': 'qpoases'})
