"""The two rules of a campaign under a coordinator (mlmpc_core.coordination), no ROS: a
lost host cuts the runs in progress of the units it holds nodes of; a learner under a
coordinator begins no new run while the coordinator's beats are away."""
from __future__ import annotations

import pytest

from mlmpc_core.coordination import CoordinatorGate, beat_detail, cut_runs, read_beat


def test_a_lost_host_cuts_the_run_its_units_last_started():
    started = {'unit_01': (2, 1), 'unit_02': (3, 2), 'unit_03': (0, 0)}
    assert cut_runs(['unit_01', 'unit_02'], started, set()) == {'unit_01': (2, 1),
                                                                'unit_02': (3, 2)}
    # a unit with no node there, one done, one not started yet: nothing to cut
    assert cut_runs(['unit_02'], started, set()) == {'unit_02': (3, 2)}
    assert cut_runs(['unit_01', 'unit_02'], started, {'unit_02'}) == {'unit_01': (2, 1)}
    assert cut_runs(['unit_03'], started, set()) == {}
    assert cut_runs([''], {'': (1, 1)}, set()) == {'': (1, 1)}  # the single campaign


def test_the_gate_closes_while_the_coordinator_is_away_and_opens_when_heard():
    gate = CoordinatorGate(2.0, now=10.0)
    assert gate.open(11.9) and gate.open(12.0)  # activated by it: there at 10 s
    assert not gate.open(12.1)
    gate.heard(12.5)
    assert gate.open(12.6) and gate.open(14.5) and not gate.open(14.6)
    gate.heard(11.0)  # a late callback does not move the last beat back
    assert not gate.open(14.6)


def test_without_a_coordinator_the_gate_is_always_open():
    gate = CoordinatorGate(0.0, now=0.0)
    assert gate.open(1e9)
    with pytest.raises(ValueError):
        CoordinatorGate(-1.0, now=0.0)


def test_the_coordinators_beat_carries_its_timeout():
    doc = read_beat(beat_detail('coordinator', '1:2', {}, timeout_s=3.0))
    assert doc == {'host': 'coordinator', 'agent': '1:2', 'nodes': {}, 'timeout_s': 3.0}
    assert read_beat('{"host": 1}') is None and read_beat('not json') is None
