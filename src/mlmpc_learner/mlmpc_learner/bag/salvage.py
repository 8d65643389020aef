"""What is left of a cut or damaged batch log, and a finished copy of it.

* :func:`scan` reads the file with mcap's ``StreamReader`` (one record at a time, chunks
  decompressed and their CRCs checked) and keeps everything before the first damage:
  the schemas, the channels and the messages of every complete chunk whose CRC matches.
  It never raises on damaged content; the result says where it stopped and why.
* :func:`salvage_log` writes those messages to ``<stem>.salvaged.mcap`` with
  :class:`.writer.BatchLogWriter`: a normal finished log whose rosbag2 ``custom_data``
  says ``incomplete: 'true'``.
"""
import io
from dataclasses import dataclass, field
from pathlib import Path

from mcap.exceptions import InvalidMagic
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, Footer, Header, Message, Metadata, Schema
from mcap.stream_reader import CRCValidationError, StreamReader, breakup_chunk

from .layout import HASH_KEY, MAGIC, QOS_KEY, BatchLogError
from .qos_meta import parse_qos_metadata
from .reader import batch_of
from .writer import BatchLogWriter

__all__ = ['ScanResult', 'salvage_log', 'salvaged_path', 'scan']

_OPCODES = frozenset(int(op) for op in Opcode)


@dataclass
class ScanResult:
    path: Path
    size: int
    complete: bool = False          # the footer and closing magic were reached
    stop_offset: int = 0            # first byte not accepted
    # Why the scan stopped early ('' if complete): 'corrupt: ...' or 'not an MCAP file
    # ...' for damage, anything else for a file that ends too soon.
    reason: str = ''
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


class _Damaged(Exception):
    """A record that was read whole but does not hold what it should."""


def _record_name(data: bytes, pos: int) -> str:
    try:
        return Opcode(data[pos]).name.title().replace('_', '') + ' record'
    except (IndexError, ValueError):
        return 'record'


def _apply(res: ScanResult, record, sink: list) -> None:
    # Data-section copies come first; the summary repeats them and must not override.
    if isinstance(record, Schema):
        res.schemas.setdefault(record.id, (record.name, record.encoding,
                                           record.data.decode('utf-8', errors='replace')))
    elif isinstance(record, Channel):
        res.channels.setdefault(record.id, (record.topic, record.schema_id,
                                            record.message_encoding, dict(record.metadata)))
    elif isinstance(record, Message):
        if record.channel_id not in res.channels:
            raise _Damaged(f'message on unknown channel {record.channel_id}')
        sink.append((record.channel_id, record.log_time, record.publish_time, record.data))
    elif isinstance(record, Header):
        res.profile = record.profile
    elif isinstance(record, Metadata):
        res.metadata[record.name] = dict(record.metadata)


def _apply_chunk(res: ScanResult, chunk: Chunk) -> None:
    try:
        inner = breakup_chunk(chunk, validate_crc=True)
    except CRCValidationError as exc:
        raise _Damaged(f'CRC mismatch ({exc})') from None
    except Exception as exc:   # zstd/lz4 or record errors on damaged bytes
        raise _Damaged(f'chunk content unreadable ({type(exc).__name__}: {exc})') from None
    msgs = []
    for record in inner:
        _apply(res, record, msgs)
    res.messages.extend(msgs)   # only a whole chunk counts
    res.chunks += 1


def scan(path) -> ScanResult:
    """Read ``path`` record by record and keep everything intact before the first damage.

    Never raises on damaged content: ``complete`` / ``reason`` / ``stop_offset`` say
    what was found. (OSError on an unreadable path is the caller's.)
    """
    path = Path(path)
    data = path.read_bytes()
    res = ScanResult(path=path, size=len(data))
    if not data.startswith(MAGIC):
        res.reason = ('empty file' if not data else
                      'cut inside the MCAP magic' if MAGIC.startswith(data) else
                      'not an MCAP file (bad magic bytes)')
        return res
    pos = res.stop_offset = len(MAGIC)
    if len(data) > pos and data[pos] != Opcode.HEADER:
        res.reason = f'corrupt: first record is a {_record_name(data, pos)}, not the Header'
        return res
    stream = io.BytesIO(data)
    footer_seen = False
    try:
        for record in StreamReader(stream, emit_chunks=True, validate_crcs=True).records:
            if isinstance(record, Chunk):
                _apply_chunk(res, record)
            else:
                _apply(res, record, res.messages)
            pos = res.stop_offset = stream.tell()
            if isinstance(record, Footer):
                footer_seen = True   # the closing magic comes next
            elif pos < len(data) and data[pos] not in _OPCODES:
                # StreamReader skips unknown records, as the spec allows; neither our
                # writer nor rosbag2 writes one, so it is a damaged byte.
                raise _Damaged(f'unknown record opcode 0x{data[pos]:02x}')
    except (_Damaged, CRCValidationError) as exc:
        res.reason = f'corrupt: {_record_name(data, pos)} at byte {pos}: {exc}'
        return res
    except InvalidMagic:
        res.reason = f'corrupt: the footer is not followed by the closing magic (byte {pos})'
        return res
    except Exception as exc:   # mcap raises what the damage leads to: sort by position
        if stream.tell() < len(data):
            res.reason = (f'corrupt: {_record_name(data, pos)} at byte {pos}: '
                          f'{type(exc).__name__}: {exc}')
        elif footer_seen:
            res.reason = f'cut inside the closing magic at byte {pos}'
        elif pos == len(data):
            res.reason = (f'file ends at byte {pos} without the MCAP footer (writer killed '
                          'or file cut)')
        else:
            res.reason = (f'cut inside the {_record_name(data, pos)} at byte {pos} '
                          f'({len(data) - pos} bytes of it in the file)')
        return res
    if stream.tell() != len(data):
        res.reason = f'corrupt: {len(data) - stream.tell()} bytes after the closing magic'
        return res
    res.complete, res.stop_offset = True, len(data)
    return res


def salvaged_path(path) -> Path:
    """batch_003.mcap(.tmp) -> batch_003.salvaged.mcap (never the final name: a folder of
    logs must not look complete because of a salvage)."""
    path = Path(path)
    stem = path.name
    for suffix in ('.tmp', '.mcap'):
        if stem.endswith(suffix):
            stem = stem[:-len(suffix)]
    return path.with_name(f'{stem}.salvaged.mcap')


def salvage_log(path, out=None, scan_result: ScanResult | None = None) -> dict:
    """Write the intact messages of a damaged log to a new, finished batch log.

    Returns {'out', 'messages', 'counts', 'reason'}. Raises BatchLogError when the file
    is complete (nothing to salvage) or holds no complete chunk.
    """
    path = Path(path)
    found = scan_result or scan(path)
    if found.complete:
        raise BatchLogError(f'{path}: the file is complete; nothing to salvage')
    if not found.messages:
        raise BatchLogError(f'{path}: nothing salvageable ({found.reason}; no complete chunk '
                            'before the damage)')
    out = Path(out) if out is not None else salvaged_path(path)
    custom = {'incomplete': 'true', 'salvaged_from': path.name,
              'messages_salvaged': len(found.messages),
              'salvage_reason': found.reason, 'bytes_read': found.stop_offset,
              'bytes_total': found.size}
    writer = BatchLogWriter(out, batch=batch_of(path) or 0, custom_data=custom)
    try:
        topics = {}
        for cid, (topic, sid, _enc, meta) in sorted(found.channels.items()):
            name, _senc, text = found.schemas.get(sid, (None, None, None))
            if name is None:
                continue   # a channel whose schema was lost: its messages cannot be typed
            try:
                qos = parse_qos_metadata(meta.get(QOS_KEY, '')) or None
            except ValueError:
                qos = None
            writer.add_topic(topic, name, qos, definition=text,
                             type_hash_str=meta.get(HASH_KEY, ''))
            topics[cid] = topic
        for cid, log_time, pub_time, data in sorted(found.messages, key=lambda m: m[1]):
            if cid in topics:
                writer.write(topics[cid], data, log_time, pub_time)
        writer.close()
    except BaseException:
        writer.abort()
        raise
    counts = {}
    for cid, *_ in found.messages:
        if cid in topics:
            counts[topics[cid]] = counts.get(topics[cid], 0) + 1
    return {'out': out, 'messages': sum(counts.values()), 'counts': counts,
            'reason': found.reason}
