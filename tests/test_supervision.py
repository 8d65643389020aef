"""The ROS-free decision objects of the graph: the batch supervisor and the sequence checks."""
from types import SimpleNamespace

from mlmpc_core.answers import AnswerStatus, status_of
from mlmpc_core.sequence import Drops, MeasurementSequence, ProposalSet, merge_counts, \
    model_run_rejection, start_rejection
from mlmpc_core.supervision import Abort, Action, BatchSupervisor, Done, Fail, Finish, Phase, \
    Push, Start, Timeouts

K = 4


ACCEPTED, RETRY_LATER, REFUSED = AnswerStatus


def kinds(actions):
    return [(type(a), a.batch, a.attempt) for a in actions]


def run_batch(sup, now, fresh=True):
    """Feed a whole clean run: samples 0..K with their proposals, END, the MPC's report."""
    out = []
    for k in range(K + 1):
        if k < K:
            out += sup.proposal(k, now)
        out += sup.measurement(k, fresh, now)
    out += sup.end(now)
    out += sup.report(now)
    out += sup.clock_of_last_sample(now)
    return out


def running(n_batches, timeouts):
    """A supervisor whose batch 1 the plant has just started."""
    sup = BatchSupervisor(n_batches, K, timeouts)
    sup.graph_ready(0.0)
    sup.model_answer(ACCEPTED, '', 0.0)
    sup.start_answer(ACCEPTED, '', 0.0)
    assert sup.phase == Phase.RUNNING
    return sup


def test_a_clean_campaign_runs_every_batch_once_in_order():
    sup = BatchSupervisor(2, K, Timeouts())
    assert sup.phase == Phase.WAITING_FOR_GRAPH
    assert kinds(sup.graph_ready(0.0)) == [(Push, 1, 1)]
    assert kinds(sup.model_answer(ACCEPTED, '', 0.1)) == [(Start, 1, 1)]
    assert sup.start_answer(ACCEPTED, '', 0.2) == []
    assert sup.phase == Phase.RUNNING
    assert kinds(run_batch(sup, 0.3)) == [(Finish, 1, 1)]
    assert sup.phase == Phase.LEARNING
    assert kinds(sup.learned(0.4)) == [(Push, 2, 1)]
    sup.model_answer(ACCEPTED, '', 0.5)
    sup.start_answer(ACCEPTED, '', 0.5)
    run_batch(sup, 0.6)
    assert kinds(sup.learned(0.7)) == [(Done, 2, 1)]
    assert sup.phase == Phase.DONE


def test_samples_before_the_plants_answer_count_and_proposals_in_flight_hold_the_close():
    sup = BatchSupervisor(1, K, Timeouts())
    sup.graph_ready(0.0)
    sup.model_answer(ACCEPTED, '', 0.0)
    # lockstep: the whole batch can be through before the StartBatch answer arrives
    assert run_batch(sup, 0.1) == []
    assert kinds(sup.start_answer(ACCEPTED, '', 0.2)) == [(Finish, 1, 1)]

    sup = running(1, Timeouts())
    for k in range(K + 1):
        sup.measurement(k, True, 0.1)
    sup.end(0.1)
    sup.report(0.1)
    sup.clock_of_last_sample(0.1)
    assert sup.phase == Phase.RUNNING  # the plant applied inputs whose proposals are not in
    for k in range(K - 1):
        assert sup.proposal(k, 0.1) == []
    assert kinds(sup.proposal(K - 1, 0.1)) == [(Finish, 1, 1)]


def test_a_proposal_that_died_with_the_mpc_holds_the_close_only_report_s_after_end():
    # the MPC killed after the plant applied its last input, before the learner heard it
    t = Timeouts(report_s=2.0)
    sup = running(1, t)
    for k in range(K + 1):
        if k < K - 1:
            sup.proposal(k, 1.0)
        sup.measurement(k, True, 1.0)
    assert sup.end(1.0) == [] and sup.clock_of_last_sample(1.0) == []
    assert sup.tick(2.9) == [] and sup.phase == Phase.RUNNING
    assert kinds(sup.tick(3.1)) == [(Finish, 1, 1)]


def test_held_samples_need_no_proposal_and_a_missing_report_only_delays():
    t = Timeouts(report_s=2.0)
    sup = running(1, t)
    for k in range(K + 1):
        sup.measurement(k, False, 1.0)  # every interval held: the MPC was dead
    assert sup.end(1.0) == []
    assert sup.tick(2.5) == []
    assert kinds(sup.tick(3.1)) == [(Finish, 1, 1)]


def test_deferred_calls_are_retried_until_the_wait_runs_out():
    t = Timeouts(retry_s=0.2, plant_wait_s=5.0, call_s=1.0)
    sup = BatchSupervisor(3, K, t)
    sup.graph_ready(0.0)
    # a model the MPC cannot take yet (it is not yet synchronised with the learner)
    assert sup.model_answer(RETRY_LATER, 'expected batch 1 (not yet synchronised', 0.1) == []
    assert sup.tick(0.2) == []
    assert kinds(sup.tick(0.31)) == [(Push, 1, 1)]
    # a rejection for good keeps the old model and goes on with the run
    assert kinds(sup.model_answer(REFUSED, 'theta_hat[3] outside the bounds', 0.4)) == \
        [(Start, 1, 1)]
    # a plant still ending its batch, then no answer at all
    assert sup.start_answer(RETRY_LATER, 'batch 1 attempt 1 is still running', 0.5) == []
    assert kinds(sup.tick(0.8)) == [(Start, 1, 1)]
    assert sup.tick(1.5) == []
    assert sup.tick(1.9) == []  # call_s after the send: counted as no answer, deferred
    assert kinds(sup.tick(2.2)) == [(Start, 1, 1)]
    out = []
    now = 2.2
    while not out or not isinstance(out[-1], Fail):
        now += 0.5
        out += sup.tick(now)
    assert isinstance(out[-1], Fail) and 'not taken within 5 s' in out[-1].reason
    assert sup.phase == Phase.FAILED


def test_the_status_not_the_reason_decides_a_retry():
    """Reworded reasons change nothing: a RETRY_LATER whose text has none of the old
    words is retried, a REFUSED that reads like 'waiting' is not."""
    t = Timeouts(retry_s=0.2)
    sup = BatchSupervisor(2, K, t)
    sup.graph_ready(0.0)
    assert sup.model_answer(RETRY_LATER, 'the controller is busy', 0.1) == []
    assert kinds(sup.tick(0.31)) == [(Push, 1, 1)]
    assert kinds(sup.model_answer(REFUSED, 'waiting: still running, not yet synchronised',
                                  0.4)) == [(Start, 1, 1)]
    assert sup.start_answer(RETRY_LATER, 'hold on', 0.5) == []
    assert kinds(sup.tick(0.71)) == [(Start, 1, 1)]
    out = sup.start_answer(REFUSED, 'waiting for subscribers: still running', 0.8)
    assert kinds(out) == [(Fail, 1, 1)] and sup.phase == Phase.FAILED


def test_a_missing_answer_is_retried():
    sup = BatchSupervisor(1, K, Timeouts(retry_s=0.2))
    sup.graph_ready(0.0)
    assert sup.model_answer(status_of(None), '', 0.1) == []
    assert kinds(sup.tick(0.31)) == [(Push, 1, 1)]
    assert status_of(SimpleNamespace(status=2)) is REFUSED


def test_actions_are_told_apart_by_type():
    """Each action is its own type (the node dispatches on it), with the run it is for."""
    actions = [Push(1, 1), Start(1, 1), Finish(1, 1), Abort(1, 1, 'cut'), Fail(1, 1, 'x'),
               Done(1, 1)]
    assert len({type(a) for a in actions}) == len(actions)
    assert all(isinstance(a, Action) for a in actions)
    assert Push(2, 1) != Start(2, 1) and Push(2, 1) == Push(2, 1)
    assert repr(Abort(3, 2, 'cut')) == "Abort(batch=3, attempt=2, reason='cut')"
    handled = []
    handlers = {Push: lambda a: handled.append(('push', a.batch)),
                Done: lambda a: handled.append(('done', a.batch))}
    for a in (Push(4, 1), Done(4, 1)):
        handlers[type(a)](a)
    assert handled == [('push', 4), ('done', 4)]


def test_the_running_batch_has_one_timeout_due():
    t = Timeouts(sample_s=3.0, end_s=4.0, report_s=2.0)
    sup = BatchSupervisor(1, K, t)
    assert sup.next_timeout() is None  # waiting for the graph: the node polls
    sup.graph_ready(0.0)
    sup.model_answer(ACCEPTED, '', 0.0)
    sup.start_answer(ACCEPTED, '', 1.0)
    assert sup.next_timeout() == 1.0 + 3.0  # the next sample
    for k in range(K + 1):
        sup.measurement(k, False, 2.0)
    assert sup.next_timeout() == 2.0 + 4.0  # END after the last sample
    sup.end(2.5)
    assert sup.next_timeout() == 2.5 + 2.0  # what the MPC sends after END


def test_a_refused_start_for_good_fails_the_campaign():
    sup = BatchSupervisor(2, K, Timeouts())
    sup.graph_ready(0.0)
    sup.model_answer(ACCEPTED, '', 0.0)
    out = sup.start_answer(REFUSED, 'cannot start batch: bad scenario', 0.1)
    assert kinds(out) == [(Fail, 1, 1)] and 'bad scenario' in out[0].reason


def test_silence_aborts_the_attempt_and_the_batch_runs_again_up_to_max_attempts():
    t = Timeouts(sample_s=3.0, max_attempts=2)
    sup = running(2, t)
    sup.measurement(0, False, 0.5)
    sup.measurement(1, True, 0.6)
    assert sup.tick(3.5) == []
    out = sup.tick(3.7)
    assert kinds(out) == [(Abort, 1, 1)] and 'after sample 1' in out[0].reason
    assert sup.phase == Phase.ABORTING
    assert kinds(sup.aborted(3.8)) == [(Push, 1, 2)]
    sup.model_answer(ACCEPTED, '', 3.9)
    sup.start_answer(ACCEPTED, '', 3.9)
    assert kinds(sup.abort_now('the plant was replaced', 4.0)) == [(Abort, 1, 2)]
    out = sup.aborted(4.1)
    assert kinds(out) == [(Fail, 1, 2)] and 'aborted 2 times' in out[0].reason


def test_all_samples_without_end_are_learned_after_the_end_timeout():
    sup = running(1, Timeouts(end_s=4.0))
    for k in range(K + 1):
        if k < K:
            sup.proposal(k, 1.0)
        sup.measurement(k, True, 1.0)
    assert sup.tick(4.9) == []
    out = sup.tick(5.1)
    assert kinds(out) == [(Finish, 1, 1)] and 'no END' in out[0].reason


def test_a_picked_up_campaign_starts_where_the_folder_says():
    sup = BatchSupervisor(5, K, Timeouts(), batch=3, attempt=2)
    assert kinds(sup.graph_ready(0.0)) == [(Push, 3, 2)]
    done = BatchSupervisor(5, K, Timeouts(), batch=6)
    assert kinds(done.graph_ready(0.0)) == [(Done, 5, 0)]


def test_graph_timeout_fails():
    sup = BatchSupervisor(1, K, Timeouts(graph_s=2.0))
    assert sup.tick(1.0) == []
    assert isinstance(sup.tick(2.5)[0], Fail)
    assert sup.graph_ready(3.0) == []  # nothing moves a failed campaign


def test_measurement_sequence_drops_what_does_not_fit():
    seq = MeasurementSequence(K, ny=1, strict=True)
    assert seq.rejection(1, 1, 0, 1).startswith('no run followed')
    seq.follow((2, 1))
    assert seq.rejection(2, 1, 0, 1) == ''
    seq.accept(0)
    assert seq.rejection(2, 1, 0, 1).startswith('duplicate')
    assert seq.rejection(2, 1, 2, 1).startswith('from the future')  # strict: no skipping
    assert seq.rejection(2, 1, 1, 3).startswith('wrong size')
    assert seq.rejection(2, 1, 1, 0).startswith('wrong size')
    assert seq.rejection(2, 1, K + 1, 1).startswith('sample out of range')
    assert seq.rejection(1, 1, 1, 1).startswith('from the past')
    assert seq.rejection(3, 1, 0, 1).startswith('from the future')
    assert seq.rejection(2, 2, 1, 1).startswith('from the future')
    loose = MeasurementSequence(K, ny=1, strict=False)
    loose.follow((2, 1))
    assert loose.rejection(2, 1, 3, 1) == ''  # a controller rejoining further on
    assert loose.opens_run(2, 2, 0) and loose.opens_run(3, 1, 0)
    assert not loose.opens_run(2, 1, 0) and not loose.opens_run(3, 1, 1)
    assert not loose.opens_run(1, 5, 0)


def test_proposals_once_per_sample_of_the_run():
    ps = ProposalSet(K, nu=1)
    ps.follow((1, 1))
    assert ps.rejection(1, 1, 0, 1) == ''
    ps.accept(0)
    assert ps.rejection(1, 1, 0, 1).startswith('duplicate')
    assert ps.rejection(1, 1, K, 1).startswith('sample out of range')
    assert ps.rejection(1, 2, 1, 1).startswith('not the running batch')
    assert ps.rejection(1, 1, 1, 2).startswith('wrong size')


def test_start_and_model_runs():
    assert start_rejection((1, 1), None) == ''
    assert start_rejection((7, 3), None) == ''  # a fresh plant joins a campaign in progress
    assert start_rejection((2, 1), (1, 1)) == ''
    assert start_rejection((1, 2), (1, 1)) == ''
    assert start_rejection((99, 1), (1, 1)).startswith('out of sequence')
    assert start_rejection((1, 1), (1, 1)).startswith('out of sequence')
    assert start_rejection((2, 2), (1, 1)) == ''  # attempt 1 of batch 2 never reached it
    assert start_rejection((3, 1), (1, 1)).startswith('out of sequence')
    assert start_rejection((0, 1), None) != ''
    assert model_run_rejection((1, 1), None, 1) == ''
    assert model_run_rejection((4, 1), None, 1) == 'model is for batch 4, expected batch 1'
    assert model_run_rejection((4, 1), None, 4) == ''
    assert model_run_rejection((2, 1), (1, 1), 1) == ''
    assert model_run_rejection((1, 2), (1, 1), 1) == ''
    assert model_run_rejection((1, 1), (1, 1), 1) != ''
    assert model_run_rejection((3, 1), (1, 1), 1) != ''


def test_drops_count_by_kind_of_reason():
    d = Drops()
    d.add('measurement', 'duplicate or past sample: 3, last was 5')
    d.add('measurement', 'duplicate or past sample: 4, last was 5')
    d.add('measurement', 'bad signature')
    assert d.total() == 3
    assert d.take() == {'measurement: duplicate or past sample': 2, 'measurement: bad signature': 1}
    assert d.take() == {}
    assert merge_counts({'a': 1}, None, {'a': 2, 'b': 1}) == {'a': 3, 'b': 1}
