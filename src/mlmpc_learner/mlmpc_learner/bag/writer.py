"""One batch per MCAP file, laid out the way rosbag2 (Jazzy) ``rosbag2_storage_mcap`` writes.

mcap's ``Writer`` does the records, chunks, indexes and summary; this adds rosbag2's
layer: header profile ``ros2``, one ``ros2msg`` schema per type (:mod:`.msgdef`), one
``cdr`` channel per topic with ``offered_qos_profiles`` (:mod:`.qos_meta`) and
``topic_type_hash``, and on close the ``rosbag2`` metadata record holding the bag
metadata YAML (``MCAPStorage::update_metadata``).

A log is written to ``<path>.tmp``. ``close()`` renames it to ``<path>`` once the footer
is on disk, so a file under the final name is always complete. ``close_incomplete()``
finishes the file (nothing lost) but leaves it under the .tmp name, marked incomplete.
A killed writer leaves a .tmp that ends after its last finished chunk.
"""
import os
import threading
from pathlib import Path

import mcap
from mcap.writer import CompressionType, Writer

from .layout import (
    HASH_KEY, MESSAGE_ENCODING, METADATA_KEY, METADATA_RECORD, PROFILE, QOS_KEY,
    SCHEMA_ENCODING, BatchLogError)
from .msgdef import FULL_TYPE_NAME, message_definition, type_hash
from .qos_meta import METADATA_VERSION, profiles, rosbag2_yaml

__all__ = ['BatchLogWriter', 'DEFAULT_CHUNK_SIZE']

LIBRARY = 'mlmpc_learner.bag (mcap-python {})'.format(getattr(mcap, '__version__', '?'))
# Uncompressed bytes per chunk. A writer killed mid-batch loses at most the chunk in
# progress, so keep it small: 8 KiB is ~23 samples of the reactor graph (~350 B a
# sample); a 400-sample batch is 16 chunks, 4.5 % larger than one 256 KiB chunk and as
# fast to write (measured: docs/DESIGN.md, "Batch logs").
DEFAULT_CHUNK_SIZE = 8 * 1024


def _compression(name):
    name = (name or 'none').lower()
    try:
        if name == 'zstd':
            import zstandard  # noqa: F401  (mcap needs it to compress chunks)
            return CompressionType.ZSTD
        if name == 'lz4':
            import lz4.frame  # noqa: F401
            return CompressionType.LZ4
    except ImportError:
        return CompressionType.NONE   # not installed: plain chunks, still valid MCAP
    if name == 'none':
        return CompressionType.NONE
    raise BatchLogError(f'unknown MCAP chunk compression {name!r} (none, zstd, lz4)')


class _ChunkFlushingFile:
    """The log file as mcap's Writer sees it: every write (the header, a finished chunk
    with its message indexes, the summary) is passed to the OS at once, so a writer that
    is killed leaves every finished chunk on disk. One flush per chunk: cheap."""

    def __init__(self, raw):
        self.raw = raw

    def write(self, data):
        n = self.raw.write(data)
        self.raw.flush()
        return n

    def tell(self):
        return self.raw.tell()

    def flush(self):
        self.raw.flush()


class BatchLogWriter:
    """Writes one batch to ``<path>.tmp``; ``close()`` finishes it and renames it to ``path``.

    Use a ``.mcap`` suffix on ``path`` (rosbag2 and rosbags pick the storage by it).
    Thread-safe: the node may write from several executor threads. As a context manager,
    a clean exit closes the log and an exception closes it incomplete (still a .tmp).
    """

    def __init__(self, path, *, batch: int, custom_data=None, compression='zstd',
                 chunk_size=DEFAULT_CHUNK_SIZE, ros_distro=None):
        self.path = Path(path)
        self.tmp_path = self.path.with_name(self.path.name + '.tmp')
        self.batch = int(batch)
        self._custom = {'batch': str(self.batch)}
        for key, value in (custom_data or {}).items():
            self._custom[str(key)] = str(value)   # rosbag2 custom_data is string -> string
        self._distro = ros_distro or os.environ.get('ROS_DISTRO') or 'jazzy'
        self._lock = threading.Lock()
        self._schemas = {}     # type name -> schema id
        self._topics = {}      # topic -> dict(channel, type, qos, hash, count)
        self._count = 0
        self._t_min = None
        self._t_max = None
        self._state = 'open'   # -> closed | incomplete | aborted
        self.path.parent.mkdir(parents=True, exist_ok=True)
        try:
            self._file = open(self.tmp_path, 'wb')
        except OSError as exc:
            raise BatchLogError(f'{self.tmp_path}: cannot create batch log ({exc})') from None
        try:
            self._writer = Writer(_ChunkFlushingFile(self._file), chunk_size=int(chunk_size),
                                  compression=_compression(compression))
            self._writer.start(profile=PROFILE, library=LIBRARY)
        except Exception:
            self._file.close()
            raise

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        if exc_type is None:
            self.close()
        else:
            try:
                self.close_incomplete(f'{exc_type.__name__}: {exc}')
            except BatchLogError:
                pass   # already aborted; the caller's exception is the one to see
        return False

    @property
    def closed(self) -> bool:
        return self._state != 'open'

    @property
    def message_count(self) -> int:
        return self._count

    def _check_open(self):
        if self._state != 'open':
            raise BatchLogError(f'{self.path}: batch log is already {self._state}')

    def add_topic(self, topic: str, type_name: str, qos=None, *, definition=None,
                  type_hash_str=None) -> int:
        """Register ``topic`` of ``type_name`` ('pkg/msg/Name') with its offered QoS.

        ``qos``: one profile or a list (see :func:`.qos_meta.qos_profile_dict`); None =
        defaults. ``definition`` / ``type_hash_str``: the schema text and RIHS01 hash to
        store instead of the installed ones (a salvaged log keeps its original schema).
        Returns the channel id. Registering the same topic again with the same type and
        QoS is a no-op; with a different one it is an error.
        """
        if FULL_TYPE_NAME.match(type_name) is None:
            raise BatchLogError(f'{self.path}: topic {topic}: type {type_name!r} is not '
                                'pkg/msg/Name')
        qos_list = profiles({} if qos is None else qos)
        with self._lock:
            self._check_open()
            known = self._topics.get(topic)
            if known is not None:
                if known['type'] != type_name or known['qos'] != qos_list:
                    raise BatchLogError(f'{self.path}: topic {topic} already registered as '
                                        f"{known['type']} with other QoS")
                return known['channel']
            schema_id = self._schemas.get(type_name)
            if schema_id is None:
                text = message_definition(type_name) if definition is None else definition
                schema_id = self._writer.register_schema(
                    name=type_name, encoding=SCHEMA_ENCODING, data=text.encode('utf-8'))
                self._schemas[type_name] = schema_id
            digest = type_hash(type_name) if type_hash_str is None else type_hash_str
            channel = self._writer.register_channel(
                topic=topic, message_encoding=MESSAGE_ENCODING, schema_id=schema_id,
                metadata={QOS_KEY: rosbag2_yaml(qos_list), HASH_KEY: digest})
            self._topics[topic] = {'channel': channel, 'type': type_name, 'qos': qos_list,
                                   'hash': digest, 'count': 0}
            return channel

    def write(self, topic: str, cdr_bytes, log_time_ns: int, publish_time_ns=None) -> None:
        """Append one CDR message; ``log_time_ns`` is the receive time (rosbag2 recv_timestamp).

        A failed write (disk full, ...) aborts the log: what reached the disk stays in the
        .tmp, and the writer refuses anything more.
        """
        log_time = int(log_time_ns)
        publish_time = log_time if publish_time_ns is None else int(publish_time_ns)
        if log_time < 0 or publish_time < 0:
            raise BatchLogError(f'{self.path}: {topic}: negative timestamp '
                                f'(log {log_time}, publish {publish_time})')
        with self._lock:
            self._check_open()
            info = self._topics.get(topic)
            if info is None:
                raise BatchLogError(f'{self.path}: unknown topic {topic!r} (add_topic first)')
            try:
                # Per-channel counter from 1: MCAP reserves 0 for "no sequence".
                self._writer.add_message(channel_id=info['channel'], log_time=log_time,
                                         data=bytes(cdr_bytes), publish_time=publish_time,
                                         sequence=info['count'] + 1)
            except OSError as exc:
                self._abort_locked()
                raise BatchLogError(f'{self.path}: cannot write ({exc}); partial data left '
                                    f'in {self.tmp_path}') from exc
            info['count'] += 1
            self._count += 1
            self._t_min = log_time if self._t_min is None else min(self._t_min, log_time)
            self._t_max = log_time if self._t_max is None else max(self._t_max, log_time)

    def bag_metadata(self) -> dict:
        """The rosbag2 BagMetadata (v9) of what was written so far, as a dict."""
        return self._bag_metadata(self.path.name, self._custom)

    def _bag_metadata(self, name, custom) -> dict:
        start = self._t_min or 0
        duration = (self._t_max - self._t_min) if self._count else 0
        return {
            'version': METADATA_VERSION,
            'storage_identifier': 'mcap',
            'duration': {'nanoseconds': duration},
            'starting_time': {'nanoseconds_since_epoch': start},
            'message_count': self._count,
            'topics_with_message_count': [
                {'topic_metadata': {'name': topic, 'type': info['type'],
                                    'serialization_format': MESSAGE_ENCODING,
                                    'offered_qos_profiles': info['qos'],
                                    'type_description_hash': info['hash']},
                 'message_count': info['count']}
                for topic, info in self._topics.items()],
            # rosbag2 file/message compression; MCAP chunk compression is not reported here.
            'compression_format': '',
            'compression_mode': '',
            'relative_file_paths': [name],
            'files': [{'path': name, 'starting_time': {'nanoseconds_since_epoch': start},
                       'duration': {'nanoseconds': duration}, 'message_count': self._count}],
            'custom_data': dict(custom),
            'ros_distro': self._distro,
        }

    def close(self) -> Path:
        """Write the open chunk, the rosbag2 metadata record and the footer, fsync, rename
        to ``path``."""
        with self._lock:
            if self._state == 'closed':
                return self.path
            self._check_open()
            self._finish_locked(self.path.name, self._custom, rename=True)
            self._state = 'closed'
            return self.path

    def close_incomplete(self, reason: str) -> Path:
        """Finish the file like ``close()``, with rosbag2 custom_data ``incomplete: 'true'``
        and ``incomplete_reason``, but leave it under the .tmp name, so that a folder of
        logs never looks complete because of it. Returns the .tmp path (a valid MCAP:
        :func:`.reader.read_batch_log` reads it)."""
        with self._lock:
            if self._state == 'incomplete':
                return self.tmp_path
            self._check_open()
            custom = dict(self._custom, incomplete='true', incomplete_reason=str(reason))
            self._finish_locked(self.tmp_path.name, custom, rename=False)
            self._state = 'incomplete'
            return self.tmp_path

    def abort(self) -> None:
        """Close the file handle without finishing (what is on disk stays in the .tmp):
        for when writing itself fails. Anything else should ``close_incomplete``."""
        with self._lock:
            self._abort_locked()

    def _finish_locked(self, name, custom, rename):
        try:
            self._writer.add_metadata(
                METADATA_RECORD, {METADATA_KEY: rosbag2_yaml(self._bag_metadata(name, custom))})
            self._writer.finish()   # writes the open chunk first
            self._file.flush()
            os.fsync(self._file.fileno())
            self._file.close()
            if rename:
                # Atomic on POSIX: readers see either no file or the complete one.
                os.replace(self.tmp_path, self.path)
            self._fsync_dir()
        except Exception as exc:
            self._abort_locked()
            raise BatchLogError(f'{self.path}: cannot finish batch log ({exc}); '
                                f'partial data left in {self.tmp_path}') from exc

    def _abort_locked(self):
        if self._state != 'open':
            return
        self._state = 'aborted'
        try:
            self._file.close()
        except OSError:
            pass

    def _fsync_dir(self):
        try:
            fd = os.open(self.path.parent, os.O_RDONLY)
        except OSError:
            return
        try:
            os.fsync(fd)
        except OSError:
            pass
        finally:
            os.close(fd)
