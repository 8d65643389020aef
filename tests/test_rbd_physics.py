"""Physics of the RBD plant: stoichiometry, thermodynamics, balances, extents, one whole
batch. (Its speed is measured by mlmpc-benchmark-rbd, not here.)"""
import numpy as np
import pytest

from mlmpc_core.config import load_config
from mlmpc_core.cases.rbd import extents
from mlmpc_core.cases.rbd.column import I_ND, I_NR, I_NT, I_TR, I_XM, I_XR, N_TRAYS, NV, RbdColumn
from mlmpc_core.cases.rbd.kinetics import INVARIANTS, STOICH, Kinetics
from mlmpc_core.cases.rbd.plant import IX
from mlmpc_core.cases.rbd.reference import load_reference
from mlmpc_core.cases.rbd.thermo import Thermo, load

from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
CFG = REPO / 'config' / 'rbd_m1.yaml'
W, G = 7, 3  # species indices of water and glycol


def cfg(*over):
    return load_config(CFG, list(over))


@pytest.fixture(scope='module')
def batch(shared):
    """One open-loop batch on the optimal Q and reflux profiles (Fig. 19-20), noise-free."""
    run = shared.rbd_open_loop_batch()
    plant = run['plant']
    return {'plant': plant, 'Y': plant._Y.copy(), 'x': np.array([m.x for m in run['ms']]),
            'Q': run['Q']}


def test_stoichiometry_rank_and_invariants():
    assert STOICH.shape == (9, 8)
    assert np.linalg.matrix_rank(STOICH) == 5
    assert np.allclose(INVARIANTS @ STOICH.T, 0.0)
    assert np.linalg.matrix_rank(INVARIANTS) == 3
    # 3 esterifications make water, the others do not
    assert list(STOICH[:, W]) == [1, 1, 1, 0, 0, 0, 0, 0, 0]
    # saturations consume half a glycol
    assert np.allclose(STOICH[5:, G], -0.5)


def test_pure_component_boiling_points_and_nrtl_limits():
    th = Thermo()
    for j, tb, tol in ((W, 373.15, 0.2), (G, 460.5, 1.5)):
        x = np.zeros(8)
        x[j] = 1.0
        T, y = th.bubble_point(x, 400.0)
        assert abs(T - tb) < tol
        assert abs(th.ln_gamma(x, T)[j]) < 1e-12  # gamma -> 1 for the pure liquid
    # latent heat of water from Clausius-Clapeyron on its correlation: 40.66 kJ/mol at nbp
    assert abs(th.latent_heat(np.array(373.15))[W] - 40660.0) < 0.03 * 40660.0


def test_nrtl_reproduces_unifac():
    from thermo import unifac  # pinned in requirements: the check must run
    th = Thermo()
    doc = load()
    x = np.zeros(8)
    x[W], x[G] = 0.3, 0.7
    ge = unifac.UNIFAC.from_subgroups(T=420.0, xs=[0.3, 0.7], chemgroups=[{16: 1},
                                      {1: 1, 2: 1, 3: 1, 14: 2}], version=0)
    assert np.allclose(np.exp(th.ln_gamma(x, 420.0)[[W, G]]), ge.gammas(), rtol=0.05)
    assert [doc['species'][i] for i in doc['volatile']] == ['RCOOH1D', 'RCOOH2D', 'ROH', 'H2O']


def test_batch_is_about_20000_s_and_water_distils(batch):
    Y = batch['Y']
    T = Y[:, I_TR]
    assert T[0] == pytest.approx(373.0)
    water = Y[:, I_NR][:, W]
    kmax = int(np.argmax(water))
    # water builds up, then distils: the reactor's water holdup falls over the batch
    assert water[kmax] > 1.0 and water[-1] < 0.25 * water[kmax]
    assert np.all(np.diff(water[kmax + 5:]) < 1e-6)
    acid = Y[-1, I_NR][:3].sum()
    assert acid < 0.15 * 20.0  # > 85 % of the acid ends esterified in 20,400 s
    drum_water = Y[:, I_ND][:, 3]
    assert drum_water[-1] > 10.0


def test_reaction_invariants_conserved(batch):
    """Column-wide species totals (reactor + trays + drum): a^T n constant."""
    Y = batch['Y']
    vol = load()['volatile']
    tot = Y[:, I_NR].copy()
    tot[:, vol] += Y[:, I_NT].reshape(-1, N_TRAYS, NV).sum(axis=1) + Y[:, I_ND]
    inv = tot @ INVARIANTS.T
    rel = np.abs(inv - inv[0]) / np.maximum(np.abs(inv[0]), 1.0)
    assert rel.max() < 1e-8


def test_extents_reconstruct_mole_numbers(batch):
    Y = batch['Y']
    n0 = Y[0, I_NR]
    n = extents.reconstruct(n0, Y[:, I_XR], Y[:, I_XM])
    scale = np.abs(Y[:, I_NR]).max()
    assert np.abs(n - Y[:, I_NR]).max() < 1e-8 * scale
    xr = extents.reaction_extents(Y[:, I_NR], n0, Y[:, I_XM])
    assert np.abs(xr - Y[:, I_XR]).max() < 1e-8 * scale
    # reaction invariants of the reactor move only with the exchanged flows
    m = extents.matrices()
    lhs = extents.invariants(Y[:, I_NR]) - extents.invariants(n0)
    assert np.abs(lhs - Y[:, I_XM] @ (INVARIANTS @ m['W']).T).max() < 1e-8 * scale


def test_temperature_follows_bubble_point_while_water_leaves(batch):
    plant = batch['plant']
    col = plant.col
    Y = batch['Y']
    a = col.algebraic(Y.T)
    boiling = a['V'] > 1e-4
    assert boiling.sum() > 50
    assert np.max(np.abs(a['TR'][boiling] - a['TbR'][boiling])) < 0.05
    # below boiling no vapour, T below its bubble point
    assert np.all(a['TR'][~boiling] <= a['TbR'][~boiling] + 0.05)


def _state_below_boiling():
    c = cfg()
    col = RbdColumn(c.rbd)
    Y = col.initial_state(20.0, 20.0, 400.0, 0.1, 1e-4)
    return col, Y


def test_more_heat_raises_temperature_below_boiling():
    col, Y = _state_below_boiling()
    col.L_set = 0.0
    col.Q = 50.0
    d50 = col.rhs(0.0, Y)[I_TR]
    col.Q = 150.0
    d150 = col.rhs(0.0, Y)[I_TR]
    assert col.algebraic(Y)['V'][0] < 1e-12
    assert d150 > d50 > 0
    # the slope is 1/C: 100 kW more over C = sum n cp + C_vessel
    C = 20 * 200.0 + 20 * 190.0 + 2000.0
    assert d150 - d50 == pytest.approx(100.0 / C, rel=1e-9)


def test_reflux_rich_in_water_lowers_boiling_point(batch):
    """From a boiling state mid-batch with water in the drum: 20 min with reflux of that
    water against 20 min without; the reactor (at its bubble point) ends colder."""
    plant = batch['plant']
    col = plant.col
    Y = batch['Y']
    k = 90
    Y0 = Y[k].copy()
    assert col.algebraic(Y0)['V'][0] > 1e-4 and Y0[I_ND][3] > 2.0
    from scipy.integrate import solve_ivp
    ends = {}
    for L in (0.0, 0.004):
        col.Q, col.L_set = float(batch['Q'][k]), L
        sol = solve_ivp(col.rhs, (0, 1200.0), Y0, method='BDF', vectorized=True, rtol=1e-7,
                        atol=1e-9)
        ends[L] = sol.y[:, -1]
    assert ends[0.004][I_NR][W] > ends[0.0][I_NR][W]
    assert ends[0.004][I_TR] < ends[0.0][I_TR] - 1.0


def _with_bottom_tray(col, Y, composition, holdup):
    Y = Y.copy()
    nT = Y[I_NT].reshape(N_TRAYS, NV)
    nT[-1] = holdup * np.asarray(composition, float) / np.sum(composition)
    Y[I_NT] = nT.reshape(-1)
    return Y


def test_reflux_cools_when_tray_colder_and_heats_when_warmer():
    col, Y = _state_below_boiling()  # reactor at 400 K, below its bubble point
    col.Q, col.L_set = 0.0, 0.0
    dry = col.rhs(0.0, Y)[I_TR]
    vol_idx = list(load()['volatile'])
    water_tray = np.zeros(NV)
    water_tray[vol_idx.index(W)] = 1.0  # bubble point 373 K < 400 K
    glycol_tray = np.zeros(NV)
    glycol_tray[vol_idx.index(G)] = 1.0  # bubble point 460 K > 400 K
    cold = _with_bottom_tray(col, Y, water_tray, 0.5)
    warm = _with_bottom_tray(col, Y, glycol_tray, 0.5)
    a_cold, a_warm = col.algebraic(cold), col.algebraic(warm)
    assert a_cold['L_out'][0, -1] > 0 and a_warm['L_out'][0, -1] > 0
    assert a_cold['TT'][0, -1] < 400.0 < a_warm['TT'][0, -1]
    assert col.rhs(0.0, cold)[I_TR] < dry < col.rhs(0.0, warm)[I_TR]


def test_measurement_layout(batch):
    x = batch['x']
    Y = batch['Y']
    assert x.shape == (batch['plant'].n_samples + 1, len(IX))
    assert np.allclose(x[:, IX['n_H2O']], Y[:, I_NR][:, W])
    assert np.allclose(x[:, IX['T']], Y[:, I_TR])  # noise_std = 0 here


def test_kinetics_arrhenius():
    kin = Kinetics()
    k1, k2 = kin.k(np.array([400.0, 450.0]))
    assert np.all(k2 > k1)
    assert np.allclose(kin.k(np.array(kin.T_ref)), kin.k_ref)


def test_the_whole_batch_is_computed_finite_and_physical(batch):
    """All 170 samples (20,400 s) are integrated: every state finite, every holdup of
    reactor, trays and drum non-negative, T from the charge's 373 K to below 500 K, and
    within 3 K of the stored optimal trajectory (data/rbd_reference.npz; 2.0 K measured:
    Q here is interpolated at the sample midpoints, so at the 4 samples that straddle an
    interval edge it is the mean of two intervals' Q)."""
    plant, Y, x = batch['plant'], batch['Y'], batch['x']
    assert plant.n_samples == 170 and plant.n_samples * plant.dt_s == 20400.0
    assert Y.shape == (171, 38) and x.shape[0] == 171
    assert np.isfinite(Y).all() and np.isfinite(x).all()
    holdups = np.concatenate([Y[:, I_NR], Y[:, I_NT], Y[:, I_ND]], axis=1)
    assert holdups.min() > -1e-9, holdups.min()
    T = Y[:, I_TR]
    assert T.min() == pytest.approx(373.0) and T.max() < 500.0
    assert np.abs(T - load_reference()['T']).max() < 3.0
