"""The node graph on the real middleware: plant, MPC and learner in separate processes.

Short batches (8 min = 40 samples) keep the suite fast; everything else is the default
reactor campaign.

One file over 400 lines: the tests of one subject, sharing its helpers and fixtures.
"""
from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import rclpy  # noqa: E402  (no skip: a suite without ROS must fail, not pass)
from rclpy.node import Node  # noqa: E402

from mlmpc_core.campaign import run_offline  # noqa: E402
from mlmpc_core.config import load_config  # noqa: E402
from mlmpc_core.methods import make_learner  # noqa: E402
from mlmpc_core.summary import load_campaign  # noqa: E402
from support.faults import pid_alive  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
RUN_CAMPAIGN = str(ROOT / 'scripts' / 'run_campaign.py')
SHORT = ['batches=3', 'plant.batch_minutes=8.0', 'output.figures=false']
K_SHORT = 40


def run_campaign(out: Path, *overrides: str, timeout=240) -> subprocess.CompletedProcess:
    """run_campaign.py with SHORT and `overrides` (key=value, or options starting '--')."""
    argv = [sys.executable, RUN_CAMPAIGN, '--out', str(out)]
    for o in SHORT:
        argv += ['--set', o]
    options = iter(overrides)
    for o in options:
        argv += [o, next(options)] if o.startswith('--') else ['--set', o]
    return subprocess.run(argv, capture_output=True, text=True, timeout=timeout)


@pytest.fixture(scope='module')
def m1_campaign(tmp_path_factory):
    out = tmp_path_factory.mktemp('ros_m1')
    proc = run_campaign(out, 'learner.method=m1')
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return out, proc


def test_campaign_completes_with_progress(m1_campaign):
    out, proc = m1_campaign
    doc = load_campaign(out)
    assert [e['batch'] for e in doc['batches']] == [1, 2, 3]
    assert 'batch 3/3' in proc.stdout
    for e in doc['batches']:
        assert e['samples'] == K_SHORT
        assert e['missed_samples'] == 0
        assert e['loop_latency_ms']['count'] == K_SHORT
        assert 0 < e['loop_latency_ms']['median'] <= e['loop_latency_ms']['p99']
    assert sorted(p.name for p in out.glob('batch_*.mcap')) == \
        ['batch_001.mcap', 'batch_002.mcap', 'batch_003.mcap']
    assert not list(out.glob('*.tmp'))


def _rosbags_read(path: Path) -> dict:
    from rosbags.highlevel import AnyReader
    topics: dict = {}
    with AnyReader([path]) as reader:
        for conn, _, raw in reader.messages():
            topics.setdefault(conn.topic, []).append(reader.deserialize(raw, conn.msgtype))
    return topics


def test_each_log_holds_every_sample_once(m1_campaign):
    """Opened by two independent readers (rosbags, mcap's own), one measurement per
    sample k = 0..K, one input per sample k = 0..K-1, and the model update."""
    from mcap.reader import make_reader
    out, _ = m1_campaign
    for batch in (1, 2, 3):
        path = out / f'batch_{batch:03d}.mcap'
        topics = _rosbags_read(path)
        assert [m.sample for m in topics['/plant/measurement']] == list(range(K_SHORT + 1))
        assert [m.sample for m in topics['/mpc/control_input']] == list(range(K_SHORT))
        assert all(m.batch == batch for m in topics['/plant/measurement'])
        assert len(topics['/clock']) == K_SHORT + 1  # one tick per sample, none lost
        models = topics['/learner/model']
        assert [m.batch for m in models] == [batch]
        assert len(models[0].theta_hat) == K_SHORT
        with open(path, 'rb') as fh:
            summary = make_reader(fh).get_summary()
        counts = {summary.channels[c].topic: n
                  for c, n in summary.statistics.channel_message_counts.items()}
        assert counts['/plant/measurement'] == K_SHORT + 1
        assert counts['/mpc/control_input'] == K_SHORT
        assert summary.schemas and all(s.encoding == 'ros2msg' for s in summary.schemas.values())
        assert all('offered_qos_profiles' in ch.metadata for ch in summary.channels.values())
        assert 'rosbag2' in {m.name for m in summary.metadata_indexes}


def test_learner_estimate_from_file_equals_in_memory(m1_campaign):
    """The model pushed for batch 2 (recorded in batch 2's log) equals the estimator run
    here on batch 1's data as rosbags reads it."""
    from mlmpc_core.campaign import batch_data
    from mlmpc_core.data import ControlResult, Measurement
    from mlmpc_core.reference import reference_trajectory
    out, _ = m1_campaign
    cfg = load_config(out / 'config.yaml')
    b1 = _rosbags_read(out / 'batch_001.mcap')
    meas = [Measurement(batch=m.batch, k=m.sample, t=m.t, y=np.array(m.y), x=np.array(m.x))
            for m in b1['/plant/measurement']]
    inputs = [np.array(m.u) for m in b1['/mpc/control_input']]
    data = batch_data(1, cfg.plant.dt, meas, inputs, reference_trajectory(cfg))
    learner = make_learner(cfg)
    model1 = learner.initial_model()
    pushed1 = b1['/learner/model'][0]
    np.testing.assert_array_equal(np.array(pushed1.theta_hat), model1.theta_hat)
    expected = learner.update(data, model1)
    pushed2 = _rosbags_read(out / 'batch_002.mcap')['/learner/model'][0]
    assert pushed2.batch == 2
    np.testing.assert_allclose(np.array(pushed2.theta_hat), expected.theta_hat, rtol=1e-12, atol=0)
    np.testing.assert_allclose(np.array(pushed2.d_hat), expected.d_hat, rtol=1e-12, atol=1e-15)
    assert pushed2.theta_known == expected.theta_known


def test_lockstep_parity_with_offline(m1_campaign, tmp_path):
    out, _ = m1_campaign
    cfg = load_config(out / 'config.yaml')
    offline = run_offline(cfg, tmp_path / 'offline')
    ros = load_campaign(out, trajectories=False)['batches']
    assert len(offline) == len(ros) == 3
    for a, b in zip(offline, ros):
        assert math.isclose(a['error_norm'], b['error_norm'], rel_tol=1e-9), (a, b)


def test_realtime_mode_runs_on_the_wall_clock(tmp_path):
    """Real-time timing: the plant advances every dt / rate_factor of wall time whatever
    the MPC does; every sample either got its input in time or is counted as missed."""
    t0 = time.monotonic()
    proc = run_campaign(tmp_path, 'batches=2', '--timing', 'realtime', '--rate-factor', '600',
                        timeout=120)
    wall = time.monotonic() - t0
    assert proc.returncode == 0, proc.stdout + proc.stderr
    doc = load_campaign(tmp_path, trajectories=False)
    for e in doc['batches']:
        assert e['loop_latency_ms']['count'] + e['missed_samples'] == K_SHORT, e
    # 2 batches x 40 samples x 12 s / 600 = 1.6 s of plant time at least
    assert wall > 1.6
    topics = _rosbags_read(tmp_path / 'batch_002.mcap')
    assert [m.sample for m in topics['/plant/measurement']] == list(range(K_SHORT + 1))


def test_rejected_update_keeps_the_old_model_and_the_campaign_goes_on(tmp_path):
    """Method 1 takes theta as known from the plant; a plant whose theta jumps past
    learner.theta_max in batch 2 makes the learner's update for batch 3 one the MPC must
    refuse: batch 3 runs on batch 2's model, the reason is in the summary, and batch 3
    still completes."""
    proc = run_campaign(tmp_path, 'learner.method=m1', 'reactor.theta_schedule={1: 0.09, 2: 7.0}')
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert 'learner failure' in proc.stdout and 'outside the bounds' in proc.stdout
    b = load_campaign(tmp_path, trajectories=False)['batches']
    assert [e['model_update'] for e in b[:2]] == ['accepted', 'accepted']
    assert b[2]['model_update'].startswith('kept: theta_hat[0] = 7 outside the bounds')
    assert b[2]['theta_hat'] == b[1]['theta_hat'] and b[1]['theta_hat']['mean'] == 0.09
    assert b[2]['samples'] == K_SHORT


def test_rbd_campaign_through_the_graph_matches_offline(tmp_path):
    """plant.kind rbd: the column through the graph, with the learned input gain b_hat
    carried by ModelUpdate, gives the offline numbers (2 short batches of 30 samples: what
    is compared does not depend on the batch's length)."""
    argv = [sys.executable, RUN_CAMPAIGN, '--config', str(ROOT / 'config' / 'rbd_m1.yaml'),
            '--set', 'batches=2', '--set', 'plant.batch_minutes=60', '--set',
            'output.figures=false', '--out', str(tmp_path / 'ros')]
    proc = subprocess.run(argv, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    ros = load_campaign(tmp_path / 'ros', trajectories=False)['batches']
    offline = run_offline(load_config(tmp_path / 'ros' / 'config.yaml'), tmp_path / 'offline')
    assert [e['missed_samples'] for e in ros] == [0, 0]
    assert 'b_hat' in ros[1]  # batch 2 ran on a learned input gain
    for a, b in zip(offline, ros):
        assert math.isclose(a['error_norm'], b['error_norm'], rel_tol=1e-9), (a, b)
    pushed = _rosbags_read(tmp_path / 'ros' / 'batch_002.mcap')['/learner/model'][0]
    assert len(pushed.b_hat) == ros[1]['samples']


# --- bad input through the real service and topic ------------------------------------------

@pytest.fixture
def graph_without_learner(tmp_path):
    """Plant and MPC nodes only; this test process plays the learner."""
    from mlmpc_bringup.campaign import node_argv, write_config
    from mlmpc_bringup.processes import Children
    cfg = load_config(None, ['plant.batch_minutes=8.0', 'learner.method=m1'])
    config_file = write_config(cfg, tmp_path)
    rclpy.init()
    node = Node('bad_input_test')
    with Children(tmp_path / 'logs') as children:
        # no learner here: the MPC is the measurement's one reader
        params = {'plant': {'min_measurement_subscribers': 1}}
        for name in ('plant', 'mpc'):
            children.start(name, node_argv(name, config_file, tmp_path, params))
        yield cfg, node, children
    node.destroy_node()
    rclpy.shutdown()


def _call(node, client, request, timeout=20.0):
    assert client.wait_for_service(timeout_sec=timeout)
    future = client.call_async(request)
    deadline = time.monotonic() + timeout
    while not future.done() and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.05)
    assert future.done(), 'service call timed out'
    return future.result()


def test_bad_model_updates_are_rejected_and_old_model_runs(graph_without_learner):
    from mlmpc_interfaces.msg import ControlInput, ModelUpdate
    from mlmpc_interfaces.srv import GetStatus, StartBatch, UpdateModel
    from mlmpc_ros import names, qos
    cfg, node, children = graph_without_learner
    update = node.create_client(UpdateModel, names.UPDATE_MODEL)
    K = K_SHORT
    good = dict(batch=1, theta_hat=[0.5] * K, d_hat=[0.0] * K, method='m1')
    cases = {
        'wrong length': (dict(good, theta_hat=[0.5] * (K - 1)), 'theta_hat has 39 values'),
        'NaN': (dict(good, d_hat=[0.0] * 5 + [float('nan')] + [0.0] * (K - 6)),
                'd_hat is not finite at sample 5'),
        'theta out of bounds': (dict(good, theta_hat=[0.5] * 10 + [99.0] + [0.5] * (K - 11)),
                                'theta_hat[10] = 99 outside the bounds'),
        'wrong batch': (dict(good, batch=4), 'model is for batch 4, expected batch 1'),
    }
    for name, (fields, reason) in cases.items():
        res = _call(node, update, UpdateModel.Request(model=ModelUpdate(**fields)))
        assert not res.accepted, name
        assert reason in res.reason, (name, res.reason)
        assert res.pending_batch == 0, name
        # an MPC no learner has synchronised yet takes another batch's model later
        assert res.status == (UpdateModel.Response.RETRY_LATER if name == 'wrong batch'
                              else UpdateModel.Response.REFUSED), (name, res.status)

    inputs = []
    node.create_subscription(ControlInput, names.CONTROL_INPUT, inputs.append, qos.SAMPLE)
    start = node.create_client(StartBatch, names.START_BATCH)
    deadline = time.monotonic() + 20
    res = _call(node, start, StartBatch.Request(batch=1, attempt=1, scenario_json=''))
    while res.status == StartBatch.Response.RETRY_LATER and time.monotonic() < deadline:
        time.sleep(0.1)  # the plant starts only once the MPC hears its measurements
        res = _call(node, start, StartBatch.Request(batch=1, attempt=1, scenario_json=''))
    assert res.accepted and res.status == StartBatch.Response.ACCEPTED, res.reason
    assert res.n_samples == K
    deadline = time.monotonic() + 60
    while len(inputs) < K and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.05)
        children.check_alive()
    assert len(inputs) == K
    status = _call(node, node.create_client(GetStatus, names.status_service('mpc')),
                   GetStatus.Request())
    detail = json.loads(status.detail_json)
    # the batch ran on the initial model: none of the rejected updates reached it
    assert detail['model_batch'] == 1
    assert detail['theta_hat_mean'] == cfg.learner.theta_hat0
    assert detail['rejected_updates'] == 4


def test_non_finite_measurement_never_reaches_the_qp(tmp_path):
    """This process plays the plant: a NaN measurement gets the held last input back,
    flagged as fallback, and is counted by the MPC; a wrongly shaped one is dropped and
    counted, and changes nothing (the same sample, well formed, is then answered)."""
    from mlmpc_bringup.campaign import node_argv, write_config
    from mlmpc_bringup.processes import Children
    from mlmpc_interfaces.msg import ControlInput, Measurement
    from mlmpc_interfaces.srv import GetStatus
    from mlmpc_ros import names, qos
    cfg = load_config(None, ['plant.batch_minutes=8.0'])
    config_file = write_config(cfg, tmp_path)
    rclpy.init()
    node = Node('fake_plant')
    try:
        with Children(tmp_path / 'logs') as children:
            children.start('mpc', node_argv('mpc', config_file, tmp_path, {}))
            pub = node.create_publisher(Measurement, names.MEASUREMENT, qos.SAMPLE)
            inputs = []
            node.create_subscription(ControlInput, names.CONTROL_INPUT, inputs.append, qos.SAMPLE)
            deadline = time.monotonic() + 20
            while (pub.get_subscription_count() == 0
                   or node.count_publishers(names.CONTROL_INPUT) == 0) \
                    and time.monotonic() < deadline:
                rclpy.spin_once(node, timeout_sec=0.05)
            samples = [(0, [20.0]), (1, [float('nan')]), (2, [20.1, 5.0]), (2, [20.1]),
                       (3, [20.2])]
            for k, y in samples:
                n = len(inputs)
                pub.publish(Measurement(batch=1, attempt=1, sample=k, t=0.2 * k, y=y,
                                        x=y + [0.9]))
                deadline = time.monotonic() + (1.0 if len(y) != 1 else 10)
                while len(inputs) <= n and time.monotonic() < deadline:
                    rclpy.spin_once(node, timeout_sec=0.05)
                children.check_alive()
            assert [m.sample for m in inputs] == [0, 1, 2, 3]
            assert not inputs[0].fallback and not inputs[2].fallback and not inputs[3].fallback
            assert inputs[1].fallback and inputs[1].status.startswith('fallback')
            assert inputs[1].u == inputs[0].u
            status = _call(node, node.create_client(GetStatus, names.status_service('mpc')),
                           GetStatus.Request())
            assert status.rejected_measurements == 1
            assert json.loads(status.detail_json)['dropped'] == 1
    finally:
        node.destroy_node()
        rclpy.shutdown()


def test_node_parameters_are_validated(tmp_path):
    """A bad declared value stops the node with a message naming it; a bad change at run
    time is refused through the real set_parameters service and the value stays."""
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import GetParameters, SetParameters
    from mlmpc_bringup.campaign import node_argv, write_config
    from mlmpc_bringup.processes import Children
    config_file = write_config(load_config(None, []), tmp_path)
    bad = subprocess.run(node_argv('plant', config_file, tmp_path,
                                   {'plant': {'timing_mode': 'bogus'}}),
                         capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2
    assert 'parameter timing_mode: must be one of' in bad.stderr
    rclpy.init()
    node = Node('param_test')
    try:
        with Children(tmp_path / 'logs') as children:
            children.start('plant', node_argv('plant', config_file, tmp_path, {}))
            setter = node.create_client(SetParameters, '/plant/set_parameters')
            value = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=-1.0)
            res = _call(node, setter, SetParameters.Request(
                parameters=[Parameter(name='input_timeout_s', value=value)]))
            assert not res.results[0].successful
            assert 'must be > 0' in res.results[0].reason
            getter = node.create_client(GetParameters, '/plant/get_parameters')
            got = _call(node, getter, GetParameters.Request(names=['input_timeout_s']))
            assert got.values[0].double_value == 5.0
    finally:
        node.destroy_node()
        rclpy.shutdown()


# --- failures of the graph itself ------------------------------------------------------------

def _start_launcher(out: Path, *overrides: str) -> subprocess.Popen:
    argv = [sys.executable, RUN_CAMPAIGN, '--out', str(out), '--set', 'batches=50',
            '--set', 'plant.batch_minutes=8.0', '--set', 'output.figures=false']
    for o in overrides:
        argv += [o] if o.startswith('--') else ['--set', o]
    return subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def _wait_for_logs(out: Path, n: int, proc, timeout=120):
    deadline = time.monotonic() + timeout
    while len(list(out.glob('batch_*.mcap'))) < n and time.monotonic() < deadline:
        assert proc.poll() is None, proc.stdout.read()
        time.sleep(0.1)
    assert len(list(out.glob('batch_*.mcap'))) >= n


def _end_launcher(proc: subprocess.Popen, out: Path) -> None:
    """If a test failed with its launcher still up, end the launcher and then its nodes
    by their PIDs, so no node of this run outlives it."""
    if proc.poll() is None:
        proc.kill()
        proc.wait(10)
    pids_file = out / 'logs' / 'pids.json'
    if pids_file.exists():
        for pid in json.loads(pids_file.read_text()).values():
            if pid_alive(pid):
                os.kill(pid, signal.SIGKILL)


def _assert_readable(out: Path):
    for path in out.glob('batch_*.mcap'):
        topics = _rosbags_read(path)
        assert len(topics['/plant/measurement']) == K_SHORT + 1, path


def test_ctrl_c_stops_every_node_and_keeps_finished_logs(tmp_path):
    proc = _start_launcher(tmp_path)
    try:
        _wait_for_logs(tmp_path, 2, proc)
        pids = json.loads((tmp_path / 'logs' / 'pids.json').read_text())
        proc.send_signal(signal.SIGINT)
        output, _ = proc.communicate(timeout=60)
    finally:
        _end_launcher(proc, tmp_path)
    assert proc.returncode != 0
    assert 'interrupted' in output
    assert set(pids) == {'plant', 'mpc', 'learner'}
    assert not [n for n, pid in pids.items() if pid_alive(pid)]
    _assert_readable(tmp_path)


def test_node_crash_ends_the_campaign_with_a_clear_message(tmp_path):
    proc = _start_launcher(tmp_path, '--no-respawn')
    try:
        _wait_for_logs(tmp_path, 1, proc)
        pids = json.loads((tmp_path / 'logs' / 'pids.json').read_text())
        os.kill(pids['mpc'], signal.SIGKILL)
        output, _ = proc.communicate(timeout=60)
    finally:
        _end_launcher(proc, tmp_path)
    assert proc.returncode != 0
    assert "node 'mpc'" in output and 'exited' in output
    assert not [n for n, pid in pids.items() if pid_alive(pid)]
    _assert_readable(tmp_path)
