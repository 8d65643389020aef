"""The paper's claims on the batch reactor (Fig. 16/17), on the DEFAULT config's campaign:
batches of 400 samples, theta 0.09 -> 0.05 from batch 7, noise on T and CA.

e_i below is the summary's error_norm of batch i: ||r - y||_2 over the batch's 401
measured samples. The measurement noise alone contributes about 0.1 * sqrt(401) = 2.0,
so converged levels sit a little above 2.

Each method's campaign runs as many batches as its claims read (BATCHES): a batch depends
only on the batches before it, so these are the first batches of the 10-batch campaign.
Each campaign runs once per test run (`shared`, figures and trajectories off).
"""
import pytest

FAST = ['output.figures=false', 'output.trajectories=false']
BATCHES = {'m1': 9, 'm2': 9, 'm3': 6, 'ilmpc': 6, 'nmpc': 9, 'none': 6}


@pytest.fixture(scope='module')
def runs(shared):
    r = {m: shared.errors(None, f'learner.method={m}', f'batches={n}', *FAST)
         for m, n in BATCHES.items()}
    # IL-MPC on the same plant without the fouling, to see past batch 6 how long it needs;
    # batches 1-6 are the default campaign's (same seed, same theta up to batch 6)
    r['ilmpc_const'] = shared.errors(None, 'learner.method=ilmpc',
                                     'reactor.theta_schedule={1: 0.09}', 'batches=12', *FAST)
    return r


def e(runs, method, batch):
    return runs[method][batch - 1]


@pytest.mark.parametrize('method', ['m1', 'm2'])
def test_second_batch_at_most_10_percent_of_the_first(runs, method):
    """Method 1 and Method 2: e_2 <= 0.10 e_1 (learning in one batch)."""
    assert e(runs, method, 2) <= 0.10 * e(runs, method, 1), runs[method]


@pytest.mark.parametrize('method', ['m1', 'm2'])
def test_recovers_from_the_theta_change_within_two_batches(runs, method):
    """After the fouling (theta 0.09 -> 0.05 before batch 7) the error jumps in batch 7 and
    falls back within 2 batches, read as: min(e_8, e_9) <= 1.2 L with L the level a
    controller can reach on the fouled plant, L = max(e_6, e_nmpc of the same batch).

    L is not simply e_6: with theta = 0.05 the jacket hits u_min = 10 degC on the final
    cooling ramp (t > 74 min), so even the exact-model NMPC only gets e_8 ~ 1.37 e_6.
    Also required: the jump itself is real (e_7 > 2 e_6) and >= 90 % of it is gone by e_9.
    """
    e6, e7 = e(runs, method, 6), e(runs, method, 7)
    assert e7 > 2.0 * e6, runs[method]
    ok = [b for b in (8, 9)
          if e(runs, method, b) <= 1.2 * max(e6, e(runs, 'nmpc', b))]
    assert ok, (runs[method], runs['nmpc'])
    assert e7 - e(runs, method, 9) >= 0.9 * (e7 - e6), runs[method]


def test_method3_decreases_over_batches_1_to_6(runs):
    """Method 3 learns, but more slowly (paper: 'clearly slower'): e_1 > e_2 > ... > e_6
    strictly, e_6 < 0.5 e_1, and after one batch it is still far from Method 1 (e_2 > 2x)."""
    e3 = runs['m3'][:6]
    assert all(b < a for a, b in zip(e3, e3[1:])), e3
    assert e3[5] < 0.5 * e3[0], e3
    assert e(runs, 'm3', 2) > 2.0 * e(runs, 'm1', 2)


def first_batch_below(errors, level, last):
    """First batch (1-based) among 1..last with error <= level; last + 1 if none."""
    for i, v in enumerate(errors[:last]):
        if v <= level:
            return i + 1
    return last + 1


def test_ilmpc_needs_at_least_twice_as_many_batches(runs):
    """Batches to reach the same error: n(method) = first batch with e <= 1.1 x Method 1's
    converged level (its e_6). For Method 1 this is counted in the default campaign up to
    batch 6; for IL-MPC in the no-fouling campaign up to batch 12 (not reached: 13).
    Claim: n(IL-MPC) >= 2 n(Method 1)."""
    level = 1.1 * e(runs, 'm1', 6)
    n_m1 = first_batch_below(runs['m1'], level, 6)
    n_il = first_batch_below(runs['ilmpc_const'], level, 12)
    assert runs['ilmpc_const'][:6] == runs['ilmpc'][:6]
    assert n_m1 <= 6
    assert n_il >= 2 * n_m1, (n_m1, n_il, runs['ilmpc_const'])


def test_converged_method1_close_to_the_exact_model_bound(runs):
    """Converged Method 1 (batch 6) within 1.5x of the exact-model NMPC bound (its min over
    batches 1-6, the least favourable reading)."""
    bound = min(runs['nmpc'][:6])
    assert e(runs, 'm1', 6) <= 1.5 * bound, (runs['m1'], runs['nmpc'])


def test_every_learning_method_beats_no_learning(runs):
    """Without learning (`none`: the initial model in every batch) e_6 stays above half of
    e_1, while every learning method's e_6 is below half of its own e_1, and below none's."""
    none = runs['none']
    assert e(runs, 'none', 6) > 0.5 * e(runs, 'none', 1), none
    for m in ('m1', 'm2', 'm3', 'ilmpc'):
        assert e(runs, m, 6) < 0.5 * e(runs, m, 1), (m, runs[m])
        assert e(runs, m, 6) < e(runs, 'none', 6), (m, runs[m], none)
