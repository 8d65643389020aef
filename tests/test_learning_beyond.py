"""Warm start from another unit's folder, and theta_hat adapted within the batch
(docs/LEARNING.md). The heavy sweeps (seeds 0-4, every method, the reproduction claims
with the adaptation on) are the studies of studies/learning/ (mlmpc-compare-learning);
the tests check each target on the fewest campaigns that show it.
"""
import json
import math
from pathlib import Path

import numpy as np
import pytest

from mlmpc_core.adaptation import ThetaFilter
from mlmpc_core.campaign import run_batch, run_offline
from mlmpc_core.config import ConfigError, load_config
from mlmpc_core.methods import make_controller, make_learner
from mlmpc_core.lpv import simulate
from mlmpc_core.plants import make_plant
from mlmpc_core.reference import reference_trajectory
from mlmpc_core.warm_start import WarmStartError, load_offline

FAST = ['output.figures=false']
NF = ['reactor.noise_std=0', 'reactor.ca_noise_std=0']
ON = ['mpc.online_adaptation=true']


def errors(cfg_sets, out, *extra):
    cfg = load_config(None, [*FAST, *cfg_sets, *extra])
    return [e['error_norm'] for e in run_offline(cfg, out)]


# --- config --------------------------------------------------------------------------------

def test_defaults_are_off_and_bad_values_are_refused_by_name():
    cfg = load_config(None, [])
    assert cfg.learner.warm_start is None and cfg.mpc.online_adaptation is False
    for override, name in (('mpc.online_adaptation=1', 'mpc.online_adaptation'),
                           ('mpc.adaptation.window=2.5', 'mpc.adaptation.window'),
                           ('mpc.adaptation.meas_std=0', 'mpc.adaptation.meas_std'),
                           ('mpc.adaptation.gain=1', 'mpc.adaptation.gain'),
                           ('learner.warm_start=3', 'learner.warm_start'),
                           ('learner.warm_start={dir: x, batch: 0}', 'learner.warm_start')):
        with pytest.raises(ConfigError, match=name.replace('.', r'\.')):
            load_config(None, [override])
    for method in ('ilc', 'nmpc'):
        with pytest.raises(ConfigError, match='online_adaptation.*' + method):
            load_config(None, [f'learner.method={method}', *ON])
    assert load_config(None, ['learner.warm_start={dir: /a, batch: 3}']).learner.warm_start \
        == {'dir': '/a', 'batch': 3}


# --- the filter on its own --------------------------------------------------------------------

def _zoh_data(theta, theta_hat, K=150, dt=0.2, noise=0.0, seed=0, persist=None):
    cfg = load_config(None, [f'plant.batch_minutes={K * dt}', *ON, *(
        [f'mpc.adaptation.persist={persist}'] if persist else [])])
    u = 25.0 + 8.0 * np.sin(np.arange(K) / 9.0)
    d = np.full(K, 0.05)
    y = simulate(20.0, u, theta, d, dt) + noise * np.random.default_rng(seed).standard_normal(K + 1)
    f = ThetaFilter(cfg)
    f.reset(np.full(K, theta_hat), d, None)
    corrections = []
    for k in range(K + 1):
        f.step(k, y[k], u[k - 1] if k else 20.0)
        corrections.append(f.correction())
    return f, corrections


def test_filter_finds_a_theta_step_and_leaves_a_right_model_alone():
    f, c = _zoh_data(0.05, 0.09)
    assert abs(f.delta + 0.04) < 1e-3 and abs(c[-1] + 0.04) < 1e-3
    assert all(v == 0.0 for v in c[:25])  # no correction before a window of data
    f, c = _zoh_data(0.09, 0.09, noise=0.1)
    assert all(v == 0.0 for v in c)  # within the noise: the model is kept
    f, c = _zoh_data(0.01, 0.09)  # 89 % lower: beyond max_rel, held at the bound
    assert f.saturated and c[-1] == 0.0
    assert np.all(f.trajectory(-1.0) >= 0.0)  # never outside [theta_min, theta_max]


def test_a_correction_is_applied_only_once_shown_for_persist_samples_in_a_row():
    f, c = _zoh_data(0.05, 0.09)
    persist = f.opts.persist
    assert persist > 1
    first = next(k for k, v in enumerate(c) if v != 0.0)
    at_once = _zoh_data(0.05, 0.09, persist=1)[1]
    assert first == next(k for k, v in enumerate(at_once) if v != 0.0) + persist - 1
    # a crossing of the threshold shorter than persist never reaches the QP
    K = 2 * persist + 1
    u = np.full(K, 30.0)
    y = simulate(20.0, u, 0.05, np.zeros(K), 0.2)  # model 0.09: delta moves at once
    f.reset(np.full(K, 0.09), np.zeros(K), None)
    script = iter([True] * (persist - 1) + [False] + [True] * persist)
    f._shown = lambda: next(script)  # what the checks say, sample by sample
    applied = []
    for k in range(K):
        f.step(k, y[k], u[k - 1] if k else 20.0)
        applied.append(f.correction() != 0.0)
    assert applied == [False] * (K - 1) + [True]


def test_filter_restarts_its_state_after_a_gap_or_a_bad_measurement():
    cfg = load_config(None, ['plant.batch_minutes=8.0', *ON])
    f = ThetaFilter(cfg)
    f.reset(np.full(40, 0.09), np.zeros(40), None)
    for k, y in enumerate([20.0, 20.1, 20.3, float('nan'), 20.9]):
        f.step(k, y, 25.0)
    assert f.x == 20.9 and f.updates == 2  # the NaN cut the chain; 20.9 restarts it
    f.step(7, 21.5, 25.0)  # sample 5, 6 never seen: restart, no update across the gap
    assert f.updates == 2 and f.k == 7


# --- off is today's controller -------------------------------------------------------------

def test_off_has_no_filter_and_on_without_a_correction_gives_the_same_inputs():
    """Off: no filter object, compute() runs today's lines. On, in a batch where no
    correction passes the checks, every input is bit-identical to off."""
    off_cfg = load_config(None, [*FAST, *NF])
    on_cfg = load_config(None, [*FAST, *NF, *ON])
    assert make_controller(off_cfg)._adapt is None
    plant, learner = make_plant(off_cfg), make_learner(off_cfg)
    ref = reference_trajectory(off_cfg)
    off = make_controller(off_cfg)
    data, _ = run_batch(plant, off, learner.initial_model(), 1, ref)
    model = learner.update(data, learner.initial_model())
    on = make_controller(on_cfg)
    on.set_memory(off.u_prev_batch)
    d_off, _ = run_batch(make_plant(off_cfg), off, model, 2, ref)
    d_on, _ = run_batch(make_plant(on_cfg), on, model, 2, ref)
    assert on.adapt_count == 0 and on._adapt.updates == 399  # every sample after the first
    assert np.array_equal(d_on.u, d_off.u)


# --- warm start ----------------------------------------------------------------------------

B_UNIT = ['seed=5', 'reactor.theta_schedule={1: 0.07}']


@pytest.fixture(scope='module')
def warm_runs(tmp_path_factory):
    """Unit A (2 batches, default plant) per method and noise; unit B (theta 0.07, seed 5)
    batch 1 cold (the same for both methods: the initial model) and warm from A."""
    out, res = tmp_path_factory.mktemp('warm'), {}
    for noise, extra in (('noisy', []), ('nf', NF)):
        res['cold', noise] = errors([*B_UNIT, 'batches=1', *extra], out / f'cold_{noise}')[0]
        for m in ('m1_ls', 'm2'):
            src = out / f'A_{m}_{noise}'
            errors([f'learner.method={m}', 'batches=2', *extra], src)
            res[m, noise] = errors([f'learner.method={m}', *B_UNIT, 'batches=1', *extra,
                                    f'learner.warm_start={src}'], out / f'B_{m}_{noise}')[0]
            res['dir', m, noise] = out / f'B_{m}_{noise}'
    return res


@pytest.mark.parametrize('noise', ['noisy', 'nf'])
@pytest.mark.parametrize('method', ['m1_ls', 'm2'])
def test_warm_started_batch_1_is_at_most_10_percent_of_cold(warm_runs, method, noise):
    assert warm_runs[method, noise] <= 0.10 * warm_runs['cold', noise], warm_runs


def test_summary_records_where_batch_1_came_from(warm_runs, tmp_path):
    doc = json.loads((warm_runs['dir', 'm1_ls', 'nf'] / 'summary.json').read_text())
    ws = doc['batches'][0]['warm_start']
    assert ws['batch'] == 2 and ws['method'] == 'm1_ls'
    assert ws['read'] == 'trajectories/batch_002.npz' and Path(ws['dir']).name == 'A_m1_ls_nf'
    # the memory is the source's last applied input, the model its estimate after it
    src = Path(ws['dir'])
    with np.load(src / 'trajectories' / 'batch_002.npz') as tr:
        cfg = load_config(None, ['learner.method=m1_ls', *NF, f'learner.warm_start={src}'])
        w = load_offline(cfg)
        assert np.array_equal(w.u_prev, tr['u'][:, 0]) and w.model.batch == 1
    # a pinned batch, and a second run gives the same start
    pinned = load_offline(load_config(None, ['learner.method=m1_ls', *NF,
                                             f'learner.warm_start={{dir: {src}, batch: 1}}']))
    assert pinned.source['batch'] == 1
    assert np.array_equal(load_offline(cfg).model.d_hat, w.model.d_hat)


def _fake_source(folder: Path, *sets) -> Path:
    """A folder with only a summary whose config says `sets` (enough to be refused)."""
    folder.mkdir()
    cfg = load_config(None, list(sets))
    (folder / 'summary.json').write_text(json.dumps({'config': cfg.to_dict(), 'batches': []},
                                                    default=str))
    return folder


def test_a_source_that_does_not_fit_is_refused_with_the_reason(warm_runs, tmp_path):
    def refusal(src, *sets):
        with pytest.raises(WarmStartError) as info:
            load_offline(load_config(None, ['learner.method=m1_ls', *sets,
                                            f'learner.warm_start={src}']))
        return str(info.value)
    src = Path(json.loads((warm_runs['dir', 'm1_ls', 'nf'] / 'summary.json').read_text())[
        'batches'][0]['warm_start']['dir'])
    assert 'samples per batch' in refusal(src, 'plant.batch_minutes=40.0')
    assert 'samples every' in refusal(src, 'plant.dt=0.4', 'plant.batch_minutes=160.0')
    assert 'outside the bounds [0, 0.08]' in refusal(src, 'learner.theta_max=0.08',
                                                      'learner.theta_hat0=0.05')
    assert 'u_prev outside the input bounds' in refusal(src, 'mpc.u_max=30.0')
    assert 'batch 5 is not finished' in refusal(f'{{dir: {src}, batch: 5}}')
    assert 'another case study' in refusal(
        _fake_source(tmp_path / 'rbd', 'plant.kind=rbd', 'learner.method=m1'))
    assert 'no finished batch' in refusal(_fake_source(tmp_path / 'empty'))
    assert 'not a folder' in refusal(tmp_path / 'missing')
    assert 'holds no campaign' in refusal(tmp_path)


# --- adaptation within the batch ---------------------------------------------------------------

STEP3 = ['batches=3', 'reactor.theta_schedule={1: 0.09, 3: 0.05}']


@pytest.fixture(scope='module')
def step_runs(tmp_path_factory):
    """theta 0.09 -> 0.05 before batch 3 (the learner has converged by batch 2): m1_ls
    with and without the adaptation, and the exact-model bound, noisy and noise-free."""
    out, res = tmp_path_factory.mktemp('step'), {}
    for noise, extra in (('noisy', []), ('nf', NF)):
        for tag, sets in (('off', ['learner.method=m1_ls']),
                          ('on', ['learner.method=m1_ls', *ON]),
                          ('bound', ['learner.method=nmpc'])):
            res[tag, noise] = errors([*STEP3, *sets, *extra], out / f'{tag}_{noise}')
    return res


@pytest.mark.parametrize('noise', ['noisy', 'nf'])
def test_first_batch_after_the_step_within_2x_of_the_exact_model_bound(step_runs, noise):
    on, off, bound = (step_runs[t, noise][2] for t in ('on', 'off', 'bound'))
    assert on <= 2.0 * bound, (on, bound)
    assert off > 3.0 * bound, (off, bound)  # between batches alone it costs the batch


@pytest.fixture(scope='module')
def default_runs(tmp_path_factory):
    out = tmp_path_factory.mktemp('default')
    return {tag: errors(['learner.method=m1_ls', *sets], out / tag)
            for tag, sets in (('off', []), ('on', ON))}


def test_converged_batches_no_worse_than_today(default_runs):
    off, on = default_runs['off'], default_runs['on']
    for b in (6, 10):
        assert on[b - 1] <= 1.05 * off[b - 1], (b, off, on)
    assert on[6] < 0.5 * off[6]  # and batch 7, after the fouling, is caught


# m2 seed 4: in batch 4 a noise excursion crosses the threshold for 3 samples at the
# window's end, shorter than persist
@pytest.mark.parametrize('method, seed', [('m1_ls', 0), ('m2', 4)])
def test_noise_0_3_stays_stable_and_no_batch_ends_worse(tmp_path, method, seed):
    """0.3 degC, three times the sensor noise the filter is told: it measures the noise
    itself, no false correction reaches batches 1-6, batch 7 is caught. (Batches after
    the step run on another history, so studies/learning/noise03.yaml reports them
    separately.)"""
    base = [*FAST, f'learner.method={method}', f'seed={seed}', 'batches=7',
            'reactor.noise_std=0.3']
    runs = {tag: run_offline(load_config(None, [*base, *sets]), tmp_path / tag)
            for tag, sets in (('off', []), ('on', ON))}
    off = [e['error_norm'] for e in runs['off']]
    on = [e['error_norm'] for e in runs['on']]
    assert all(math.isfinite(v) for v in on)
    assert sum(e['fallback_count'] for e in runs['on']) == 0
    assert [e['controller']['adaptation']['applied'] for e in runs['on']][:6] == [0] * 6
    assert all(c <= a for a, c in zip(off, on)), (off, on)
    assert on[6] < 0.6 * off[6]


# --- through the graph ------------------------------------------------------------------------

ROOT = Path(__file__).resolve().parent.parent
SHORT = ['plant.batch_minutes=8.0', 'output.figures=false', 'learner.method=m1_ls']


def graph_campaign(out: Path, *sets: str):
    """scripts/run_campaign.py through the ROS graph (lockstep), short batches."""
    import subprocess
    import sys
    argv = [sys.executable, str(ROOT / 'scripts' / 'run_campaign.py'), '--out', str(out)]
    for s in (*SHORT, *sets):
        argv += ['--set', s]
    proc = subprocess.run(argv, capture_output=True, text=True, timeout=240)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return json.loads((out / 'summary.json').read_text())['batches']


def test_warm_started_campaign_through_the_graph_matches_offline(tmp_path):
    """Unit A through the graph (1 batch); unit B through the graph warm-started from A's
    batch log, and offline from A's trajectories: the same numbers."""
    graph_campaign(tmp_path / 'A', 'batches=1')
    ros = graph_campaign(tmp_path / 'B', 'batches=2', *B_UNIT,
                         f'learner.warm_start={tmp_path / "A"}')
    offline = run_offline(load_config(tmp_path / 'B' / 'config.yaml'), tmp_path / 'offline')
    assert ros[0]['warm_start']['read'] == 'batch_001.mcap'
    assert offline[0]['warm_start']['read'] == 'trajectories/batch_001.npz'
    for key in ('dir', 'batch', 'method', 'model_theta_hat_mean', 'u_prev_mean'):
        assert ros[0]['warm_start'][key] == offline[0]['warm_start'][key], key
    assert 'campaign_id' in ros[0]['warm_start']
    for a, b in zip(offline, ros):
        assert math.isclose(a['error_norm'], b['error_norm'], rel_tol=1e-9), (a, b)


def test_within_batch_adaptation_through_the_graph_matches_offline(tmp_path):
    """theta 0.09 -> 0.05 before batch 2: the MPC node corrects theta_hat within batch 2
    (make_controller builds the same MlMpc), and the graph gives the offline numbers."""
    ros = graph_campaign(tmp_path / 'ros', 'batches=3', 'reactor.theta_schedule={1: 0.09, 2: 0.05}',
                         *ON)
    offline = run_offline(load_config(tmp_path / 'ros' / 'config.yaml'), tmp_path / 'offline')
    assert offline[1]['controller']['adaptation']['applied'] > 0
    for a, b in zip(offline, ros):
        assert math.isclose(a['error_norm'], b['error_norm'], rel_tol=1e-9), (a, b)
