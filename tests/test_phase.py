"""The ISA-88 phase state model: every (state, command) pair of the table, the transient
states' completion, refusals naming the state and the allowed commands, the history."""
import pytest

from mlmpc_core.faults import DEGRADING, Fault, FaultKind, degraded, run_faults
from mlmpc_core.phase import COMMANDS, DONE, Change, Command, CommandSequence, PhaseMachine, \
    Refusal, State

S, C = State, Command
# the table as ISA-88 draws it, written out once more to check COMMANDS against
EXPECTED = {
    (S.IDLE, C.START): S.RUNNING,
    (S.RUNNING, C.HOLD): S.HOLDING, (S.RUNNING, C.STOP): S.STOPPING,
    (S.RUNNING, C.ABORT): S.ABORTING,
    (S.HOLDING, C.STOP): S.STOPPING, (S.HOLDING, C.ABORT): S.ABORTING,
    (S.HELD, C.RESTART): S.RESTARTING, (S.HELD, C.STOP): S.STOPPING,
    (S.HELD, C.ABORT): S.ABORTING,
    (S.RESTARTING, C.STOP): S.STOPPING, (S.RESTARTING, C.ABORT): S.ABORTING,
    (S.COMPLETING, C.ABORT): S.ABORTING,
    (S.COMPLETE, C.RESET): S.IDLE,
    (S.STOPPING, C.ABORT): S.ABORTING,
    (S.STOPPED, C.RESET): S.IDLE,
    (S.ABORTED, C.RESET): S.IDLE,
}


@pytest.mark.parametrize('state', list(State))
@pytest.mark.parametrize('cmd', list(Command))
def test_every_state_and_command(state, cmd):
    m = PhaseMachine(state)
    out = m.command(cmd, 'op', 7, 1.5)
    if (state, cmd) in EXPECTED:
        assert out == Change(state, EXPECTED[state, cmd], cmd, 'op', 7, 1.5)
        assert m.state == EXPECTED[state, cmd] and m.history == [out]
    else:
        assert isinstance(out, Refusal) and m.state == state and m.history == []
        allowed = ', '.join(c.value for c in COMMANDS[state]) or 'none'
        assert state.value in out.reason and f'allows: {allowed}' in out.reason


def test_table_covers_every_state():
    assert set(COMMANDS) == set(State)
    assert {(s, c) for s, row in COMMANDS.items() for c in row} == set(EXPECTED)


@pytest.mark.parametrize('state', list(State))
def test_transient_states_complete(state):
    m = PhaseMachine(state)
    out = m.done('plant', 3, 0.0)
    expected = {S.HOLDING: S.HELD, S.RESTARTING: S.RUNNING, S.COMPLETING: S.COMPLETE,
                S.STOPPING: S.STOPPED, S.ABORTING: S.ABORTED}.get(state)
    assert DONE.get(state) == expected
    if expected is None:
        assert out is None and m.state == state
    else:
        assert out.after == expected and out.command is None


def test_batch_path_hold_restart_complete_reset_history():
    m = PhaseMachine()
    m.command('start', 'learner', 0, 0.0)
    m.command(C.HOLD, 'alice', 10, 1.0)
    m.done('plant', 10, 1.0)
    assert PhaseMachine(S.COMPLETE).complete('plant', 11, 2.0) is None  # only in a batch
    m.command(C.RESTART, 'alice', 30, 11.0)
    m.done('plant', 31, 11.5)
    m.complete('plant', 60, 20.0)
    m.done('plant', 60, 20.0)
    assert m.state == S.COMPLETE
    m.command(C.RESET, 'learner', 60, 21.0)
    hist = m.take_history()
    assert [(h['before'], h['after'], h['command'], h['who']) for h in hist] == [
        ('IDLE', 'RUNNING', 'START', 'learner'), ('RUNNING', 'HOLDING', 'HOLD', 'alice'),
        ('HOLDING', 'HELD', None, 'plant'), ('HELD', 'RESTARTING', 'RESTART', 'alice'),
        ('RESTARTING', 'RUNNING', None, 'plant'), ('RUNNING', 'COMPLETING', None, 'plant'),
        ('COMPLETING', 'COMPLETE', None, 'plant'), ('COMPLETE', 'IDLE', 'RESET', 'learner')]
    assert hist[1]['sample'] == 10 and hist[1]['time'] == 1.0
    assert m.take_history() == [] and m.state == S.IDLE


def test_unknown_command_is_refused_with_the_allowed_ones():
    out = PhaseMachine(S.HELD).command('PAUSE', 'op', 0, 0.0)
    assert isinstance(out, Refusal)
    assert out.reason == "'PAUSE' is not allowed in HELD; HELD allows: RESTART, STOP, ABORT"


def test_operator_hold_degrades_the_run_it_is_learned_from():
    assert FaultKind.OPERATOR_HOLD in DEGRADING
    faults = run_faults([], [], [], [], None, {}, operator_held=[5, 6])
    assert [f.to_json() for f in faults] == [{'kind': 'operator_hold', 'count': 2,
                                              'samples': [5, 6]}]
    assert degraded(faults, 0.0)
    stopped = Fault.aborted_attempt(1, 'STOP by alice', 'batch_001.attempt1.incomplete.mcap', {},
                                    stopped=True)
    assert stopped.kind == FaultKind.STOPPED_ATTEMPT and not degraded([stopped], 0.0)


def test_held_batch_completes_at_its_last_sample():
    m = PhaseMachine(S.HELD)
    assert m.complete('plant', 60, 0.0).after == S.COMPLETING
    assert m.done('plant', 60, 0.0).after == S.COMPLETE


def test_ordinary_runs_and_replayed_commands():
    m = PhaseMachine(S.COMPLETE)
    m.command(C.RESET, 'learner', 0, 0.0)
    m.command(C.START, 'learner', 0, 0.0)
    m.complete('plant', 60, 1.0)
    m.done('plant', 60, 1.0)
    assert [(c['before'], c['after'], c['command']) for c in m.take_history()] == [
        ('COMPLETE', 'IDLE', 'RESET'), ('IDLE', 'RUNNING', 'START'),
        ('RUNNING', 'COMPLETING', None), ('COMPLETING', 'COMPLETE', None)]
    m.command(C.RESET, 'learner', 0, 0.0)
    m.command(C.START, 'learner', 0, 0.0)
    m.command(C.HOLD, 'alice', 5, 0.0)
    assert [c['command'] for c in m.take_history()] == ['RESET', 'START', 'HOLD']
    seq = CommandSequence()
    assert seq.rejection('alice', 5) == ''
    seq.accept('alice', 5)
    assert 'out of sequence' in seq.rejection('alice', 5)
    assert seq.rejection('bob', 1) == ''
