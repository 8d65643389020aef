"""radau_zoh against scipy's solve_ivp Radau: the same state to the bit, the same failures."""
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from mlmpc_core.cases.reactor.plant import reactor_jacobian, reactor_rhs, reactor_stages
from mlmpc_core.config import load_config
from mlmpc_core.lapack_radau import RadauFailed, radau_zoh
from mlmpc_core.plants.zoh import zoh_step


def _scipy(rhs, jac, x0, dt, args, rtol, atol):
    return solve_ivp(rhs, (0.0, dt), x0, method='Radau', jac=jac, args=args, rtol=rtol,
                     atol=atol).y[:, -1]


def test_reactor_samples_equal_solve_ivp_bit_for_bit():
    cfg = load_config()
    p = cfg.reactor
    rng = np.random.default_rng(3)
    x = np.array([p.T0, p.CA0])
    for k in range(60):  # inputs over the whole range, steps from cold to hot
        u = float(rng.uniform(cfg.mpc.u_min, cfg.mpc.u_max))
        args = (u, 0.09, p)
        ref = _scipy(reactor_rhs, reactor_jacobian, x, 0.2, args, p.rtol, p.atol)
        generic = zoh_step(reactor_rhs, reactor_jacobian, x, 0.2, args, method='Radau',
                           rtol=p.rtol, atol=p.atol, where=f'sample {k}')
        staged = zoh_step(reactor_rhs, reactor_jacobian, x, 0.2, args, method='Radau',
                          rtol=p.rtol, atol=p.atol, where=f'sample {k}',
                          stages=reactor_stages(*args))
        assert np.array_equal(generic, ref) and np.array_equal(staged, ref), k
        x = ref


def test_stiff_system_with_rejected_steps_equals_solve_ivp():
    """Robertson's problem: Jacobian updates and Newton iterations that fail (a halved
    step) happen, and each is taken as scipy takes it."""
    def rhs(t, y):
        return [-0.04 * y[0] + 1e4 * y[1] * y[2],
                0.04 * y[0] - 1e4 * y[1] * y[2] - 3e7 * y[1] ** 2, 3e7 * y[1] ** 2]

    def jac(t, y):
        return [[-0.04, 1e4 * y[2], 1e4 * y[1]],
                [0.04, -1e4 * y[2] - 6e7 * y[1], -1e4 * y[1]],
                [0.0, 6e7 * y[1], 0.0]]
    y0 = np.array([1.0, 0.0, 0.0])
    for dt, rtol in ((40.0, 1e-3), (400.0, 1e-6), (1e5, 1e-4)):
        ref = solve_ivp(rhs, (0.0, dt), y0, method='Radau', jac=jac, rtol=rtol,
                        atol=1e-8).y[:, -1]
        got = radau_zoh(lambda t, y: np.asarray(rhs(t, y), dtype=float), jac, y0, dt, rtol,
                        1e-8)
        assert np.array_equal(got, ref), dt


def test_a_collapsing_step_is_a_runtime_error_naming_the_sample():
    def rhs(t, y, u):
        return np.array([1.0 / (1.0 - t) ** 3])  # blows up before t = 1

    def jac(t, y, u):
        return np.zeros((1, 1))
    assert not solve_ivp(rhs, (0.0, 2.0), [0.0], method='Radau', jac=jac, args=(0.0,)).success
    with pytest.raises(RadauFailed):
        radau_zoh(lambda t, y: rhs(t, y, 0.0), lambda t, y: jac(t, y, 0.0), [0.0], 2.0,
                  1e-3, 1e-6)
    with pytest.raises(RuntimeError, match='batch 2 sample 5'):
        zoh_step(rhs, jac, [0.0], 2.0, (0.0,), method='Radau', rtol=1e-3, atol=1e-6,
                 where='batch 2 sample 5')
