"""RBD campaign: config, the Eq. 26 LPV model in the core QP, Method 1 of the RBD, and
Fig. 23's behaviour: learning, then a jump at each initial-condition change and recovery."""
import json
from pathlib import Path

import numpy as np
import pytest

from mlmpc_core.config import ConfigError, load_config
from mlmpc_core.data import LpvModel
from mlmpc_core.methods import make_learner
from mlmpc_core.cases.rbd.method1 import Method1Rbd, nominal_alpha
from mlmpc_core.controllers.mpc import MlMpc
from mlmpc_core.cases.rbd.plant import initial_conditions

REPO = Path(__file__).resolve().parents[1]
CFG = REPO / 'config' / 'rbd_m1.yaml'
PNG_MAGIC = b'\x89PNG\r\n\x1a\n'


def test_config_rbd_and_reactor_defaults_untouched():
    cfg = load_config(CFG)
    assert cfg.plant.kind == 'rbd' and cfg.batches == 15
    assert sorted(cfg.rbd.ic_schedule) == [11, 14]
    assert initial_conditions(cfg, 10) == {'n_acid0': 20.0, 'n_glycol0': 20.0,
                                           'n_water0': 0.0, 'T0': 373.0}
    assert initial_conditions(cfg, 11)['n_water0'] == 1.0
    assert initial_conditions(cfg, 13)['n_glycol0'] == 22.0
    # each schedule entry starts from the defaults: batch 14 is dry again
    ic14 = initial_conditions(cfg, 14)
    assert ic14 == {'n_acid0': 19.0, 'n_glycol0': 19.0, 'n_water0': 0.0, 'T0': 373.0}
    reactor = load_config(REPO / 'config' / 'reactor_m1.yaml')
    assert reactor.plant.kind == 'reactor' and reactor.plant.dt == 0.2
    for override, key in (('rbd.ic_schedule={3: {T_zero: 380}}', 'ic_schedule'),
                          ('plant.kind=column', 'plant.kind'),
                          ('learner.method=m2', 'learner.method')):
        with pytest.raises(ConfigError, match=key):
            load_config(CFG, [override])


def test_input_gain_form_equals_reactor_form():
    """b_hat = theta_hat turns Eq. 26's form into the reactor's -theta (x - u) + d."""
    cfg = load_config(None, ['plant.batch_minutes=12.0'])
    K = 60
    th = 0.09 * (1 + 0.3 * np.sin(np.arange(K) / 7.0))
    d = 0.5 * np.cos(np.arange(K) / 5.0)
    a, b = MlMpc(cfg), MlMpc(cfg)
    a.start_batch(LpvModel(batch=1, theta_hat=th, d_hat=d))
    b.start_batch(LpvModel(batch=1, theta_hat=th, d_hat=d, b_hat=th))
    qa, qb = a.qp_data(5, 22.0, 25.0), b.qp_data(5, 22.0, 25.0)
    assert np.allclose(qa['G'], qb['G'], rtol=1e-12, atol=1e-14)
    assert np.allclose(qa['f'], qb['f'], rtol=1e-12)
    ra, rb = a.compute(0, [20.0]), b.compute(0, [20.0])
    assert abs(ra.u[0] - rb.u[0]) < 1e-6


@pytest.fixture(scope='module')
def one_batch(shared):
    """A noise-free open-loop batch on the optimal Q profile (also test_rbd_physics')."""
    run = shared.rbd_open_loop_batch()
    return load_config(CFG, ['rbd.noise_std=0.0']), run['plant'], run['ms']


def test_method1_rbd_recovers_plant_terms(one_batch):
    """Noise-free measurements: d_hat, theta_hat, alpha_hat equal the interval means of the
    plant's own terms of Eq. 26 (the estimator sees only Measurement.x)."""
    cfg, plant, ms = one_batch
    from mlmpc_core.campaign import batch_data
    from mlmpc_core.reference import reference_trajectory
    data = batch_data(1, plant.dt, ms, [np.array([0.0])] * plant.n_samples,
                      reference_trajectory(cfg))
    est = make_learner(cfg)
    assert isinstance(est, Method1Rbd)
    m1 = est.initial_model()
    assert np.allclose(m1.b_hat, nominal_alpha(cfg)) and np.allclose(m1.theta_hat, 0.05)
    m2 = est.update(data, m1)
    truth = plant.truth(1)
    # plant terms at the sample starts; the estimator's interval means vs the truth's
    K = plant.n_samples
    lt = plant.col.lpv_terms(plant._Y[:K + 1].T)
    mid = {k: 30.0 * (lt[k][:-1] + lt[k][1:]) for k in ('theta', 'alpha', 'd')}
    assert np.allclose(m2.b_hat, mid['alpha'], rtol=1e-9)
    assert np.allclose(m2.theta_hat, mid['theta'], rtol=1e-6, atol=1e-12)
    assert np.allclose(m2.d_hat, mid['d'], rtol=1e-6, atol=1e-6)
    assert np.allclose(truth['d'], 60.0 * lt['d'][:-1])
    assert m2.batch == 2 and m2.theta_hat.shape == (K,)


# config/rbd_m1.yaml's charge changes (batches 11 and 14, Fig. 23) moved to batches 6 and
# 9 of a 10-batch campaign: Method 1 has converged by batch 5 (error_norm 2.18, against
# 2.0-2.25 over batches 6-10 of the 15-batch campaign), so the same learning, jumps and
# recoveries are checked with 5 fewer batches of the column (its costliest plant).
SCHEDULE = ['batches=10', 'output.tracking_batches=[1, 2, 3, 5, 6, 7, 9, 10]',
            'rbd.ic_schedule={6: {n_acid0: 22.0, n_glycol0: 22.0, n_water0: 1.0}, '
            '9: {n_acid0: 19.0, n_glycol0: 19.0}}']
FIRST, SECOND = 6, 9  # the batches of the charge changes


@pytest.fixture(scope='module')
def campaign10(shared):
    """That campaign as an offline run of it writes it: (its folder, its entries)."""
    return shared.campaign(CFG, *SCHEDULE)


def test_campaign_outputs(campaign10):
    out, entries = campaign10
    assert [e['batch'] for e in entries] == list(range(1, 11))
    doc = json.loads((out / 'summary.json').read_text())
    assert doc['config']['plant']['kind'] == 'rbd'
    assert 'b_hat' in doc['batches'][1]
    cfg = load_config(CFG)
    with np.load(out / 'trajectories' / 'batch_002.npz') as z:
        assert z['y'].shape == (171, 1) and z['u'].shape == (170, 1) and z['x'].shape[1] == 17
        for key in ('b_hat', 'true_alpha', 'true_theta_traj', 'true_water', 'd'):
            assert z[key].shape[0] >= 170, key
        assert np.all(z['u'] >= cfg.mpc.u_min - 1e-9)
        assert np.all(z['u'] <= cfg.mpc.u_max + 1e-9)
    for name in ('error_norm.png', 'rbd_tracking.png', 'rbd_inputs.png', 'rbd_water.png',
                 'rbd_model.png'):
        assert (out / name).read_bytes()[:8] == PNG_MAGIC, name


def test_campaign_criteria(campaign10):
    entries = campaign10[1]
    e = {x['batch']: x['error_norm'] for x in entries}
    assert len(e) == 10
    assert e[1] > e[2] > e[3]  # falls over batches 1-3
    # jumps at the initial-condition changes
    assert e[FIRST] > 1.2 * e[FIRST - 1]
    assert e[SECOND] > 1.2 * e[SECOND - 1]
    # back within 20 % of the pre-change level within 2 batches
    assert min(e[FIRST + 1], e[FIRST + 2]) <= 1.2 * e[FIRST - 1]
    assert e[SECOND + 1] <= 1.2 * e[SECOND - 1]
    assert all(x['fallback_count'] == 0 for x in entries)
