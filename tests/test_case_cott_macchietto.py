"""The Cott-Macchietto batch reactor, a case study added as a plug-in package
(src/mlmpc_case_cottmacchietto, config/cott_macchietto.yaml, its model card in the package).

Campaign claims, on config/cott_macchietto.yaml (240 samples of 0.5 min, U -25 % from
batch 7): e_i is the summary's error_norm of batch i. The exact-model bound is the
generic NMPC (learner.method nmpc) on this case's own model (same cost and bounds); its
batch 1 is held back by the Delta u bound like every method's, and from batch 2
on it is flat (7.32, 7.33, 7.46, 7.28, 7.21 over batches 2-6, 11.67 in batch 7 after the
fouling, when measured), so its batch 2 is the bound of the plant it runs on, and its
first batch after a fouling that of the fouled plant. About 50 s on 2 cores.
"""
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mlmpc_core.campaign import run_batch, run_offline
from mlmpc_core.case_study import available, get_case
from mlmpc_core.config import ConfigError, load_config
from mlmpc_core.methods import make_controller, make_learner
from mlmpc_core.controllers.nmpc import step_sens

ROOT = Path(__file__).resolve().parent.parent
CONFIG = str(ROOT / 'config' / 'cott_macchietto.yaml')
RUN_CAMPAIGN = str(ROOT / 'scripts' / 'run_campaign.py')
FAST = ['output.figures=false', 'output.trajectories=false']
FIGURES = ('error_norm.png', 'theta_hat.png', 'tracking.png', 'd_hat.png',
           'theta_trajectory.png', 'holdups.png')


def _cm():
    """The package's modules (imported late: a missing plug-in fails the tests, not
    the collection of the whole suite)."""
    from mlmpc_case_cottmacchietto import model, plant, settings
    return model, plant, settings


def run_script(out: Path, *args: str, timeout=240) -> subprocess.CompletedProcess:
    argv = [sys.executable, RUN_CAMPAIGN, '--config', CONFIG, '--out', str(out), *args]
    return subprocess.run(argv, capture_output=True, text=True, timeout=timeout)


def errors(out: Path) -> list[float]:
    doc = json.loads((out / 'summary.json').read_text())
    return [e['error_norm'] for e in doc['batches']]


def exact_bound(*overrides: str, batches: int = 2) -> list[float]:
    cfg = load_config(CONFIG, [*FAST, 'learner.method=nmpc', *overrides])
    case = get_case('cott_macchietto')
    plant = case.make_plant(cfg)
    ctrl, learner = make_controller(cfg), make_learner(cfg)
    ref = case.reference(cfg)
    lpv, out = learner.initial_model(), []
    for b in range(1, batches + 1):
        data, results = run_batch(plant, ctrl, lpv, b, ref)
        assert not any(r.fallback for r in results)
        out.append(data.error_norm())
        lpv = learner.update(data, lpv)
    return out


@pytest.fixture(scope='module')
def offline_m1(tmp_path_factory):
    """The campaign file as a user runs it: 10 batches of Method 1, with its figures."""
    out = tmp_path_factory.mktemp('cm_m1')
    proc = run_script(out, '--offline')
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return out


@pytest.fixture(scope='module')
def generic(tmp_path_factory):
    """The generic estimators on this case: Method 2 over the clean batches, m1_ls (d from
    the case's constitutive relation, theta from the data alone) through the fouling."""
    runs = {}
    for method, batches in (('m2', 6), ('m1_ls', 8)):
        cfg = load_config(CONFIG, [f'learner.method={method}', f'batches={batches}', *FAST])
        runs[method] = run_offline(cfg, tmp_path_factory.mktemp(f'cm_{method}'))
    return runs


@pytest.fixture(scope='module')
def bounds():
    """Exact-model bound of the clean plant (batch 2) and of the fouled one (U x 0.75 from
    batch 3, after a converged batch 2: as batch 7 after batch 6 of the campaign)."""
    e = exact_bound('cott_macchietto.fouling_schedule={1: 1.0, 3: 0.75}', batches=3)
    return {'clean': e[1], 'fouled': e[2]}


def card_rows(n_cells: int) -> dict[str, list[str]]:
    """The model card's table rows of n_cells cells, by each name in the first cell."""
    card = Path(get_case('cott_macchietto').model_card).read_text()
    rows = {}
    for line in card.splitlines():
        cells = [c.strip() for c in line.strip().strip('|').split('|')]
        if line.startswith('|') and len(cells) == n_cells:
            for name in cells[0].split(','):
                rows[name.strip()] = cells
    return rows


def test_the_case_is_registered_and_its_card_lists_every_parameter():
    model = _cm()[0]
    assert 'cott_macchietto' in available()
    rows = card_rows(5)
    statuses = ('checked', 'consistent', 'as reproduced', 'ours')
    for name, (value, unit, _) in model.PARAMETERS.items():
        assert name in rows, f'{name} missing from the model card'
        cells = rows[name]
        assert cells[2] == unit, (name, cells)
        assert any(s in cells[4] for s in statuses), (name, cells)
        listed = [float(v) for v in cells[1].split(',')]
        assert value in listed, (name, value, cells)


def test_the_cards_comparison_with_the_code_reproduction_is_the_models():
    """Every parameter is in the card's comparison table with its value here, and a row
    says 'yes' exactly where the two numbers are equal (only U differs)."""
    model = _cm()[0]
    rows = card_rows(6)
    for name, (value, unit, _) in model.PARAMETERS.items():
        assert name in rows, f'{name} missing from the comparison table'
        _, here, _, there, unit_here, same = rows[name]
        assert (float(here), unit_here) == (value, unit), (name, rows[name])
        assert same == ('yes' if float(there) == value else 'no'), (name, rows[name])
    assert [n for n in model.PARAMETERS if rows[n][5] == 'no'] == ['U']


def test_the_published_jacket_reproduces_the_reproductions_derived_numbers():
    """The read account derives a jacket lag of about 1.43 min (1.69 with water's heat
    capacity) and 15 % less heat per kelvin: only U A, Fj, Vj, rho_j, Cp_j together give it."""
    p = _cm()[0].published()
    UA = p['U'] * p['A_ht']

    def lag_and_gain(cp):
        flow = p['Fj'] * p['rho_j'] * cp
        return p['Vj'] * p['rho_j'] * cp / (flow + UA), UA * flow / (flow + UA)

    lag, gain = lag_and_gain(p['Cp_j'])
    lag_w, gain_w = lag_and_gain(4.184)
    assert round(lag, 2) == 1.43 and round(lag_w, 2) == 1.69
    assert round(1.0 - gain / gain_w, 2) == 0.15


def test_the_energy_balance_is_the_papers_lpv_form_exactly():
    """dT/dt = -theta (T - Tj) + d with theta = UA / MCp, d = Qr / MCp (Eq. 7), and
    theta varies inside a batch as MCp falls."""
    model = _cm()[0]
    p = model.published()
    rng = np.random.default_rng(3)
    for _ in range(20):
        x = np.concatenate([[rng.uniform(20, 110)], rng.uniform(0, 12, 4)])
        tj, UA = rng.uniform(20, 120), rng.uniform(150, 260)
        lhs = model.rhs(0.0, x, tj, UA, p)[0]
        theta, d = model.theta_of(x[1:], UA, p), model.d_of(x[0], x[1:], p)
        assert lhs == pytest.approx(-theta * (x[0] - tj) + d, rel=1e-12, abs=1e-12)
    charge = np.array([12.0, 12.0, 0.0, 0.0])
    end = np.array([4.0, 5.0, 6.0, 1.0])  # 7 kmol A + B -> C, 1 of C -> D
    assert model.theta_of(end, UA, p) > 1.04 * model.theta_of(charge, UA, p)


def test_the_analytic_jacobian_and_the_bounds_sensitivities():
    model = _cm()[0]
    p = model.published()
    UA = p['U'] * p['A_ht']
    exact = get_case('cott_macchietto').exact_model(load_config(CONFIG), 1)  # clean wall
    x, u, eps = np.array([85.0, 8.0, 8.5, 3.0, 0.3]), 50.0, 1e-6
    J = model.jacobian(0.0, x, u, UA, p)
    fd = np.column_stack([(model.rhs(0, x + eps * e, u, UA, p)
                           - model.rhs(0, x - eps * e, u, UA, p)) / (2 * eps)
                          for e in np.eye(5)])
    assert np.allclose(J, fd, rtol=1e-6, atol=1e-9)
    _, Phi, S = step_sens(exact, x, u, 0.5, 1)
    S_fd = (np.array(step_sens(exact, x, u + eps, 0.5, 1)[0])
            - np.array(step_sens(exact, x, u - eps, 0.5, 1)[0])) / (2 * eps)
    assert np.allclose(S, S_fd, rtol=1e-6, atol=1e-9)
    Phi_fd = np.column_stack([(np.array(step_sens(exact, x + eps * e, u, 0.5, 1)[0])
                               - np.array(step_sens(exact, x - eps * e, u, 0.5, 1)[0]))
                              / (2 * eps) for e in np.eye(5)])
    assert np.allclose(Phi, Phi_fd, rtol=1e-6, atol=1e-8)


def test_a_constant_jacket_runs_the_reactor_away():
    """The benchmark's hazard: open loop at Tj = 80 degC the exotherm takes the reactor
    past 130 degC; at 50 degC it stays below the jacket plus 2 K."""
    from scipy.integrate import solve_ivp
    model = _cm()[0]
    p = model.published()
    UA, x0 = p['U'] * p['A_ht'], np.array([20.0, 12.0, 12.0, 0.0, 0.0])
    peak = {}
    for tj in (50.0, 80.0):
        sol = solve_ivp(model.rhs, (0, 120), x0, method='Radau', jac=model.jacobian,
                        args=(tj, UA, p), rtol=1e-9, atol=1e-10)
        peak[tj] = sol.y[0].max()
    assert peak[80.0] > 130.0 and peak[50.0] < 52.0, peak


def test_method1_recovers_the_plants_theta_and_d_from_noise_free_data():
    plant_mod = _cm()[1]
    from mlmpc_case_cottmacchietto.estimators import Method1CottMacchietto
    cfg = load_config(CONFIG, [*FAST, 'cott_macchietto.T_noise_std=0',
                               'cott_macchietto.M_noise_std=0',
                               'cott_macchietto.m1_interval=point'])
    plant = plant_mod.CottMacchiettoPlant(cfg)
    est = get_case('cott_macchietto').estimator(cfg, 'm1')
    assert isinstance(est, Method1CottMacchietto)
    model = est.initial_model()
    data, _ = run_batch(plant, make_controller(cfg), model, 1,
                        get_case('cott_macchietto').reference(cfg))
    truth = plant.truth(1)
    new = est.update(data, model)
    assert new.batch == 2 and new.theta_known
    assert np.allclose(new.theta_hat, truth['arrays']['theta'], rtol=1e-12)
    assert np.allclose(new.d_hat, truth['d'], rtol=1e-9, atol=1e-12)


def test_config_refuses_unknown_parameters_and_methods():
    for override, key in (('cott_macchietto.params={k99: 1.0}', 'cott_macchietto.params.k99'),
                          ('cott_macchietto.fouling_schedule={2: 0.9}', 'fouling_schedule'),
                          ('learner.method=m4', 'learner.method')):
        with pytest.raises(ConfigError, match=key):
            load_config(CONFIG, [override])
    # the generic exact-model bound applies: the case gives its model (exact_model)
    assert load_config(CONFIG, ['learner.method=nmpc']).learner.method == 'nmpc'


def test_method1_learns_in_one_batch_and_reaches_the_bound(offline_m1, bounds):
    """e_2 <= 0.1 e_1, then e falls every batch to batch 6, which ends within 1.5x of the
    exact-model bound; after the fouling (batch 7) the jump is real and batches 8-10 end
    within 1.5x of the fouled plant's bound."""
    e = errors(offline_m1)
    assert len(e) == 10
    assert e[1] <= 0.10 * e[0], e
    assert all(b < a for a, b in zip(e[:6], e[1:6])), e
    assert e[5] <= 1.5 * bounds['clean'], (e, bounds)
    assert e[6] > 1.5 * e[5], e
    assert max(e[7:]) <= 1.5 * bounds['fouled'], (e, bounds)


@pytest.mark.parametrize('method', ['m2', 'm1_ls'])
def test_generic_estimators_fall_batch_to_batch_and_reach_the_bound(generic, bounds, method):
    e = [entry['error_norm'] for entry in generic[method]]
    assert all(b < a for a, b in zip(e[:6], e[1:6])), e
    assert e[5] <= 1.5 * bounds['clean'], (e, bounds)
    if method == 'm1_ls':
        # the fouled wall learnt from T and Tj alone: theta_hat of batch 8 within 5 % of
        # the plant's (at the charge; it rises ~5 % over the batch) and e_8 at the bound
        entry = generic[method][7]
        assert entry['theta_hat']['mean'] == pytest.approx(entry['theta_true'], rel=0.05)
        assert e[7] <= 1.5 * bounds['fouled'], (e, bounds)


def test_the_offline_campaign_writes_its_figures_and_true_error(offline_m1):
    for name in FIGURES:
        assert (offline_m1 / name).stat().st_size > 1000, name
    doc = json.loads((offline_m1 / 'summary.json').read_text())
    for entry in doc['batches']:
        assert math.isfinite(entry['error_norm_true'])
        # noise of 0.1 degC over 241 samples adds ~1.5 in quadrature, never removes
        assert entry['error_norm_true'] < entry['error_norm'] + 0.5


def test_the_campaign_runs_through_the_graph_with_the_offline_numbers(offline_m1, tmp_path):
    proc = run_script(tmp_path, '--set', 'batches=2')
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert errors(tmp_path) == errors(offline_m1)[:2]
    for name in FIGURES:
        assert (tmp_path / name).is_file(), name
