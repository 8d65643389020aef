"""The fault records of a run and the degraded rule (mlmpc_core.faults), without ROS: each
kind as summary.json holds it, and which faults make a run degraded."""
import json

import pytest

from mlmpc_core.faults import Fault, FaultKind, degraded, run_faults


def as_json(faults):
    return json.dumps([f.to_json() for f in faults])


def test_each_kind_serialises_as_the_summary_entry_holds_it():
    dropped = {'measurement': {'bad mac': 2}}
    cases = [
        (Fault.aborted_attempt(1, 'no sample for 15 s after sample 3', 'batch_002.attempt1'
                               '.incomplete.mcap', dropped),
         {'kind': 'aborted_attempt', 'attempt': 1, 'reason': 'no sample for 15 s after sample 3',
          'log': 'batch_002.attempt1.incomplete.mcap', 'dropped': dropped}),
        (Fault.set_aside(2, 'batch_002.attempt2.incomplete.mcap'),
         {'kind': 'aborted_attempt', 'attempt': 2, 'log': 'batch_002.attempt2.incomplete.mcap',
          'reason': 'set aside when the campaign was picked up'}),
        (Fault.node_restart({'node': 'mpc', 'exit_code': -9, 'pid_old': 10, 'pid_new': 11,
                             'restarted_at_wall': 5.0}),
         {'kind': 'node_restart', 'node': 'mpc', 'exit_code': -9, 'pid_old': 10,
          'pid_new': 11, 'restarted_at_wall': 5.0}),
        (Fault.missing_end('no END from the plant'),
         {'kind': 'missing_end', 'reason': 'no END from the plant'}),
        (Fault.samples(FaultKind.HELD_SAMPLES, [3, 4]),
         {'kind': 'held_samples', 'count': 2, 'samples': [3, 4]}),
        (Fault.aborted_attempt(1, 'stopped by olga at sample 9', 'batch_002.attempt1.incomplete.mcap',
                               {}, stopped=True),
         {'kind': 'stopped_attempt', 'attempt': 1, 'reason': 'stopped by olga at sample 9',
          'log': 'batch_002.attempt1.incomplete.mcap', 'dropped': {}}),
        (Fault.samples(FaultKind.OPERATOR_HOLD, [10, 11]),
         {'kind': 'operator_hold', 'count': 2, 'samples': [10, 11]}),
        (Fault.samples(FaultKind.LATE_INPUTS, [7]),
         {'kind': 'late_inputs', 'count': 1, 'samples': [7]}),
        (Fault.samples(FaultKind.UNRECORDED_PROPOSALS, [38, 39]),
         {'kind': 'unrecorded_proposals', 'count': 2, 'samples': [38, 39]}),
        (Fault.mpc_joined(12), {'kind': 'mpc_joined', 'sample': 12}),
        (Fault.dropped_messages({'plant': {'a': 1}, 'learner': {'b': 2, 'c': 3}}),
         {'kind': 'dropped_messages', 'total': 6,
          'by_node': {'plant': {'a': 1}, 'learner': {'b': 2, 'c': 3}}}),
    ]
    assert {f.kind for f, _ in cases} == set(FaultKind)
    for fault, expected in cases:
        # the same keys in the same order: summary.json's text is unchanged
        assert json.dumps(fault.to_json()) == json.dumps(expected)


def test_run_faults_lists_what_was_heard_then_what_the_record_shows():
    heard = [Fault.node_restart({'node': 'mpc', 'restarted_at_wall': 1.0})]
    faults = run_faults(heard, held=[2], late=[5], unrecorded=[6], joined=3,
                        dropped={'mpc': {'x': 1}})
    assert [f.kind for f in faults] == [
        FaultKind.NODE_RESTART, FaultKind.HELD_SAMPLES, FaultKind.LATE_INPUTS,
        FaultKind.UNRECORDED_PROPOSALS, FaultKind.MPC_JOINED, FaultKind.DROPPED_MESSAGES]
    assert heard == [Fault.node_restart({'node': 'mpc', 'restarted_at_wall': 1.0})]  # kept
    assert run_faults([], [], [], [], None, {}) == []
    assert as_json(run_faults([], [], [], [], 0, {})) == '[{"kind": "mpc_joined", "sample": 0}]'


@pytest.mark.parametrize('fault, hit', [
    (Fault.samples(FaultKind.HELD_SAMPLES, [1]), True),
    (Fault.samples(FaultKind.OPERATOR_HOLD, [1]), True),
    (Fault.samples(FaultKind.LATE_INPUTS, [1]), True),
    (Fault.mpc_joined(0), True),
    (Fault.missing_end('no END from the plant'), True),
    (Fault.samples(FaultKind.UNRECORDED_PROPOSALS, [1]), False),  # only the copy is lost
    (Fault.aborted_attempt(1, 'cut', 'x.mcap', {}), False),       # an earlier attempt
    (Fault.set_aside(1, 'x.mcap'), False),
    (Fault.dropped_messages({'plant': {'a': 1}}), False),         # never reached the record
])
def test_the_degraded_rule_per_kind(fault, hit):
    assert degraded([fault], run_started_wall=100.0) is hit


def test_a_restart_degrades_the_run_only_if_it_came_while_the_run_ran():
    during = Fault.node_restart({'node': 'mpc', 'restarted_at_wall': 100.0})
    before = Fault.node_restart({'node': 'plant', 'restarted_at_wall': 99.9})
    unknown = Fault.node_restart({'node': 'plant'})
    assert degraded([during], 100.0)
    assert not degraded([before, unknown], 100.0)
    assert not degraded([], 100.0)
