"""Batch logs after the campaign: replay onto the graph, offline re-estimation, inspection
and salvage, on a real recorded campaign (3 short batches of 40 samples) and real nodes."""
from __future__ import annotations

import json
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

import rclpy  # noqa: E402  (no skip: a suite without ROS must fail, not pass)
from rclpy.node import Node  # noqa: E402
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402

from mlmpc_bringup.campaign import node_argv  # noqa: E402
from mlmpc_bringup.processes import Children  # noqa: E402
from mlmpc_core.summary import load_campaign  # noqa: E402
from mlmpc_learner.bag import read_batch_log  # noqa: E402
from mlmpc_learner.log_tools import model_from_log, read_estimates  # noqa: E402
from mlmpc_learner.replay import message_class  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
SCRIPTS = ROOT / 'scripts'
K = 40
BATCHES = (1, 2, 3)


def script(name, *args, timeout=60):
    return subprocess.run([sys.executable, str(SCRIPTS / name), *map(str, args)],
                          capture_output=True, text=True, timeout=timeout)


def rosbags_counts(path: Path) -> dict:
    """Messages per topic as rosbags reads them; every channel of the file, empty ones too."""
    from rosbags.highlevel import AnyReader
    with AnyReader([path]) as reader:
        counts: dict = {conn.topic: 0 for conn in reader.connections}
        for conn, _, _ in reader.messages():
            counts[conn.topic] = counts.get(conn.topic, 0) + 1
    return counts


@pytest.fixture(scope='module')
def campaign(tmp_path_factory):
    out = tmp_path_factory.mktemp('logs_m1')
    proc = script('run_campaign.py', '--out', out, '--set', 'batches=3',
                  '--set', 'plant.batch_minutes=8.0', '--set', 'output.figures=false',
                  '--set', 'learner.method=m1', timeout=180)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return out


def live_model(out: Path, batch: int):
    return model_from_log(read_batch_log(out / f'batch_{batch:03d}.mcap'), batch)


# ------------------------------------------------------------------------------ replay

def test_replay_into_passive_learner_gives_the_live_estimates(campaign, tmp_path):
    """A fresh learner with supervise:=false, fed by a full-speed replay of the three
    logs, re-estimates exactly what the live learner pushed for batches 2 and 3, and its
    own recordings hold every sample."""
    out = tmp_path / 'passive'
    with Children(tmp_path / 'logs') as children:
        children.start('learner', node_argv('learner', campaign / 'config.yaml', out,
                                            {'learner': {'supervise': 'false'}}))
        rep = script('replay_mcap.py', campaign, '--fast', '--wait-learner', 30)
        children.check_alive()
    assert rep.returncode == 0, rep.stdout + rep.stderr
    total = sum(sum(rosbags_counts(campaign / f'batch_{b:03d}.mcap').values()) for b in BATCHES)
    assert f'replayed {total} messages of 3 log(s)' in rep.stdout
    for batch in (2, 3):
        (row,) = read_estimates(out / f'model_batch_{batch:03d}.json')
        live = live_model(campaign, batch)
        assert (row['batch'], row['from_batch']) == (batch, batch - 1)
        np.testing.assert_array_equal(row['theta_hat'], live.theta_hat)
        np.testing.assert_array_equal(row['d_hat'], live.d_hat)
    assert (out / 'model_batch_004.json').is_file()   # from the last batch too
    for batch in BATCHES:
        mine = rosbags_counts(out / f'batch_{batch:03d}.mcap')
        assert mine['/plant/measurement'] == K + 1 and mine['/mpc/control_input'] == K
    # its summary entries (the model each batch ran on) equal the live campaign's
    live, passive = load_campaign(campaign, False), load_campaign(out, False)
    for a, b in zip(live['batches'], passive['batches']):
        assert a['error_norm'] == b['error_norm'] and a['theta_hat'] == b['theta_hat']


def test_fast_replay_delivers_every_message(campaign, tmp_path):
    """A keep-all reader on every topic gets exactly the file's messages, in order, with
    the recorded bytes; remapping moves a topic."""
    paths = [campaign / f'batch_{b:03d}.mcap' for b in BATCHES]
    expected: dict = {}
    for p in paths:
        for topic, n in rosbags_counts(p).items():
            expected[topic] = expected.get(topic, 0) + n
    log = read_batch_log(paths[0])
    types = {t: info['type'] for t, info in log['topics'].items()}
    remapped = {t: ('/replayed/measurement' if t == '/plant/measurement' else t)
                for t in types}
    rclpy.init()
    node = Node('replay_counter')
    got = {t: [] for t in types}
    keep_all = QoSProfile(history=HistoryPolicy.KEEP_ALL, depth=1,
                          reliability=ReliabilityPolicy.RELIABLE)
    for topic, type_name in types.items():
        node.create_subscription(message_class(type_name), remapped[topic],
                                 got[topic].append, keep_all, raw=True)
    stop = threading.Event()
    spinner = threading.Thread(target=lambda: [rclpy.spin_once(node, timeout_sec=0.02)
                                               for _ in iter(stop.is_set, True)])
    spinner.start()
    try:
        rep = script('replay_mcap.py', *paths, '--fast', '--remap',
                     '/plant/measurement:=/replayed/measurement')
        time.sleep(0.3)   # acked means in the reader's history; let the executor take it
    finally:
        stop.set()
        spinner.join(5)
        node.destroy_node()
        rclpy.shutdown()
    assert rep.returncode == 0, rep.stdout + rep.stderr
    assert {t: len(v) for t, v in got.items()} == expected
    # bytes as recorded (no re-serialisation), in log-time order
    recorded = [m.data for p in paths for m in _raw(p, '/plant/measurement')]
    assert got['/plant/measurement'] == recorded


def _raw(path, topic):
    from mcap.reader import make_reader
    with open(path, 'rb') as fh:
        return [m for _, ch, m in make_reader(fh).iter_messages(log_time_order=True)
                if ch.topic == topic]


def test_replay_refuses_a_damaged_log_and_unknown_topics(campaign, tmp_path):
    cut = tmp_path / 'batch_001.mcap'
    cut.write_bytes((campaign / 'batch_001.mcap').read_bytes()[:5000])
    rep = script('replay_mcap.py', cut, '--fast')
    assert rep.returncode == 1 and 'truncated' in rep.stderr and 'Traceback' not in rep.stderr
    rep = script('replay_mcap.py', campaign / 'batch_001.mcap', '--topics', '/nope')
    assert rep.returncode == 1 and 'topics not in the logs: /nope' in rep.stderr


# ------------------------------------------------------------------ offline estimation

def test_an_applied_proposal_missing_from_the_log_is_marked_and_the_batch_still_reads(
        campaign):
    """The MPC killed after the plant applied its input, before the learner heard the
    proposal: the batch reads with the applied input, that sample marked unrecorded."""
    from mlmpc_core.config import load_config
    from mlmpc_learner.log_tools import UNRECORDED, batch_from_log
    from mlmpc_ros import names
    cfg = load_config(campaign / 'config.yaml')
    log = read_batch_log(campaign / 'batch_002.mcap')
    data, results, _ = batch_from_log(log, cfg, 2)
    proposals = log['topics'][names.CONTROL_INPUT]['messages']
    log['topics'][names.CONTROL_INPUT]['messages'] = [
        p for p in proposals if p[2].sample != K - 1]
    assert len(log['topics'][names.CONTROL_INPUT]['messages']) == len(proposals) - 1
    data_cut, results_cut, _ = batch_from_log(log, cfg, 2)
    assert [r.status for r in results_cut[:-1]] == [r.status for r in results[:-1]]
    assert results[-1].status != UNRECORDED and results_cut[-1].status == UNRECORDED
    assert np.array_equal(results_cut[-1].u, data.u[-1]) and not results_cut[-1].fallback
    assert np.array_equal(data_cut.u, data.u) and np.array_equal(data_cut.y, data.y)


def test_estimate_from_logs_matches_live_and_pushes(campaign, tmp_path):
    est = tmp_path / 'est.json'
    rep = script('estimate_from_logs.py', campaign / 'batch_001.mcap',
                 campaign / 'batch_002.mcap', '--out', est)
    assert rep.returncode == 0, rep.stdout + rep.stderr
    rows = read_estimates(est)
    assert [(r['batch'], r['from_batch'], r['method']) for r in rows] == [(2, 1, 'm1'),
                                                                        (3, 2, 'm1')]
    for row in rows:
        live = live_model(campaign, row['batch'])
        np.testing.assert_allclose(row['theta_hat'], live.theta_hat, rtol=1e-12, atol=0)
        np.testing.assert_allclose(row['d_hat'], live.d_hat, rtol=1e-12, atol=1e-15)
    # another method on the same data, to npz
    rep = script('estimate_from_logs.py', campaign, '--method', 'm2', '--out',
                 tmp_path / 'm2.npz')
    assert rep.returncode == 0, rep.stderr
    m2 = read_estimates(tmp_path / 'm2.npz')
    assert [r['method'] for r in m2] == ['m2'] * 3 and m2[0]['d_hat'].shape == (K,)
    assert not np.array_equal(m2[0]['d_hat'], rows[0]['d_hat'])
    # push to a real MPC: it expects batch 1, the estimate is for batch 2 -> its reason
    with Children(tmp_path / 'logs') as children:
        children.start('mpc', node_argv('mpc', campaign / 'config.yaml', tmp_path, {}))
        rep = script('estimate_from_logs.py', campaign / 'batch_001.mcap', '--out',
                     tmp_path / 'one.json', '--push', '--timeout', 20)
        children.check_alive()
    assert 'push: model for batch 2: rejected: model is for batch 2, expected batch 1' \
        in rep.stdout, rep.stdout + rep.stderr
    assert rep.returncode == 1


@pytest.mark.parametrize('suffix', ['.json', '.npz'])
def test_estimates_keep_the_input_gain_and_feed_forward(tmp_path, suffix):
    """An Eq. 26 model's b_hat (alpha_Q) and an ILC model's u_ff survive write/read in
    both formats, row by row; a model without them reads back None."""
    from mlmpc_core.data import LpvModel
    from mlmpc_learner.log_tools import write_estimates
    rng = np.random.default_rng(3)
    gain = LpvModel(2, rng.random(K), rng.random(K), b_hat=0.02 + rng.random(K) * 1e-3)
    plain = LpvModel(3, rng.random(K), rng.random(K))
    ilc = LpvModel(4, rng.random(K), rng.random(K), u_ff=20.0 + rng.random(K))
    path = write_estimates(tmp_path / f'est{suffix}', [(gain, 1, 'a'), (plain, 2, 'b'),
                                                       (ilc, 3, 'c')], 'm1')
    rows = read_estimates(path)
    assert [r['batch'] for r in rows] == [2, 3, 4]
    np.testing.assert_array_equal(rows[0]['b_hat'], gain.b_hat)
    np.testing.assert_array_equal(rows[2]['u_ff'], ilc.u_ff)
    assert rows[0]['u_ff'] is None and rows[1]['b_hat'] is None and rows[1]['u_ff'] is None
    assert rows[2]['b_hat'] is None
    for row, model in zip(rows, (gain, plain, ilc)):
        np.testing.assert_array_equal(row['theta_hat'], model.theta_hat)
        np.testing.assert_array_equal(row['d_hat'], model.d_hat)


# ------------------------------------------------------------------------- inspection

def test_inspect_counts_equal_rosbags_and_error_norm_equals_summary(campaign, tmp_path):
    rep = script('inspect_logs.py', campaign, '--json', '--figures', tmp_path / 'fig')
    assert rep.returncode == 0, rep.stdout + rep.stderr
    text = rep.stdout[:rep.stdout.rindex(']') + 1]
    reports = {Path(r['path']).name: r for r in json.loads(text)}
    summary = {e['batch']: e for e in load_campaign(campaign, False)['batches']}
    for batch in BATCHES:
        name = f'batch_{batch:03d}.mcap'
        r = reports[name]
        assert r['status'] == 'complete' and r['batch'] == batch
        assert {t: v['count'] for t, v in r['topics'].items()} == \
            rosbags_counts(campaign / name)
        assert r['error_norm'] == pytest.approx(summary[batch]['error_norm'], rel=1e-12)
        assert r['sim_span_s'] == pytest.approx(8.0 * 60)
    for png in ('error_norm', 'theta_hat', 'tracking', 'd_hat'):
        assert (tmp_path / 'fig' / f'{png}.png').stat().st_size > 1000
    # without the config: counts yes, error_norm explained
    lone = tmp_path / 'lone'
    lone.mkdir()
    shutil.copy(campaign / 'batch_002.mcap', lone)
    rep = script('inspect_logs.py', lone)
    assert rep.returncode == 0 and 'error_norm: n/a: no config.yaml' in rep.stdout


def test_truncated_logs_are_reported_and_salvaged(campaign, tmp_path):
    good = (campaign / 'batch_002.mcap').read_bytes()
    n = len(good)
    original = rosbags_counts(campaign / 'batch_002.mcap')
    cuts = {'header': 12, 'p10': n // 10, 'p50': n // 2, 'p90': n * 9 // 10,
            'prefooter': n - 40}
    for label, size in cuts.items():
        path = tmp_path / f'batch_002_{label}.mcap'
        path.write_bytes(good[:size])
        rep = script('inspect_logs.py', path, '--config', campaign / 'config.yaml',
                     '--salvage')
        assert rep.returncode == 1, (label, rep.stdout, rep.stderr)
        assert 'Traceback' not in rep.stderr + rep.stdout
        assert 'INCOMPLETE' in rep.stdout and 'truncated' in rep.stdout, (label, rep.stdout)
        salvaged = tmp_path / f'batch_002_{label}.salvaged.mcap'
        if label in ('p50', 'p90', 'prefooter'):   # a complete chunk lies before the cut
            counts = rosbags_counts(salvaged)
            assert 0 < sum(counts.values()) <= sum(original.values()), label
            assert all(counts[t] <= original[t] for t in counts)
            md = read_batch_log(salvaged)['metadata']
            assert md['custom_data']['incomplete'] == 'true'
            assert md['custom_data']['salvaged_from'] == path.name
            again = script('inspect_logs.py', salvaged)
            assert again.returncode == 1 and 'SALVAGED' in again.stdout
        elif not salvaged.exists():
            assert 'nothing salvageable' in rep.stdout, (label, rep.stdout)
    # the 90 % cut only loses the summary: every message survives
    assert rosbags_counts(tmp_path / 'batch_002_p90.salvaged.mcap') == original


def test_corrupt_bytes_never_crash_the_tools(campaign, tmp_path):
    good = (campaign / 'batch_003.mcap').read_bytes()
    bad = tmp_path / 'batch_003.mcap'
    for pos in range(20, len(good) - 20, len(good) // 12):
        damaged = bytearray(good)
        damaged[pos:pos + 4] = b'\xff\x00\xfe\x01'
        bad.write_bytes(bytes(damaged))
        for tool, args in (('inspect_logs.py', ['--salvage']),
                           ('estimate_from_logs.py', ['--out', tmp_path / 'e.json'])):
            rep = script(tool, bad, *args)
            assert 'Traceback' not in rep.stderr + rep.stdout, (pos, tool, rep.stderr)
            assert rep.returncode in (0, 1), (pos, tool, rep.stderr)
            if rep.returncode == 1:
                assert rep.stdout.strip() or rep.stderr.strip()
        (tmp_path / 'batch_003.salvaged.mcap').unlink(missing_ok=True)
    bad.write_text('not an mcap file\n' * 10)
    rep = script('inspect_logs.py', bad)
    assert rep.returncode == 1 and 'not an MCAP file' in rep.stdout


KILLED_WRITER = '''
import sys, time
from mcap.reader import make_reader
from mlmpc_learner.bag import BatchLogWriter, parse_qos_metadata
src, dst = sys.argv[1], sys.argv[2]
with open(src, 'rb') as fh:
    reader = make_reader(fh)
    summary = reader.get_summary()
    msgs = [(ch.topic, m) for _, ch, m in reader.iter_messages(log_time_order=True)]
w = BatchLogWriter(dst, batch=2)
for ch in summary.channels.values():
    w.add_topic(ch.topic, summary.schemas[ch.schema_id].name,
                parse_qos_metadata(ch.metadata['offered_qos_profiles']))
for topic, m in msgs[:100]:   # killed mid-batch: 100 of 127 messages
    w.write(topic, m.data, m.log_time, m.publish_time)
print('ready', flush=True)
time.sleep(60)
'''


def test_killed_writer_loses_only_the_chunk_in_progress(campaign, tmp_path):
    final = tmp_path / 'batch_002.mcap'
    child = subprocess.Popen([sys.executable, '-c', KILLED_WRITER,
                              str(campaign / 'batch_002.mcap'), str(final)],
                             stdout=subprocess.PIPE, text=True)
    try:
        assert child.stdout.readline().strip() == 'ready'
    finally:
        child.send_signal(signal.SIGKILL)
        child.wait(10)
    tmp = tmp_path / 'batch_002.mcap.tmp'
    assert not final.exists() and tmp.stat().st_size > 0
    rep = script('inspect_logs.py', tmp_path, '--salvage')
    assert rep.returncode == 1 and 'its writer never finished' in rep.stdout, rep.stdout
    counts = rosbags_counts(tmp_path / 'batch_002.salvaged.mcap')
    assert 0 < sum(counts.values()) <= 100
