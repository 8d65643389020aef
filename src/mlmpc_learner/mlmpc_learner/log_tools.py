"""Batch logs after the fact: inspection, salvage of damaged files, offline re-estimation.

No rclpy (like batch_log): the scripts and tests use it without a ROS context.

* :func:`scan_mcap` walks an MCAP file record by record (magic, header, then opcode +
  length records) and keeps what is intact up to the first cut or corrupt record:
  schemas, channels and the messages of every complete chunk whose CRC matches.
* :func:`salvage_log` writes those messages to ``<name>.salvaged.mcap`` with
  :class:`BatchLogWriter`, so the result is a normal finished batch log whose rosbag2
  metadata ``custom_data`` says ``incomplete: 'true'``.
* :func:`inspect_log` reports topics, types, counts, duration, error_norm, completeness.
* :func:`estimate_from_log` runs an estimator on a finished log, with the model the batch
  ran on as recorded in it (the /learner/model message of that batch).
"""
from __future__ import annotations

import json
import re
import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mlmpc_core.campaign import batch_data
from mlmpc_core.config import n_samples
from mlmpc_core.data import LpvModel
from mlmpc_core.reference import reference_trajectory
from mlmpc_core.summary import batch_entry, control_stats
from mlmpc_interfaces.msg import BatchEvent
from mlmpc_learner.batch_log import BatchLogError, BatchLogWriter, parse_qos_metadata, \
    read_batch_log
from mlmpc_ros import names
from mlmpc_ros.convert import control_from_msg, measurement_from_msg, model_from_msg

__all__ = ['PASSIVE_FRAME', 'ScanResult', 'scan_mcap', 'salvage_log', 'salvaged_path',
           'inspect_log', 'batch_from_log', 'model_from_log', 'log_batch',
           'estimate_from_log', 'write_estimates', 'read_estimates', 'find_config',
           'log_paths', 'figures_from_logs']

# header.frame_id of what a passive learner publishes (its re-estimates and events), so
# that it, and anyone reading a log, can tell them from the live learner's messages.
PASSIVE_FRAME = 'learner/passive'

_MAGIC = b'\x89MCAP0\r\n'
_OPNAMES = {0x01: 'Header', 0x02: 'Footer', 0x03: 'Schema', 0x04: 'Channel',
            0x05: 'Message', 0x06: 'Chunk', 0x07: 'MessageIndex', 0x08: 'ChunkIndex',
            0x09: 'Attachment', 0x0A: 'AttachmentIndex', 0x0B: 'Statistics',
            0x0C: 'Metadata', 0x0D: 'MetadataIndex', 0x0E: 'SummaryOffset', 0x0F: 'DataEnd'}
_BATCH_IN_NAME = re.compile(r'batch_(\d+)')


# ------------------------------------------------------------------------------- scan

class _Bad(Exception):
    """A record that is cut short or does not parse; the message says which and where."""


class _Buf:
    """Little-endian MCAP primitives over one record's content, with bounds checks."""

    def __init__(self, data: memoryview, what: str):
        self.d, self.p, self.what = data, 0, what

    def take(self, n: int) -> memoryview:
        if n < 0 or self.p + n > len(self.d):
            raise _Bad(f'{self.what}: field runs past the record end')
        out = self.d[self.p:self.p + n]
        self.p += n
        return out

    def u16(self):
        return struct.unpack('<H', self.take(2))[0]

    def u32(self):
        return struct.unpack('<I', self.take(4))[0]

    def u64(self):
        return struct.unpack('<Q', self.take(8))[0]

    def string(self) -> str:
        try:
            return bytes(self.take(self.u32())).decode('utf-8')
        except UnicodeDecodeError:
            raise _Bad(f'{self.what}: string is not UTF-8') from None

    def str_map(self) -> dict:
        sub = _Buf(self.take(self.u32()), self.what)
        out = {}
        while sub.p < len(sub.d):
            key = sub.string()
            out[key] = sub.string()
        return out

    def rest(self) -> bytes:
        return bytes(self.take(len(self.d) - self.p))


@dataclass
class ScanResult:
    path: Path
    size: int
    complete: bool = False          # the footer and closing magic were reached
    stop_offset: int = 0            # first byte not accepted
    reason: str = ''                # why the scan stopped early ('' if complete)
    profile: str = ''
    schemas: dict = field(default_factory=dict)    # id -> (name, encoding, text)
    channels: dict = field(default_factory=dict)   # id -> (topic, schema_id, encoding, metadata)
    messages: list = field(default_factory=list)   # (channel_id, log_time, publish_time, data)
    chunks: int = 0                 # complete chunks whose messages were kept
    metadata: dict = field(default_factory=dict)   # metadata record name -> dict

    def counts(self) -> dict:
        out = {ch[0]: 0 for ch in self.channels.values()}
        for cid, *_ in self.messages:
            out[self.channels[cid][0]] += 1
        return out


def _decompress(compression: str, data: bytes, size: int) -> bytes:
    if compression == '':
        return data
    if compression == 'zstd':
        import zstandard
        return zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
    if compression == 'lz4':
        import lz4.frame
        return lz4.frame.decompress(data)
    raise _Bad(f'unknown chunk compression {compression!r}')


def _record(res: ScanResult, op: int, body: memoryview, where: str, sink: list) -> None:
    """Apply one Schema / Channel / Message record; other kinds are only checked by framing."""
    b = _Buf(body, where)
    if op == 0x03:
        sid, name, enc = b.u16(), b.string(), b.string()
        data = bytes(b.take(b.u32()))
        res.schemas[sid] = (name, enc, data.decode('utf-8', errors='replace'))
    elif op == 0x04:
        cid, sid, topic, enc = b.u16(), b.u16(), b.string(), b.string()
        res.channels[cid] = (topic, sid, enc, b.str_map())
    elif op == 0x05:
        cid, _seq, log_time, pub_time = b.u16(), b.u32(), b.u64(), b.u64()
        if cid not in res.channels:
            raise _Bad(f'{where}: message on unknown channel {cid}')
        sink.append((cid, log_time, pub_time, b.rest()))


def _chunk(res: ScanResult, body: memoryview, where: str) -> list:
    b = _Buf(body, where)
    b.u64(), b.u64()                      # message start / end time
    size, crc, compression = b.u64(), b.u32(), b.string()
    payload = bytes(b.take(b.u64()))
    try:
        records = _decompress(compression, payload, size)
    except _Bad:
        raise
    except Exception as exc:              # zstd/lz4 errors on damaged bytes
        raise _Bad(f'{where}: cannot decompress ({exc})') from None
    if len(records) != size:
        raise _Bad(f'{where}: {len(records)} bytes after decompression, header says {size}')
    if crc and zlib.crc32(records) != crc:
        raise _Bad(f'{where}: CRC mismatch')
    inner, pos, msgs = memoryview(records), 0, []
    while pos < len(inner):
        if len(inner) - pos < 9:
            raise _Bad(f'{where}: record header cut inside the chunk')
        op = inner[pos]
        length = struct.unpack_from('<Q', inner, pos + 1)[0]
        if pos + 9 + length > len(inner):
            raise _Bad(f'{where}: inner record runs past the chunk')
        _record(res, op, inner[pos + 9:pos + 9 + length], where, msgs)
        pos += 9 + length
    return msgs


def scan_mcap(path) -> ScanResult:
    """Read ``path`` record by record and keep everything intact before the first damage.

    Never raises on damaged content: ``complete`` / ``reason`` / ``stop_offset`` say
    what was found. (OSError on an unreadable path is the caller's.)
    """
    path = Path(path)
    data = path.read_bytes()
    res = ScanResult(path=path, size=len(data))
    view = memoryview(data)
    if len(data) < len(_MAGIC) or data[:len(_MAGIC)] != _MAGIC:
        res.reason = ('empty file' if not data else
                      'cut inside the MCAP magic' if _MAGIC.startswith(data) else
                      'not an MCAP file (bad magic bytes)')
        return res
    pos = len(_MAGIC)
    first = True
    while True:
        res.stop_offset = pos
        if pos >= len(data):
            res.reason = f'file ends at byte {pos} without the MCAP footer (writer killed or file cut)'
            return res
        if len(data) - pos < 9:
            res.reason = f'cut inside a record header at byte {pos}'
            return res
        op = data[pos]
        length = struct.unpack_from('<Q', data, pos + 1)[0]
        name = _OPNAMES.get(op)
        if name is None:
            res.reason = f'corrupt: unknown record opcode 0x{op:02x} at byte {pos}'
            return res
        if first and op != 0x01:
            res.reason = f'corrupt: first record is {name}, not Header'
            return res
        end = pos + 9 + length
        if end > len(data):
            res.reason = (f'cut inside the {name} record at byte {pos} (needs {length} bytes, '
                          f'{len(data) - pos - 9} left)')
            return res
        where = f'{name} record at byte {pos}'
        body = view[pos + 9:end]
        try:
            if op == 0x01:
                b = _Buf(body, where)
                res.profile = b.string()
                b.string()
            elif op == 0x06:
                msgs = _chunk(res, body, where)
                res.messages.extend(msgs)
                res.chunks += 1
            elif op == 0x0C:
                b = _Buf(body, where)
                rec_name = b.string()
                res.metadata[rec_name] = b.str_map()
            elif op == 0x02:
                if data[end:] != _MAGIC:
                    res.reason = f'corrupt: footer at byte {pos} is not followed by the closing magic'
                    return res
                res.complete, res.stop_offset = True, len(data)
                return res
            else:
                _record(res, op, body, where, res.messages)
        except (_Bad, struct.error) as exc:
            res.reason = f'corrupt: {exc}'
            return res
        first = False
        pos = end


# ---------------------------------------------------------------------------- salvage

def salvaged_path(path) -> Path:
    """batch_003.mcap(.tmp) -> batch_003.salvaged.mcap (never the final name: a folder of
    logs must not look complete because of a salvage)."""
    path = Path(path)
    stem = path.name
    for suffix in ('.tmp', '.mcap'):
        if stem.endswith(suffix):
            stem = stem[:-len(suffix)]
    return path.with_name(f'{stem}.salvaged.mcap')


def _batch_of(path: Path, custom: dict | None = None) -> int | None:
    if custom and str(custom.get('batch', '')).isdigit():
        return int(custom['batch'])
    m = _BATCH_IN_NAME.search(path.name)
    return int(m.group(1)) if m else None


def salvage_log(path, out=None, scan: ScanResult | None = None) -> dict:
    """Write the intact messages of a damaged log to a new, finished batch log.

    Returns {'out', 'messages', 'counts', 'reason'}. Raises BatchLogError when the file
    is complete (nothing to salvage) or holds no complete chunk.
    """
    path = Path(path)
    scan = scan or scan_mcap(path)
    if scan.complete:
        raise BatchLogError(f'{path}: the file is complete; nothing to salvage')
    if not scan.messages:
        raise BatchLogError(f'{path}: nothing salvageable ({scan.reason}; no complete chunk '
                            'before the damage)')
    out = Path(out) if out is not None else salvaged_path(path)
    custom = {'incomplete': 'true', 'salvaged_from': path.name,
              'messages_salvaged': len(scan.messages),
              'salvage_reason': scan.reason, 'bytes_read': scan.stop_offset,
              'bytes_total': scan.size}
    writer = BatchLogWriter(out, batch=_batch_of(path) or 0, custom_data=custom)
    try:
        topics = {}
        for cid, (topic, sid, _enc, meta) in sorted(scan.channels.items()):
            name, _senc, text = scan.schemas.get(sid, (None, None, None))
            if name is None:
                continue   # a channel whose schema was lost: its messages cannot be typed
            try:
                qos = parse_qos_metadata(meta.get('offered_qos_profiles', '')) or None
            except ValueError:
                qos = None
            writer.add_topic(topic, name, qos, definition=text,
                             type_hash_str=meta.get('topic_type_hash', ''))
            topics[cid] = topic
        for cid, log_time, pub_time, data in sorted(scan.messages, key=lambda m: m[1]):
            if cid in topics:
                writer.write(topics[cid], data, log_time, pub_time)
        writer.close()
    except BaseException:
        writer.abort()
        raise
    counts = {}
    for cid, *_ in scan.messages:
        if cid in topics:
            counts[topics[cid]] = counts.get(topics[cid], 0) + 1
    return {'out': out, 'messages': sum(counts.values()), 'counts': counts,
            'reason': scan.reason}


# ------------------------------------------------------------------- batch data, models

def log_batch(log: dict, path=None) -> int:
    """The batch index of a read log: its custom_data, its file name, its measurements."""
    b = _batch_of(Path(path or ''), log['metadata'].get('custom_data') or {})
    if b is not None:
        return b
    meas = log['topics'].get(names.MEASUREMENT, {}).get('messages', [])
    if meas:
        return int(meas[0][2].batch)
    raise BatchLogError(f'{path}: cannot tell which batch the log holds')


def batch_from_log(log: dict, cfg: dict, batch: int):
    """BatchData, ControlResults and the plant's END detail of one batch, from its MCAP."""
    meas = sorted((msg for _, _, msg in log['topics'][names.MEASUREMENT]['messages']
                   if msg.batch == batch), key=lambda m: m.sample)
    inputs = sorted((msg for _, _, msg in log['topics'][names.CONTROL_INPUT]['messages']
                     if msg.batch == batch), key=lambda m: m.sample)
    K = n_samples(cfg)
    if [m.sample for m in meas] != list(range(K + 1)) or \
            [m.sample for m in inputs] != list(range(K)):
        raise ValueError(f'batch {batch} log is incomplete: {len(meas)} measurements '
                         f'(need {K + 1}), {len(inputs)} inputs (need {K})')
    results = [control_from_msg(m) for m in inputs]
    data = batch_data(batch, cfg['plant']['dt'], [measurement_from_msg(m) for m in meas],
                      [r.u for r in results], reference_trajectory(cfg))
    ends = [msg for _, _, msg in log['topics'].get(names.BATCH_EVENT, {}).get('messages', [])
            if msg.batch == batch and msg.event == BatchEvent.END]
    end_detail = json.loads(ends[-1].detail_json) if ends else {}
    return data, results, end_detail


def model_from_log(log: dict, batch: int, previous: LpvModel | None = None):
    """The model batch ``batch`` ran on, or None if the log cannot tell.

    The last /learner/model for the batch that a passive learner did not publish; but
    if the log also holds MODEL_KEPT for the batch (the MPC rejected that update, or the
    estimate failed) the batch ran on the previous batch's model: ``previous``.
    """
    events = log['topics'].get(names.LEARNER_EVENT, {}).get('messages', [])
    if any(int(m.batch) == batch and m.event == BatchEvent.MODEL_KEPT
           and m.header.frame_id != PASSIVE_FRAME for _, _, m in events):
        return previous.copy(batch=batch) if previous is not None else None
    found = None
    for _, _, msg in log['topics'].get(names.MODEL, {}).get('messages', []):
        if int(msg.batch) == batch and msg.header.frame_id != PASSIVE_FRAME:
            found = msg
    return model_from_msg(found) if found is not None else None


def estimate_from_log(path, cfg: dict, estimator=None, previous: LpvModel | None = None):
    """(model for batch + 1, batch, model the batch ran on) from one finished log.
    ``previous``: the model the batch before ran on (needed only after a MODEL_KEPT)."""
    from mlmpc_core.controllers import make_learner
    path = Path(path)
    log = read_batch_log(path)
    if (log['metadata'].get('custom_data') or {}).get('incomplete') == 'true':
        raise BatchLogError(f'{path}: log is marked incomplete (salvaged): a batch with '
                            'missing samples cannot be estimated from')
    batch = log_batch(log, path)
    try:
        data, _, _ = batch_from_log(log, cfg, batch)
    except ValueError as exc:
        raise BatchLogError(f'{path}: {exc} (does the config match the log? '
                            f'plant.batch_minutes / dt)') from None
    est = estimator or make_learner(cfg)
    model = model_from_log(log, batch, previous)
    if model is None:
        if batch != 1:
            raise BatchLogError(f'{path}: no /learner/model for batch {batch} in the log, '
                                'so the model the batch ran on is unknown')
        model = est.initial_model()
    return est.update(data, model), batch, model


def _estimate_doc(model: LpvModel, method: str, from_batch: int, source: str) -> dict:
    return {'batch': int(model.batch), 'from_batch': int(from_batch), 'method': method,
            'source': source, 'theta_known': bool(model.theta_known),
            'theta_hat': np.asarray(model.theta_hat, float).tolist(),
            'd_hat': np.asarray(model.d_hat, float).tolist(),
            'u_ff': None if model.u_ff is None else np.asarray(model.u_ff, float).tolist()}


def write_estimates(path, estimates: list, method: str) -> Path:
    """estimates: [(model, from_batch, source name)]. ``.npz``: arrays stacked per row;
    anything else: JSON (Python's float repr round-trips float64 exactly)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    docs = [_estimate_doc(m, method, b, s) for m, b, s in estimates]
    tmp = path.with_name(path.name + '.tmp')
    if path.suffix == '.npz':
        with open(tmp, 'wb') as fh:
            np.savez(fh, method=np.str_(method),
                     batch=np.array([d['batch'] for d in docs], np.int64),
                     from_batch=np.array([d['from_batch'] for d in docs], np.int64),
                     theta_hat=np.array([d['theta_hat'] for d in docs], float),
                     d_hat=np.array([d['d_hat'] for d in docs], float),
                     theta_known=np.array([d['theta_known'] for d in docs], bool))
    else:
        tmp.write_text(json.dumps({'method': method, 'estimates': docs}, indent=1))
    tmp.replace(path)
    return path


def read_estimates(path) -> list[dict]:
    """The rows written by :func:`write_estimates`, theta_hat / d_hat as float arrays."""
    path = Path(path)
    if path.suffix == '.npz':
        with np.load(path) as z:
            return [{'batch': int(z['batch'][i]), 'from_batch': int(z['from_batch'][i]),
                     'method': str(z['method']), 'theta_hat': z['theta_hat'][i],
                     'd_hat': z['d_hat'][i], 'theta_known': bool(z['theta_known'][i])}
                    for i in range(len(z['batch']))]
    rows = json.loads(path.read_text())['estimates']
    for row in rows:
        row['theta_hat'] = np.array(row['theta_hat'], float)
        row['d_hat'] = np.array(row['d_hat'], float)
    return rows


# ---------------------------------------------------------------------------- inspect

def find_config(path):
    """config.yaml of the campaign folder a log sits in, or None."""
    folder = Path(path)
    folder = folder if folder.is_dir() else folder.parent
    cand = folder / 'config.yaml'
    return cand if cand.is_file() else None


def log_paths(args, finished_only=False) -> list[Path]:
    """Files named on the command line; a folder stands for its batch logs in name order:
    finished, .tmp and salvaged ones, or with ``finished_only`` the batch_NNN.mcap only."""
    out = []
    for a in args:
        p = Path(a)
        if p.is_dir() and finished_only:
            out += sorted(q for q in p.glob('batch_*.mcap')
                          if re.fullmatch(r'batch_\d+\.mcap', q.name))
        elif p.is_dir():
            out += sorted(q for q in p.iterdir()
                          if q.name.endswith('.mcap') or q.name.endswith('.mcap.tmp'))
        else:
            out.append(p)
    return out


def _sim_span(log: dict):
    clocks = log['topics'].get(names.CLOCK, {}).get('messages', [])
    if len(clocks) < 2:
        return None
    ns = [m.clock.sec * 1_000_000_000 + m.clock.nanosec for _, _, m in clocks]
    return (max(ns) - min(ns)) / 1e9


def inspect_log(path, cfg: dict | None = None) -> dict:
    """What a log holds and whether it is whole. Never raises on a damaged file.

    status: 'complete' | 'salvaged' (readable, marked incomplete) | 'incomplete' (cut:
    writer killed, or a .tmp) | 'corrupt' | 'missing'. ``ok`` is True only for complete.
    """
    path = Path(path)
    rep = {'path': str(path), 'status': 'missing', 'ok': False, 'message': '', 'topics': {},
           'message_count': 0, 'batch': None, 'duration_s': None, 'sim_span_s': None,
           'error_norm': None, 'error_norm_note': '', 'salvageable': None}
    if not path.is_file():
        tmp = path.with_name(path.name + '.tmp')
        rep['message'] = 'no such file' + (f' ({tmp.name} exists: its writer never finished)'
                                           if tmp.exists() else '')
        return rep
    rep['size'] = path.stat().st_size
    try:
        log = read_batch_log(path)
    except BatchLogError as exc:
        return _inspect_damaged(path, rep, str(exc))
    md = log['metadata']
    custom = md.get('custom_data') or {}
    for topic, info in log['topics'].items():
        rep['topics'][topic] = {'type': info['type'], 'count': len(info['messages'])}
    rep['message_count'] = sum(t['count'] for t in rep['topics'].values())
    rep['duration_s'] = (md.get('duration') or {}).get('nanoseconds', 0) / 1e9
    rep['sim_span_s'] = _sim_span(log)
    rep['custom_data'] = custom
    try:
        rep['batch'] = batch = log_batch(log, path)
    except BatchLogError:
        batch = None
    ends = [m for _, _, m in log['topics'].get(names.BATCH_EVENT, {}).get('messages', [])
            if m.event == BatchEvent.END]
    if ends:
        rep['missed_samples'] = int(ends[-1].missed_samples)
    if custom.get('incomplete') == 'true':
        rep['status'] = 'salvaged'
        rep['message'] = (f"salvaged from {custom.get('salvaged_from', '?')}: "
                          f"{custom.get('messages_salvaged', '?')} messages; incomplete "
                          f"({custom.get('salvage_reason', 'cut')})")
    else:
        rep['status'], rep['ok'], rep['message'] = 'complete', True, 'complete'
    if cfg is None:
        rep['error_norm_note'] = ('n/a: no config.yaml next to the log (pass --config): '
                                  'the reference is not recorded')
    elif batch is None:
        rep['error_norm_note'] = 'n/a: the batch index is unknown'
    else:
        try:
            data, _, _ = batch_from_log(log, cfg, batch)
            rep['error_norm'] = float(data.error_norm())
        except (ValueError, KeyError) as exc:
            rep['error_norm_note'] = f'n/a: {exc}'
    return rep


def _inspect_damaged(path: Path, rep: dict, error: str) -> dict:
    try:
        scan = scan_mcap(path)
    except OSError as exc:
        rep.update(status='corrupt', message=f'{error}; cannot read it ({exc})')
        return rep
    truncated = not scan.complete and not scan.reason.startswith(('corrupt', 'not an MCAP'))
    rep['status'] = 'incomplete' if truncated else 'corrupt'
    if path.name.endswith('.tmp'):
        error = f'{path.name}: its writer never finished (killed or shut down mid-batch)'
    rep['message'] = f'{error}; scan: {scan.reason or "framing intact"}'
    rep['salvageable'] = len(scan.messages)
    rep['bytes_intact'] = scan.stop_offset
    types = {sid: s[0] for sid, s in scan.schemas.items()}
    for topic, n in scan.counts().items():
        cid = next(c for c, ch in scan.channels.items() if ch[0] == topic)
        rep['topics'][topic] = {'type': types.get(scan.channels[cid][1], '?'), 'count': n}
    rep['message_count'] = len(scan.messages)
    rep['batch'] = _batch_of(path)
    rep['error_norm_note'] = 'n/a: the log is not complete'
    return rep


# ---------------------------------------------------------------------------- figures

def figures_from_logs(paths, cfg: dict, out_dir, batches=None) -> list[Path]:
    """The campaign figures (mlmpc_core.figures) from complete logs alone: tracking,
    error_norm, theta_hat (the model each batch ran on) and d_hat (with the plant's true
    d where its END event carries it)."""
    from mlmpc_core import figures
    entries, trajs = [], {}
    method = cfg['learner']['method']
    for path in paths:
        try:
            log = read_batch_log(path)
        except BatchLogError:
            continue
        if (log['metadata'].get('custom_data') or {}).get('incomplete') == 'true':
            continue
        batch = log_batch(log, path)
        try:
            data, results, end = batch_from_log(log, cfg, batch)
        except ValueError:
            continue
        model = model_from_log(log, batch)
        if model is None:
            continue
        method = next((m.method for _, _, m in log['topics'][names.MODEL]['messages']),
                      method)
        entries.append(batch_entry(data, model, control_stats(results), method))
        tr = {'t': data.t, 'y': data.y, 'u': data.u, 'reference': data.reference,
              'theta_hat': model.theta_hat, 'd_hat': model.d_hat}
        truth = end.get('truth') or {}
        if truth.get('d') is not None:
            tr['d'] = np.asarray(truth['d'], float)
        if truth.get('theta') is not None:
            tr['theta'] = np.broadcast_to(np.asarray(truth['theta'], float),
                                          (data.n_samples,)).copy()
        trajs[batch] = tr
    if not entries:
        raise BatchLogError('no complete batch log to plot')
    entries.sort(key=lambda e: e['batch'])
    doc = {'method': method, 'batches': entries, 'trajectories': trajs}
    out = Path(out_dir)
    return [figures.plot_error_norm(doc, out / 'error_norm.png'),
            figures.plot_theta_hat(doc, out / 'theta_hat.png'),
            figures.plot_tracking(doc, out / 'tracking.png', batches),
            figures.plot_d_hat(doc, out / 'd_hat.png', batches)]

