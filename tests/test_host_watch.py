"""The coordinator's view of the hosts from their agents' beats (host_watch.py): plain
Python, no ROS."""
import pytest

from mlmpc_bringup.host_watch import HostWatch
from mlmpc_core.coordination import beat_detail, read_beat


def _beat(host, agent, **nodes):
    return read_beat(beat_detail(host, agent, nodes))


def test_a_changed_pid_is_a_replacement_and_a_first_one_is_not():
    w = HostWatch({'control': ['mpc'], 'field': ['plant']}, timeout_s=3.0)
    assert w.beat(_beat('control', 'a1'), 0.0) == []  # the agent, before its nodes
    assert w.beat(_beat('control', 'a1', mpc=10), 0.5) == []
    assert w.beat(_beat('control', 'a1', mpc=10), 1.0) == []
    assert w.beat(_beat('control', 'a1'), 1.5) == []  # backing off: no PID
    assert w.beat(_beat('control', 'a1', mpc=11), 2.0) == ['mpc']
    assert w.beat(_beat('control', 'a2', mpc=12), 2.5) == ['mpc']  # a new agent
    assert w.beat(_beat('field', 'f1', plant=5, mpc=99), 2.5) == []  # not its node
    assert w.report()['hosts']['field']['pids'] == {'plant': 5}
    assert [e['event'] for e in w.events] == ['new agent']
    assert w.missing() == []


def test_a_host_is_lost_once_after_the_timeout_and_said_back():
    w = HostWatch({'control': ['mpc']}, timeout_s=3.0)
    assert w.lost(10.0) == []  # never heard: not lost, missing
    assert w.missing() == ['control']
    w.beat(_beat('control', 'a1', mpc=10), 0.0)
    assert w.lost(2.9) == []
    assert w.lost(3.1) == ['control'] and w.lost(5.0) == []
    w.beat(_beat('control', 'a1', mpc=10), 6.0)
    assert [e['event'] for e in w.events] == ['lost', 'back']
    assert not w.report()['hosts']['control']['lost']


def test_refused_beats_are_counted_by_the_host_they_name_and_change_nothing():
    w = HostWatch({'control': ['mpc']}, timeout_s=3.0)
    assert [w.refuse('control') for _ in range(3)] == [1, 2, 3]
    assert w.beat(_beat('elsewhere', 'x', mpc=1), 0.0) == []
    assert w.report() == {'hosts': {}, 'events': [], 'refused': {'control': 3}}
    assert read_beat('{"nodes": {}}') is None and read_beat('not json') is None
    with pytest.raises(ValueError):
        HostWatch({}, timeout_s=0)
