"""Read a finished batch log back: mcap's seeking reader, mcap_ros2's CDR decoder, and
the checks that the file is what BatchLogWriter (or rosbag2) finishes.

A file cut or damaged is refused with :class:`BatchLogError`; :mod:`.salvage` reads what
is left of it.
"""
import re
import struct
from pathlib import Path

import yaml
from mcap.opcode import Opcode
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from .layout import FOOTER_SIZE, MAGIC, METADATA_KEY, METADATA_RECORD, PROFILE, BatchLogError

__all__ = ['batch_of', 'read_batch_log']

# What starts the last FOOTER_SIZE + magic bytes of every finished file: the Footer's
# opcode and its content length.
_FOOTER_START = struct.pack('<BQ', Opcode.FOOTER, FOOTER_SIZE - 9)
_BATCH_IN_NAME = re.compile(r'batch_(\d+)')


def batch_of(path, custom=None):
    """The batch a log holds, from its rosbag2 ``custom_data`` ('batch', as the writer
    puts it) or else the ``batch_NNN`` of its file name; None if neither tells."""
    if custom and str(custom.get('batch', '')).isdigit():
        return int(custom['batch'])
    m = _BATCH_IN_NAME.search(Path(path).name)
    return int(m.group(1)) if m else None


def _check_framing(path):
    """Cheap structural checks first, so the common failures get a precise message."""
    if not path.exists():
        tmp = path.with_name(path.name + '.tmp')
        hint = f' ({tmp.name} exists: its writer never finished)' if tmp.exists() else ''
        raise BatchLogError(f'{path}: no such batch log{hint}')
    if not path.is_file():
        raise BatchLogError(f'{path}: not a regular file')
    size = path.stat().st_size
    with open(path, 'rb') as f:
        head = f.read(len(MAGIC))
        if head != MAGIC:
            what = 'empty file' if size == 0 else 'bad magic bytes'
            raise BatchLogError(f'{path}: not an MCAP file ({what})')
        if size < 2 * len(MAGIC) + FOOTER_SIZE:
            raise BatchLogError(f'{path}: truncated MCAP file ({size} bytes, no footer)')
        f.seek(size - len(MAGIC) - FOOTER_SIZE)
        tail = f.read()
    if tail[-len(MAGIC):] != MAGIC or not tail.startswith(_FOOTER_START):
        raise BatchLogError(f'{path}: truncated MCAP file (no footer: the writer did not '
                            f'finish, or the file was cut; {size} bytes)')


def read_batch_log(path) -> dict:
    """Read a finished batch log back (also one that ``close_incomplete`` left as .tmp).

    Returns ``{'metadata': <rosbag2 metadata dict>, 'topics': {topic: {'type': str,
    'messages': [(log_time_ns, publish_time_ns, decoded_msg), ...]}}}`` with messages in
    log-time order. Decoded messages are mcap_ros2 objects (attribute access as the ROS
    message); float64 values come back bit-exact. Any missing, truncated, corrupt or
    non-MCAP file raises :class:`BatchLogError` naming the file and the problem.
    """
    path = Path(path)
    _check_framing(path)
    try:
        with open(path, 'rb') as f:
            reader = make_reader(f, validate_crcs=True, decoder_factories=[DecoderFactory()])
            header = reader.get_header()
            if header.profile != PROFILE:
                raise BatchLogError(f'{path}: MCAP profile {header.profile!r}, not {PROFILE}')
            summary = reader.get_summary()
            if summary is None:
                raise BatchLogError(f'{path}: MCAP file has no summary section')
            metadata = None
            for record in reader.iter_metadata():
                if record.name == METADATA_RECORD:
                    text = record.metadata.get(METADATA_KEY)
                    if text is None:
                        raise BatchLogError(f"{path}: '{METADATA_RECORD}' metadata record has "
                                            f"no '{METADATA_KEY}'")
                    metadata = yaml.safe_load(text)
            if not isinstance(metadata, dict):
                raise BatchLogError(f'{path}: no {METADATA_RECORD} metadata record (not '
                                    'finished by BatchLogWriter/rosbag2?)')
            topics = {}
            for channel in sorted(summary.channels.values(), key=lambda c: c.id):
                schema = summary.schemas.get(channel.schema_id)
                if schema is None:
                    raise BatchLogError(f'{path}: channel {channel.topic} has no schema')
                topics[channel.topic] = {'type': schema.name, 'messages': []}
            count = 0
            # File order, then sorted by each message's own log time: that is inside the
            # CRC-checked chunk, while the message indexes mcap's time order uses are not,
            # so a damaged index cannot reorder what is read
            for _, channel, message, decoded in reader.iter_decoded_messages(
                    log_time_order=False):
                topics[channel.topic]['messages'].append(
                    (message.log_time, message.publish_time, decoded))
                count += 1
            for info in topics.values():
                info['messages'].sort(key=lambda m: m[0])
    except BatchLogError:
        raise
    except Exception as exc:   # mcap/decoder errors vary by damage: report them as one type
        raise BatchLogError(f'{path}: corrupt or unreadable MCAP data '
                            f'({type(exc).__name__}: {exc})') from exc
    expected = metadata.get('message_count')
    if summary.statistics is not None and summary.statistics.message_count != count:
        raise BatchLogError(f'{path}: read {count} messages, statistics say '
                            f'{summary.statistics.message_count}')
    if expected is not None and expected != count:
        raise BatchLogError(f'{path}: read {count} messages, rosbag2 metadata says {expected}')
    return {'metadata': metadata, 'topics': topics}
