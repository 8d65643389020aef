"""Batch logs: one MCAP file per batch as rosbag2 (Jazzy) writes it, read back bit-exact
by our reader, by rosbags (an independent implementation) and by mcap's own reader; a
writer that dies mid-batch never leaves a file under the final name.

One file over 400 lines: the tests of one subject, sharing its helpers and fixtures.
"""
import json
import math
import os
import shutil
import signal
import struct
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
import yaml

import rclpy  # (no skip: a suite without ROS must fail, not pass)
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message

from mlmpc_interfaces.msg import BatchEvent, ControlInput, Measurement
from mlmpc_learner.bag import (
    BatchLogError, BatchLogWriter, message_definition, qos_metadata, qos_profile_dict,
    read_batch_log, salvage_log, scan_mcap, type_hash)

MEAS, CTRL, EVENT = '/plant/measurement', '/controller/input', '/plant/batch_event'
TYPES = {MEAS: 'mlmpc_interfaces/msg/Measurement', CTRL: 'mlmpc_interfaces/msg/ControlInput',
         EVENT: 'mlmpc_interfaces/msg/BatchEvent'}
QOS = {MEAS: {'history': 'keep_last', 'depth': 50, 'reliability': 'reliable',
              'durability': 'volatile'},
       CTRL: {'history': 'keep_last', 'depth': 1, 'reliability': 'best_effort',
              'durability': 'volatile'},
       EVENT: {'history': 'keep_all', 'depth': 0, 'reliability': 'reliable',
               'durability': 'transient_local'}}
# BatchEvent's free-text field (the interface is still evolving: find it by its type).
TEXT_FIELD = next(n for n, t in BatchEvent.get_fields_and_field_types().items() if t == 'string')
K = 300
T0 = 1_700_000_000_000_000_000   # ns; large, so int64 / uint64 handling is exercised
DT = 1_000_000
# Values whose bits are easy to get wrong: signed zero, subnormals, extremes, NaN, inf.
SPECIAL = [-0.0, 5e-324, 2.2250738585072014e-308, 1.7976931348623157e308, math.inf,
           -math.inf, math.nan, 0.1 + 0.2, -1.0 / 3.0]


def bits(x):
    return struct.pack('<d', x)


def stamp(ns):
    return divmod(ns, 1_000_000_000)


def meas_values(k):
    t = k * 0.2 + math.pi * 1e-9
    y = [300.0 + math.sin(k) / 7.0]
    x = [y[0], SPECIAL[k % len(SPECIAL)], math.e ** (-k / 97.0)]
    return t, y, x


def ctrl_values(k):
    return [295.0 + math.cos(k) / 3.0, SPECIAL[(k + 3) % len(SPECIAL)]], 1234.5 + k / 1024.0


def build_messages(batch):
    """(topic, log_time, publish_time, cdr) in log-time order, like a recorded batch."""
    out = []
    ev = BatchEvent(batch=batch, event=BatchEvent.START, n_samples=K, missed_samples=0,
                    **{TEXT_FIELD: '{"note": "Kühlung ±2 K"}'})
    ev.header.stamp.sec, ev.header.stamp.nanosec = stamp(T0)
    out.append((EVENT, T0, T0 - 7, serialize_message(ev)))
    for k in range(K):
        tk = T0 + 10 + k * DT
        t, y, x = meas_values(k)
        # u_applied filled: rclpy's serialize_message pads an empty float64[] with bytes
        # a strict reader (rosbags) refuses; what DDS delivers to the recorder is exact
        m = Measurement(batch=batch, sample=k, t=t, y=y, x=x, u_applied=[1.0],
                        input_status=Measurement.INPUT_FRESH)
        m.header.stamp.sec, m.header.stamp.nanosec = stamp(tk)
        m.header.frame_id = 'reactor'
        out.append((MEAS, tk, tk - 100, serialize_message(m)))
        u, solve_us = ctrl_values(k)
        c = ControlInput(batch=batch, sample=k, u=u, fallback=(k % 50 == 49),
                         status='fallback:max_iter' if k % 50 == 49 else 'solved',
                         solve_us=solve_us)
        c.header.stamp.sec, c.header.stamp.nanosec = stamp(tk + 300_000)
        c.measurement_stamp.sec, c.measurement_stamp.nanosec = stamp(tk)
        out.append((CTRL, tk + 300_000, tk + 299_000, serialize_message(c)))
    end = T0 + 10 + K * DT
    ev = BatchEvent(batch=batch, event=BatchEvent.END, n_samples=K, missed_samples=2,
                    **{TEXT_FIELD: '{}'})
    ev.header.stamp.sec, ev.header.stamp.nanosec = stamp(end)
    out.append((EVENT, end, end, serialize_message(ev)))
    return out


@pytest.fixture(scope='module')
def batch_log(tmp_path_factory):
    path = tmp_path_factory.mktemp('log') / 'batch_0007.mcap'
    msgs = build_messages(7)
    with BatchLogWriter(path, batch=7, custom_data={'method': 'm2'}) as w:
        for topic in (MEAS, CTRL, EVENT):
            w.add_topic(topic, TYPES[topic], QOS[topic])
        for topic, log_t, pub_t, data in msgs:
            w.write(topic, data, log_t, pub_t)
    return path, msgs


def check_measurement(m, k, batch=7):
    t, y, x = meas_values(k)
    assert (m.batch, m.sample) == (batch, k)
    assert bits(m.t) == bits(t)
    assert [bits(v) for v in m.y] == [bits(v) for v in y]
    assert [bits(v) for v in m.x] == [bits(v) for v in x]
    assert m.header.frame_id == 'reactor'
    assert (m.header.stamp.sec, m.header.stamp.nanosec) == stamp(T0 + 10 + k * DT)


def check_control(c, k):
    u, solve_us = ctrl_values(k)
    assert [bits(v) for v in c.u] == [bits(v) for v in u]
    assert bits(c.solve_us) == bits(solve_us)
    assert bool(c.fallback) == (k % 50 == 49)
    assert c.status == ('fallback:max_iter' if k % 50 == 49 else 'solved')
    assert (c.measurement_stamp.sec, c.measurement_stamp.nanosec) == stamp(T0 + 10 + k * DT)


# ----------------------------------------------------------------- definitions, QoS

def test_definition_appends_each_nested_type_once_like_rosbag2():
    from ament_index_python.packages import get_package_share_directory
    text = message_definition('mlmpc_interfaces/msg/ControlInput')
    own = (Path(get_package_share_directory('mlmpc_interfaces'))
           / 'msg' / 'ControlInput.msg').read_text()
    sep = '\n' + '=' * 80 + '\n'
    blocks = text.split(sep)
    assert blocks[0] == own
    # rosbag2 keeps dependencies in a std::set: sorted, depth first, each once.
    assert [b.split('\n', 1)[0] for b in blocks[1:]] == [
        'MSG: builtin_interfaces/Time', 'MSG: std_msgs/Header']
    assert message_definition('mlmpc_interfaces/ControlInput') == text   # pkg/Name form too


def test_definition_parses_arrays_bounds_constants_and_same_package(tmp_path, monkeypatch):
    # A throwaway ament prefix: a package whose types reference each other unqualified.
    pkg = 'batchlog_defs_test_msgs'
    (tmp_path / 'share/ament_index/resource_index/packages').mkdir(parents=True)
    (tmp_path / f'share/ament_index/resource_index/packages/{pkg}').write_text('')
    msg = tmp_path / f'share/{pkg}/msg'
    msg.mkdir(parents=True)
    (msg / 'Outer.msg').write_text(textwrap.dedent('''\
        # Inner is in this package; Leaf[<=3] is bounded.
        uint8 MODE_A=1
        string NAME="x"
        string<=8 label
        Inner[2] pair
        Leaf[<=3] leaves   # Leaf again below: appended once
        float64[] values
        string<=5[<=4] tags
        builtin_interfaces/Time stamp
        '''))
    (msg / 'Inner.msg').write_text('Leaf leaf\nint32[3] n\n')
    (msg / 'Leaf.msg').write_text('float64 v\n')
    monkeypatch.setenv('AMENT_PREFIX_PATH',
                       f"{tmp_path}{os.pathsep}{os.environ['AMENT_PREFIX_PATH']}")
    text = message_definition(f'{pkg}/msg/Outer')
    heads = [line for line in text.splitlines() if line.startswith('MSG: ')]
    assert heads == [f'MSG: {pkg}/Inner', f'MSG: {pkg}/Leaf', 'MSG: builtin_interfaces/Time']
    assert text.count('float64 v\n') == 1

    # rosbags builds the same type tree from it (an independent .msg parser).
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore
    store = get_typestore(Stores.EMPTY)
    store.register(get_types_from_msg(text, f'{pkg}/msg/Outer'))
    assert {f'{pkg}/msg/Inner', f'{pkg}/msg/Leaf'} <= set(store.fielddefs)

    with pytest.raises(BatchLogError, match='NoSuch'):
        message_definition(f'{pkg}/msg/NoSuch')

    # A .msg edited after the last build (its .json type description is the build's).
    (msg / 'Stale.msg').write_text('uint8 A=1\nint32 renamed  # was: count\n')
    (msg / 'Stale.json').write_text(json.dumps({'type_description_msg': {'type_description': {
        'type_name': f'{pkg}/msg/Stale', 'fields': [{'name': 'count'}]}}}))
    with pytest.raises(BatchLogError, match='rebuild'):
        message_definition(f'{pkg}/msg/Stale')
    (msg / 'Fresh.msg').write_text('uint8 A = 1\nint32 count 7  # default 7\n')
    (msg / 'Fresh.json').write_text((msg / 'Stale.json').read_text())
    assert message_definition(f'{pkg}/msg/Fresh').startswith('uint8 A = 1')


def test_qos_metadata_is_rosbag2_v9_yaml():
    text = qos_metadata({'depth': 5, 'reliability': 'best_effort',
                         'deadline': {'sec': 1, 'nsec': 5}})
    assert text.startswith('- history: keep_last\n  depth: 5\n  reliability: best_effort\n')
    assert not text.endswith('\n')   # yaml-cpp's Dump has no trailing newline
    (prof,) = yaml.safe_load(text)
    assert list(prof) == ['history', 'depth', 'reliability', 'durability', 'deadline',
                          'lifespan', 'liveliness', 'liveliness_lease_duration',
                          'avoid_ros_namespace_conventions']
    assert prof['deadline'] == {'sec': 1, 'nsec': 5}
    assert prof['lifespan'] == {'sec': 9223372036, 'nsec': 854775807}
    # Unset policies: what rosbag2 records for a default Fast DDS publisher.
    assert (prof['durability'], prof['liveliness'], prof['avoid_ros_namespace_conventions']) == (
        'volatile', 'automatic', False)

    # The node's real rclpy profiles give the same as names or rmw ints.
    real = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=3,
                      reliability=ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)
    d = qos_profile_dict(real)
    assert (d['history'], d['depth'], d['reliability'], d['durability']) == (
        'keep_last', 3, 'best_effort', 'transient_local')
    assert qos_profile_dict({'history': 1, 'depth': 3, 'reliability': 2, 'durability': 1,
                             'deadline': 0, 'lifespan': 0, 'liveliness': 0,
                             'liveliness_lease_duration': 0}) == d
    with pytest.raises(ValueError, match='reliability'):
        qos_profile_dict({'reliability': 'sometimes'})
    with pytest.raises(ValueError, match='unknown keys'):
        qos_profile_dict({'dept': 3})


# --------------------------------------------------------------------- round trips

def test_finished_log_replaces_tmp(batch_log):
    path, _ = batch_log
    assert path.is_file()
    assert list(path.parent.iterdir()) == [path]


def test_read_back_counts_order_and_bits(batch_log):
    path, msgs = batch_log
    log = read_batch_log(path)
    topics = log['topics']
    assert {t: v['type'] for t, v in topics.items()} == TYPES
    for topic in TYPES:
        expected = [(lt, pt) for tp, lt, pt, _ in msgs if tp == topic]
        assert [(lt, pt) for lt, pt, _ in topics[topic]['messages']] == expected
    for k, (_, _, m) in enumerate(topics[MEAS]['messages']):
        check_measurement(m, k)
    for k, (_, _, c) in enumerate(topics[CTRL]['messages']):
        check_control(c, k)
    start, end = (m for _, _, m in topics[EVENT]['messages'])
    assert (start.event, end.event, end.missed_samples) == (BatchEvent.START, BatchEvent.END, 2)
    assert getattr(start, TEXT_FIELD) == '{"note": "Kühlung ±2 K"}'

    md = log['metadata']
    # rosbag2_storage yaml.hpp BagMetadata encode: same keys, same order.
    assert list(md) == ['version', 'storage_identifier', 'duration', 'starting_time',
                        'message_count', 'topics_with_message_count', 'compression_format',
                        'compression_mode', 'relative_file_paths', 'files', 'custom_data',
                        'ros_distro']
    assert (md['version'], md['storage_identifier'], md['message_count']) == (
        9, 'mcap', len(msgs))
    assert md['starting_time'] == {'nanoseconds_since_epoch': T0}
    assert md['duration'] == {'nanoseconds': max(m[1] for m in msgs) - T0}
    assert md['relative_file_paths'] == [path.name]
    assert md['files'][0]['path'] == path.name
    assert md['custom_data'] == {'batch': '7', 'method': 'm2'}
    by_topic = {t['topic_metadata']['name']: t for t in md['topics_with_message_count']}
    assert by_topic[MEAS]['message_count'] == K
    assert by_topic[EVENT]['message_count'] == 2
    tm = by_topic[EVENT]['topic_metadata']
    assert (tm['type'], tm['serialization_format']) == (TYPES[EVENT], 'cdr')
    assert tm['offered_qos_profiles'][0]['durability'] == 'transient_local'   # v9: a list
    assert tm['type_description_hash'].startswith('RIHS01_')


def test_rosbags_reads_the_file_and_agrees_on_types_and_values(batch_log, tmp_path):
    from rosbags.highlevel import AnyReader
    from rosbags.interfaces import QosDurability, QosReliability
    path, msgs = batch_log
    # As a raw .mcap file, and as a rosbag2 bag directory whose metadata.yaml is the
    # file's own rosbag2 record (what `ros2 bag reindex` would regenerate).
    bag = tmp_path / 'bag'
    bag.mkdir()
    shutil.copy(path, bag / path.name)
    md = read_batch_log(path)['metadata']
    (bag / 'metadata.yaml').write_text(yaml.safe_dump({'rosbag2_bagfile_information': md}))
    for source in (path, bag):
        with AnyReader([source]) as reader:
            conns = {c.topic: c for c in reader.connections}
            assert {t: c.msgtype for t, c in conns.items()} == TYPES
            assert {t: c.msgcount for t, c in conns.items()} == {MEAS: K, CTRL: K, EVENT: 2}
            qos = conns[CTRL].ext.offered_qos_profiles[0]
            assert qos.reliability == QosReliability.BEST_EFFORT and qos.depth == 1
            assert (conns[EVENT].ext.offered_qos_profiles[0].durability
                    == QosDurability.TRANSIENT_LOCAL)
            # rosbags hashes the types it built from our schema text: must equal rosidl's.
            for name in TYPES.values():
                assert reader.typestore.hash_rihs01(name) == type_hash(name)
            seen = {MEAS: 0, CTRL: 0, EVENT: 0}
            for conn, log_time, raw in reader.messages():
                m = reader.deserialize(raw, conn.msgtype)
                k = seen[conn.topic]
                seen[conn.topic] += 1
                if conn.topic == MEAS:
                    check_measurement(m, k)
                elif conn.topic == CTRL:
                    check_control(m, k)
            assert seen == {MEAS: K, CTRL: K, EVENT: 2}


def test_mcap_summary_has_ros2_layout(batch_log):
    from mcap.reader import make_reader
    path, msgs = batch_log
    with open(path, 'rb') as f:
        reader = make_reader(f, validate_crcs=True)
        header = reader.get_header()
        summary = reader.get_summary()
        records = [r for r in reader.iter_metadata() if r.name == 'rosbag2']
    assert header.profile == 'ros2' and 'mlmpc_learner' in header.library
    assert summary.statistics.message_count == len(msgs)
    assert [i.name for i in summary.metadata_indexes] == ['rosbag2']
    assert len(records) == 1 and 'serialized_metadata' in records[0].metadata
    for channel in summary.channels.values():
        schema = summary.schemas[channel.schema_id]
        assert (schema.name, schema.encoding, channel.message_encoding) == (
            TYPES[channel.topic], 'ros2msg', 'cdr')
        assert schema.data.decode() == message_definition(schema.name)
        assert channel.metadata['offered_qos_profiles'] == qos_metadata(QOS[channel.topic])
        assert channel.metadata['topic_type_hash'] == type_hash(schema.name)


# ------------------------------------------------------------ crashes and damage

CHILD = '''
import sys, time
from mlmpc_learner.bag import BatchLogWriter
assert 'rclpy' not in sys.modules   # the module must stay usable without ROS
w = BatchLogWriter(sys.argv[1], batch=3, chunk_size=2048, compression='none')
w.add_topic('/plant/measurement', 'mlmpc_interfaces/msg/Measurement', {'depth': 10})
data = bytes.fromhex(sys.argv[2])
for k in range(200):
    w.write('/plant/measurement', data, 1000 + k)
print('ready', flush=True)
time.sleep(60)
'''


def test_killed_writer_leaves_only_tmp(tmp_path, batch_log):
    final = tmp_path / 'batch_0003.mcap'
    data = build_messages(3)[1][3]
    child = subprocess.Popen(
        [sys.executable, '-c', CHILD, str(final), data.hex()], stdout=subprocess.PIPE, text=True)
    try:
        assert child.stdout.readline().strip() == 'ready'
    finally:
        child.send_signal(signal.SIGKILL)
        child.wait(timeout=10)
    tmp = tmp_path / 'batch_0003.mcap.tmp'
    assert sorted(p.name for p in tmp_path.iterdir()) == [tmp.name]
    assert tmp.stat().st_size > 2048   # full chunks did reach the disk

    with pytest.raises(BatchLogError, match='no such batch log.*never finished'):
        read_batch_log(final)
    cut = tmp_path / 'cut.mcap'
    shutil.copy(tmp, cut)
    with pytest.raises(BatchLogError, match=r'cut\.mcap: truncated'):
        read_batch_log(cut)


def test_damaged_files_raise_batch_log_error_only(batch_log, tmp_path):
    path, msgs = batch_log
    good = path.read_bytes()
    bad = tmp_path / 'bad.mcap'
    cuts = sorted({0, 1, 8, 9, 100, len(good) // 2, len(good) - 38, len(good) - 9,
                   len(good) - 1} | set(range(0, len(good), max(1, len(good) // 25))))
    for n in cuts:
        bad.write_bytes(good[:n])
        with pytest.raises(BatchLogError, match='bad.mcap'):
            read_batch_log(bad)
    bad.write_text('not an mcap file, just text\n' * 5)
    with pytest.raises(BatchLogError, match='not an MCAP file'):
        read_batch_log(bad)
    # Flipped bytes: either detected (CRC, decompression, framing) as BatchLogError or,
    # where a byte is not covered by a check, the data read must still be right.
    for pos in range(40, len(good) - 40, max(1, len(good) // 40)):
        damaged = bytearray(good)
        damaged[pos] ^= 0xFF
        bad.write_bytes(bytes(damaged))
        try:
            log = read_batch_log(bad)
        except BatchLogError:
            continue
        assert sum(len(t['messages']) for t in log['topics'].values()) == len(msgs)
        for k, (_, _, m) in enumerate(log['topics'][MEAS]['messages']):
            check_measurement(m, k)


def test_writer_refuses_misuse_and_abort_keeps_final_name_free(tmp_path):
    path = tmp_path / 'b.mcap'
    w = BatchLogWriter(path, batch=1)
    w.add_topic(MEAS, TYPES[MEAS], QOS[MEAS])
    assert w.add_topic(MEAS, TYPES[MEAS], QOS[MEAS]) == w.add_topic(MEAS, TYPES[MEAS],
                                                                    QOS[MEAS])
    with pytest.raises(BatchLogError, match='already registered'):
        w.add_topic(MEAS, TYPES[CTRL], QOS[MEAS])
    with pytest.raises(BatchLogError, match='unknown topic'):
        w.write('/nope', b'\x00\x01\x00\x00', 1)
    w.write(MEAS, build_messages(1)[1][3], 5)
    w.abort()
    with pytest.raises(BatchLogError, match='aborted'):
        w.write(MEAS, b'', 6)
    assert not path.exists() and (tmp_path / 'b.mcap.tmp').exists()

    # An exception inside the with-block aborts too.
    with pytest.raises(RuntimeError):
        with BatchLogWriter(tmp_path / 'c.mcap', batch=2) as w2:
            w2.add_topic(MEAS, TYPES[MEAS])
            raise RuntimeError('node died')
    assert not (tmp_path / 'c.mcap').exists()

    # An empty batch is still a valid log.
    with BatchLogWriter(tmp_path / 'd.mcap', batch=4) as w3:
        w3.add_topic(MEAS, TYPES[MEAS])
    log = read_batch_log(tmp_path / 'd.mcap')
    assert log['topics'] == {MEAS: {'type': TYPES[MEAS], 'messages': []}}
    assert log['metadata']['message_count'] == 0


# ------------------------------------------------- clean stop, scan of damaged files

def write_log(path, batch=5, chunk_size=2048, compression='zstd'):
    """A log of build_messages(batch) in small chunks; (messages, chunk index records)."""
    from mcap.reader import make_reader
    msgs = build_messages(batch)
    with BatchLogWriter(path, batch=batch, chunk_size=chunk_size,
                        compression=compression) as w:
        for topic in (MEAS, CTRL, EVENT):
            w.add_topic(topic, TYPES[topic], QOS[topic])
        for topic, log_t, pub_t, data in msgs:
            w.write(topic, data, log_t, pub_t)
    with open(path, 'rb') as f:
        chunks = sorted(make_reader(f).get_summary().chunk_indexes,
                        key=lambda c: c.chunk_start_offset)
    assert len(chunks) > 5
    return msgs, chunks


def scanned(res):
    topic = {cid: ch[0] for cid, ch in res.channels.items()}
    return [(topic[cid], lt, pt, data) for cid, lt, pt, data in res.messages]


def in_chunks(msgs, chunks):
    """The messages (written in log-time order) that ``chunks`` hold."""
    last = max((c.message_end_time for c in chunks), default=-1)
    return [m for m in msgs if m[1] <= last]


def test_close_incomplete_keeps_every_message_under_the_tmp_name(tmp_path):
    from rosbags.highlevel import AnyReader
    path = tmp_path / 'batch_0005.mcap'
    msgs = build_messages(5)[:333]   # stopped mid-batch, inside a chunk
    w = BatchLogWriter(path, batch=5, chunk_size=2048)
    for topic in (MEAS, CTRL, EVENT):
        w.add_topic(topic, TYPES[topic], QOS[topic])
    for topic, log_t, pub_t, data in msgs:
        w.write(topic, data, log_t, pub_t)
    tmp = w.close_incomplete('SIGTERM')
    assert tmp == w.tmp_path and w.close_incomplete('again') == tmp
    assert sorted(p.name for p in tmp_path.iterdir()) == [tmp.name]   # never the final name
    with pytest.raises(BatchLogError, match='already incomplete'):
        w.close()

    log = read_batch_log(tmp)
    got = [(t, lt, pt) for t, v in log['topics'].items() for lt, pt, _ in v['messages']]
    assert sorted(got, key=lambda m: m[1]) == [m[:3] for m in msgs]
    assert log['metadata']['message_count'] == len(msgs)
    custom = log['metadata']['custom_data']
    assert (custom['incomplete'], custom['incomplete_reason']) == ('true', 'SIGTERM')
    assert log['metadata']['relative_file_paths'] == [tmp.name]
    for k, (_, _, m) in enumerate(log['topics'][MEAS]['messages']):
        check_measurement(m, k, batch=5)
    assert scan_mcap(tmp).complete

    # rosbags picks the storage by the suffix: the same bytes under a .mcap name.
    alias = tmp_path / 'alias' / 'incomplete.mcap'
    alias.parent.mkdir()
    shutil.copy(tmp, alias)
    counts = {}
    with AnyReader([alias]) as reader:
        for conn, log_time, raw in reader.messages():
            counts[conn.topic] = counts.get(conn.topic, 0) + 1
            if conn.topic == CTRL:
                check_control(reader.deserialize(raw, conn.msgtype), counts[CTRL] - 1)
    assert counts == {t: sum(1 for m in msgs if m[0] == t) for t in TYPES}

    # An exception inside the with-block finishes the file the same way.
    with pytest.raises(RuntimeError):
        with BatchLogWriter(tmp_path / 'e.mcap', batch=6, chunk_size=2048) as w2:
            w2.add_topic(MEAS, TYPES[MEAS], QOS[MEAS])
            for topic, log_t, pub_t, data in msgs:
                if topic == MEAS:
                    w2.write(topic, data, log_t, pub_t)
            raise RuntimeError('node died')
    log = read_batch_log(tmp_path / 'e.mcap.tmp')
    assert len(log['topics'][MEAS]['messages']) == sum(1 for m in msgs if m[0] == MEAS)
    assert log['metadata']['custom_data']['incomplete_reason'] == 'RuntimeError: node died'
    assert not (tmp_path / 'e.mcap').exists()


def test_scan_of_a_cut_file_keeps_exactly_the_complete_chunks(tmp_path):
    path = tmp_path / 'batch_0005.mcap'
    msgs, chunks = write_log(path)
    good = path.read_bytes()
    whole = scan_mcap(path)
    assert whole.complete and whole.reason == '' and whole.chunks == len(chunks)
    assert scanned(whole) == msgs
    ends = [c.chunk_start_offset + c.chunk_length for c in chunks]
    cuts = sorted({0, 3, 8, 9, 20} | set(range(0, len(good), 151))
                  | {e + d for e in ends for d in (-1, 0, 1)} | {len(good) - 1})
    cut = tmp_path / 'cut.mcap'
    for n in cuts:
        cut.write_bytes(good[:n])
        res = scan_mcap(cut)
        done = [c for c, e in zip(chunks, ends) if e <= n]
        assert not res.complete and res.reason, n
        assert not res.reason.startswith(('corrupt', 'not an MCAP')), (n, res.reason)
        assert res.chunks == len(done), (n, res.reason)
        assert scanned(res) == in_chunks(msgs, done), (n, res.reason)
        assert res.stop_offset <= n
        if done:
            assert res.stop_offset >= max(e for e in ends if e <= n)
        if n in ends or n == len(good) - 1:   # salvage is slower: at the chunk ends
            out = salvage_log(cut)
            assert out['messages'] == len(in_chunks(msgs, done))
            log = read_batch_log(out['out'])
            assert log['metadata']['message_count'] == out['messages']
            assert log['metadata']['custom_data']['salvaged_from'] == 'cut.mcap'
            out['out'].unlink()
        elif not done:
            with pytest.raises(BatchLogError, match='nothing salvageable'):
                salvage_log(cut)


@pytest.mark.parametrize('compression', ['none', 'zstd'])
def test_scan_stops_at_a_flipped_byte_in_a_chunk(tmp_path, compression):
    path = tmp_path / 'batch_0005.mcap'
    msgs, chunks = write_log(path, compression=compression)
    good = path.read_bytes()
    bad = tmp_path / 'bad.mcap'
    hit = chunks[3]
    for pos in (hit.chunk_start_offset + hit.chunk_length // 2,
                hit.chunk_start_offset + hit.chunk_length - 1):
        damaged = bytearray(good)
        damaged[pos] ^= 0x5A
        bad.write_bytes(bytes(damaged))
        res = scan_mcap(bad)
        assert not res.complete and res.reason.startswith('corrupt'), res.reason
        if compression == 'none':   # zstd may fail to decompress before the CRC check
            assert 'crc' in res.reason.lower(), res.reason
        assert f'Chunk record at byte {hit.chunk_start_offset}' in res.reason, res.reason
        assert res.stop_offset == hit.chunk_start_offset
        assert res.chunks == 3 and scanned(res) == in_chunks(msgs, chunks[:3])
    # A damaged opcode: StreamReader would skip the record; the scan stops there.
    damaged = bytearray(good)
    damaged[hit.chunk_start_offset] = 0xF9
    bad.write_bytes(bytes(damaged))
    res = scan_mcap(bad)
    assert 'unknown record opcode 0xf9' in res.reason and res.reason.startswith('corrupt')
    assert res.stop_offset == hit.chunk_start_offset
    assert scanned(res) == in_chunks(msgs, chunks[:3])
