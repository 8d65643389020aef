"""One batch per MCAP file, laid out the way rosbag2 (Jazzy) writes MCAP.

Pure Python (mcap, mcap_ros2, ament_index_python, yaml): no rclpy, so the learner node,
replay tools and tests all share it. Messages are stored as the CDR bytes the caller got
from ``rclpy.serialization.serialize_message``.

File layout, matched to rosbag2 0.26 (Jazzy) ``rosbag2_storage_mcap``:
  * header profile ``ros2``;
  * one schema per type: encoding ``ros2msg``, data = the .msg text with every nested
    type appended (rosbag2_cpp ``LocalMessageDefinitionSource::get_full_text``);
  * one channel per topic: message encoding ``cdr``, metadata ``offered_qos_profiles``
    (rosbag2_storage ``serialize_rclcpp_qos_vector``, metadata version 9: enum names)
    and ``topic_type_hash``;
  * on close, a metadata record ``rosbag2`` with key ``serialized_metadata`` holding the
    YAML of the bag metadata (``MCAPStorage::update_metadata``, rosbag2_storage yaml.hpp).

A log is written to ``<path>.tmp`` and renamed to ``<path>`` only after the MCAP footer is
on disk, so a file under the final name is always complete; a crash leaves only the .tmp.
"""
import functools
import json
import os
import re
import threading
from pathlib import Path

import mcap
import yaml
from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer
from mcap_ros2.decoder import DecoderFactory

__all__ = [
    'BatchLogError', 'BatchLogWriter', 'message_definition', 'parse_qos_metadata',
    'qos_metadata', 'qos_profile_dict', 'read_batch_log', 'type_hash', 'METADATA_VERSION',
    'DEFAULT_CHUNK_SIZE',
]

METADATA_VERSION = 9          # rosbag2_storage BagMetadata::version in Jazzy
LIBRARY = 'mlmpc_learner.batch_log (mcap-python {})'.format(getattr(mcap, '__version__', '?'))
_MCAP_MAGIC = b'\x89MCAP0\r\n'
# Uncompressed bytes per chunk. A writer killed mid-batch loses at most the chunk in
# progress, so keep it small: 8 KiB is ~23 samples of the reactor graph (~350 B a
# sample); a 400-sample batch is 16 chunks, 4.5 % larger than one 256 KiB chunk and as
# fast to write (measured: docs/DESIGN.md, "Batch logs").
DEFAULT_CHUNK_SIZE = 8 * 1024
_DELIMITER = '=' * 80 + '\n'

# rosbag2_cpp's list; 'wstring' added because rosidl accepts it and it is never a package type.
_PRIMITIVES = frozenset((
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
    'int32', 'uint32', 'int64', 'uint64', 'string', 'wstring'))
_NAME = r'[A-Za-z][A-Za-z0-9_]*'
_TYPE_2 = re.compile(rf'^({_NAME})/({_NAME})$')
_TYPE_3 = re.compile(rf'^({_NAME})/({_NAME})/({_NAME})$')
# First token of a field line: type, optional array suffix ([], [N], [<=N]),
# optional bound on strings (string<=N); then whitespace.
_FIELD_TYPE = re.compile(r'^([A-Za-z0-9_/]+)(?:<=\d+)?(?:\[[^\]]*\])?\s')
# What follows the type: a name, and '=' if the line is a constant.
_FIELD_NAME = re.compile(r'([A-Za-z][A-Za-z0-9_]*)\s*(=)?')


class BatchLogError(Exception):
    """A batch log cannot be written or read; the message names the file and the problem."""


# ---------------------------------------------------------------- message definitions

def _split_type(type_name):
    """'pkg/Name' or 'pkg/msg/Name' -> (pkg, 'msg', Name), as rosbag2 accepts both."""
    m = _TYPE_3.match(type_name)
    if m:
        return m.group(1), m.group(2), m.group(3)
    m = _TYPE_2.match(type_name)
    if m:
        return m.group(1), 'msg', m.group(2)
    raise BatchLogError(f'invalid ROS type name {type_name!r} (want pkg/msg/Name or pkg/Name)')


def _interface_file(type_name, ext):
    pkg, ns, name = _split_type(type_name)
    try:
        share = get_package_share_directory(pkg)
    except (PackageNotFoundError, ValueError) as exc:
        raise BatchLogError(f'no definition for {type_name}: package {pkg!r} not found '
                            f'in the ament index ({exc})') from None
    return Path(share) / ns / f'{name}{ext}'


@functools.lru_cache(maxsize=None)
def _msg_spec(type_name):
    """(text, sorted dependencies) of one .msg file, dependencies as rosbag2 names them."""
    path = _interface_file(type_name, '.msg')
    try:
        # newline='' keeps the file byte-exact (rosbag2 copies it verbatim).
        with open(path, encoding='utf-8', newline='') as f:
            text = f.read()
    except OSError as exc:
        raise BatchLogError(f'no definition for {type_name}: cannot read {path} ({exc})') from None
    pkg = _split_type(type_name)[0]
    deps = set()
    fields = []
    for line in text.splitlines():
        line = line.lstrip()
        if not line or line.startswith('#'):
            continue
        m = _FIELD_TYPE.match(line)
        if not m:
            continue
        name = _FIELD_NAME.match(line[m.end():].split('#', 1)[0].lstrip())
        if name and not name.group(2):
            fields.append(name.group(1))
        if m.group(1) in _PRIMITIVES:
            continue   # constants and primitive fields have no nested definition
        dep = m.group(1)
        # A type without package refers to the same package (ROS 2 rule, rosbag2 too).
        deps.add(dep if '/' in dep else f'{pkg}/{dep}')
    _check_matches_build(type_name, path, fields)
    # rosbag2 keeps dependencies in a std::set: appended in sorted order.
    return text, tuple(sorted(deps))


def _check_matches_build(type_name, msg_path, fields):
    """Refuse a .msg that no longer matches the generated code.

    In a colcon workspace the installed .msg can be a symlink into the source tree while
    the type support (and the .json type description next to it) come from the last
    build: a log written then would carry a schema that misdescribes its CDR bytes.
    """
    built = _built_fields(type_name)
    if built is None:
        return
    if not fields and built == ['structure_needs_at_least_one_member']:
        return   # rosidl's placeholder member of an empty message
    if fields != built:
        raise BatchLogError(
            f'{msg_path} does not match the built type {type_name}: fields {fields} in the '
            f'.msg, {built} in the generated code; rebuild the workspace')


def _built_fields(type_name):
    try:
        with open(_interface_file(type_name, '.json'), encoding='utf-8') as f:
            desc = json.load(f)['type_description_msg']['type_description']
        return [field['name'] for field in desc['fields']]
    except (OSError, ValueError, KeyError, TypeError):
        return None   # no type description installed: nothing to compare with


@functools.lru_cache(maxsize=None)
def message_definition(type_name: str) -> str:
    """Full ``ros2msg`` schema text of ``type_name`` (e.g. 'mlmpc_interfaces/msg/Measurement').

    The type's own .msg text, then each nested type once (depth first, dependencies in
    sorted order, recursively) as ``\\n====...====\\nMSG: pkg/Name\\n<text>`` blocks,
    exactly as rosbag2_cpp's LocalMessageDefinitionSource builds it.
    """
    seen = set()

    def append(name, depth):
        if depth <= 0:
            raise BatchLogError(f'definition of {type_name} nests too deep (cycle at {name}?)')
        text, deps = _msg_spec(name)
        out = [text]
        for dep in deps:
            if dep not in seen:
                seen.add(dep)
                out.append('\n' + _DELIMITER + f'MSG: {dep}\n' + append(dep, depth - 1))
        return ''.join(out)

    return append(type_name, 50)


@functools.lru_cache(maxsize=None)
def type_hash(type_name: str) -> str:
    """The RIHS01 type hash rosidl installed next to the .msg (``<Name>.json``), or ''."""
    pkg, ns, name = _split_type(type_name)
    full = f'{pkg}/{ns}/{name}'
    try:
        with open(_interface_file(type_name, '.json'), encoding='utf-8') as f:
            hashes = json.load(f).get('type_hashes', [])
    except (OSError, ValueError, BatchLogError):
        return ''   # rosbag2 writes '' when it has no hash
    for entry in hashes:
        if entry.get('type_name') == full:
            return str(entry.get('hash_string', ''))
    return ''


# ------------------------------------------------------------------------------- QoS

# rmw/types.h enum values -> rmw_qos_*_policy_to_str names (what rosbag2 v9 writes).
_POLICIES = {
    'history': {0: 'system_default', 1: 'keep_last', 2: 'keep_all', 3: 'unknown'},
    'reliability': {0: 'system_default', 1: 'reliable', 2: 'best_effort', 3: 'unknown',
                    4: 'best_available'},
    'durability': {0: 'system_default', 1: 'transient_local', 2: 'volatile', 3: 'unknown',
                   4: 'best_available'},
    'liveliness': {0: 'system_default', 1: 'automatic', 2: 'manual_by_node',
                   3: 'manual_by_topic', 4: 'unknown', 5: 'best_available'},
}
# RMW_DURATION_INFINITE as rmw_time_t: what rosbag2 records for a Fast DDS publisher that
# left deadline / lifespan / lease at their defaults.
_INFINITE = {'sec': 9223372036, 'nsec': 854775807}
_QOS_DEFAULTS = {
    'history': 'keep_last', 'depth': 10, 'reliability': 'reliable', 'durability': 'volatile',
    'deadline': _INFINITE, 'lifespan': _INFINITE, 'liveliness': 'automatic',
    'liveliness_lease_duration': _INFINITE, 'avoid_ros_namespace_conventions': False,
}
_QOS_KEYS = tuple(_QOS_DEFAULTS)   # rosbag2's key order (Rosbag2QoS encode)


def _policy_name(field, value):
    names = _POLICIES[field]
    if hasattr(value, 'name') and not isinstance(value, str):   # rclpy enum member
        value = value.name
    if isinstance(value, bool):
        raise ValueError(f'QoS {field}: {value!r} is not a policy')
    if isinstance(value, int):
        if value not in names:
            raise ValueError(f'QoS {field}: unknown rmw value {value}')
        return names[value]
    if isinstance(value, str):
        name = value.strip().lower()
        if name not in names.values():
            raise ValueError(f'QoS {field}: unknown policy {value!r} '
                             f'(one of {sorted(set(names.values()))})')
        return name
    raise ValueError(f'QoS {field}: cannot interpret {value!r}')


def _rmw_time(field, value):
    if isinstance(value, dict):
        sec, nsec = int(value['sec']), int(value['nsec'])
    else:
        ns = getattr(value, 'nanoseconds', value)   # rclpy Duration, or int nanoseconds
        if isinstance(ns, bool) or not isinstance(ns, int):
            raise ValueError(f'QoS {field}: want {{sec, nsec}}, int ns or a Duration, '
                             f'got {value!r}')
        sec, nsec = divmod(ns, 1_000_000_000)
    if sec < 0 or not 0 <= nsec < 1_000_000_000:
        raise ValueError(f'QoS {field}: invalid duration sec={sec} nsec={nsec}')
    return {'sec': sec, 'nsec': nsec}


def qos_profile_dict(qos) -> dict:
    """One QoS profile as rosbag2 (metadata v9) serialises it, keys in rosbag2's order.

    ``qos`` is a dict (any of history, depth, reliability, durability, deadline, lifespan,
    liveliness, liveliness_lease_duration, avoid_ros_namespace_conventions) or any object
    with those attributes (an ``rclpy.qos.QoSProfile`` works). Policies may be names
    ('reliable', 'KEEP_LAST'), rmw ints or enum members; durations {sec, nsec}, int
    nanoseconds or objects with ``.nanoseconds``. Missing entries take what rosbag2
    records for a default Fast DDS publisher (keep_last 10, reliable, volatile, infinite
    durations, automatic liveliness).
    """
    if isinstance(qos, dict):
        unknown = set(qos) - set(_QOS_KEYS)
        if unknown:
            raise ValueError(f'QoS: unknown keys {sorted(unknown)}')
        get = qos.get
    else:
        def get(key, default=None):
            return getattr(qos, key, default)
    out = {}
    for key, default in _QOS_DEFAULTS.items():
        value = get(key, None)
        if value is None:
            value = default
        if key in _POLICIES:
            out[key] = _policy_name(key, value)
        elif key == 'depth':
            if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                raise ValueError(f'QoS depth: want a non-negative int, got {value!r}')
            out[key] = value
        elif key == 'avoid_ros_namespace_conventions':
            out[key] = bool(value)
        else:
            out[key] = _rmw_time(key, value)
    return out


class _RosbagDumper(yaml.SafeDumper):
    """Indents sequences inside mappings ('key:\\n  - item') as yaml-cpp does."""

    def increase_indent(self, flow=False, indentless=False):
        return super().increase_indent(flow, False)


def _dump_yaml(data):
    # yaml-cpp's YAML::Dump has no trailing newline.
    return yaml.dump(data, Dumper=_RosbagDumper, sort_keys=False,
                     default_flow_style=False, allow_unicode=True, width=1 << 16).rstrip('\n')


def _profiles(qos):
    if isinstance(qos, (list, tuple)):
        return [qos_profile_dict(q) for q in qos]
    return [qos_profile_dict(qos)]


def parse_qos_metadata(text) -> list:
    """The profiles of an ``offered_qos_profiles`` string (rosbag2 YAML, v9 names or older
    rmw ints) as :func:`qos_profile_dict` dicts; '' or a missing entry gives ``[]``."""
    if not text:
        return []
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ValueError(f'offered_qos_profiles is not YAML ({exc})') from None
    if isinstance(data, dict):
        data = [data]
    if not isinstance(data, list) or not all(isinstance(p, dict) for p in data):
        raise ValueError(f'offered_qos_profiles: want a list of profiles, got {text[:60]!r}')
    return [qos_profile_dict(p) for p in data]


def qos_metadata(qos) -> str:
    """The ``offered_qos_profiles`` channel-metadata string rosbag2 Jazzy writes.

    ``qos`` is one profile or a list of profiles (one per publisher), each as accepted by
    :func:`qos_profile_dict`. The result is the YAML sequence rosbag2_storage's
    ``serialize_rclcpp_qos_vector`` dumps (metadata version 9: policies as names).
    """
    return _dump_yaml(_profiles(qos))


# ---------------------------------------------------------------------------- writer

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
    Thread-safe: the node may write from several executor threads.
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
        self._topics = {}      # topic -> dict(channel, type, qos, count, seq)
        self._count = 0
        self._t_min = None
        self._t_max = None
        self._state = 'open'
        self.path.parent.mkdir(parents=True, exist_ok=True)
        try:
            self._file = open(self.tmp_path, 'wb')
        except OSError as exc:
            raise BatchLogError(f'{self.tmp_path}: cannot create batch log ({exc})') from None
        try:
            self._writer = Writer(_ChunkFlushingFile(self._file), chunk_size=int(chunk_size),
                                  compression=_compression(compression))
            self._writer.start(profile='ros2', library=LIBRARY)
        except Exception:
            self._file.close()
            raise

    # -- context manager: a clean exit finishes the file, an exception leaves the .tmp
    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        if exc_type is None:
            self.close()
        else:
            self.abort()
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

        ``qos``: one profile or a list (see :func:`qos_profile_dict`); None = defaults.
        ``definition`` / ``type_hash_str``: the schema text and RIHS01 hash to store instead
        of the installed ones (a salvaged log keeps its original schema).
        Returns the channel id. Registering the same topic again with the same type and
        QoS is a no-op; with a different one it is an error.
        """
        if _TYPE_3.match(type_name) is None:
            raise BatchLogError(f'{self.path}: topic {topic}: type {type_name!r} is not '
                                'pkg/msg/Name')
        profiles = _profiles({} if qos is None else qos)
        with self._lock:
            self._check_open()
            known = self._topics.get(topic)
            if known is not None:
                if known['type'] != type_name or known['qos'] != profiles:
                    raise BatchLogError(f'{self.path}: topic {topic} already registered as '
                                        f"{known['type']} with other QoS")
                return known['channel']
            schema_id = self._schemas.get(type_name)
            if schema_id is None:
                text = message_definition(type_name) if definition is None else definition
                schema_id = self._writer.register_schema(
                    name=type_name, encoding='ros2msg', data=text.encode('utf-8'))
                self._schemas[type_name] = schema_id
            digest = type_hash(type_name) if type_hash_str is None else type_hash_str
            channel = self._writer.register_channel(
                topic=topic, message_encoding='cdr', schema_id=schema_id,
                metadata={'offered_qos_profiles': _dump_yaml(profiles),
                          'topic_type_hash': digest})
            self._topics[topic] = {'channel': channel, 'type': type_name, 'qos': profiles,
                                   'hash': digest, 'count': 0}
            return channel

    def write(self, topic: str, cdr_bytes, log_time_ns: int, publish_time_ns=None) -> None:
        """Append one CDR message; ``log_time_ns`` is the receive time (rosbag2 recv_timestamp)."""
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
            info['count'] += 1
            # Per-channel counter from 1: MCAP reserves 0 for "no sequence".
            self._writer.add_message(channel_id=info['channel'], log_time=log_time,
                                     data=bytes(cdr_bytes), publish_time=publish_time,
                                     sequence=info['count'])
            self._count += 1
            self._t_min = log_time if self._t_min is None else min(self._t_min, log_time)
            self._t_max = log_time if self._t_max is None else max(self._t_max, log_time)

    def bag_metadata(self) -> dict:
        """The rosbag2 BagMetadata (v9) of what was written so far, as a dict."""
        start = self._t_min or 0
        duration = (self._t_max - self._t_min) if self._count else 0
        name = self.path.name
        return {
            'version': METADATA_VERSION,
            'storage_identifier': 'mcap',
            'duration': {'nanoseconds': duration},
            'starting_time': {'nanoseconds_since_epoch': start},
            'message_count': self._count,
            'topics_with_message_count': [
                {'topic_metadata': {'name': topic, 'type': info['type'],
                                    'serialization_format': 'cdr',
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
            'custom_data': dict(self._custom),
            'ros_distro': self._distro,
        }

    def close(self) -> Path:
        """Write the rosbag2 metadata record and the footer, fsync, rename to ``path``."""
        with self._lock:
            if self._state == 'closed':
                return self.path
            self._check_open()
            try:
                self._writer.add_metadata(
                    'rosbag2', {'serialized_metadata': _dump_yaml(self.bag_metadata())})
                self._writer.finish()
                self._file.flush()
                os.fsync(self._file.fileno())
                self._file.close()
                # Atomic on POSIX: readers see either no file or the complete one.
                os.replace(self.tmp_path, self.path)
                self._fsync_dir()
            except Exception as exc:
                self._abort_locked()
                raise BatchLogError(f'{self.path}: cannot finish batch log ({exc}); '
                                    f'partial data left in {self.tmp_path}') from exc
            self._state = 'closed'
            return self.path

    def abort(self) -> None:
        """Close the file handle without finishing: only the incomplete .tmp remains."""
        with self._lock:
            self._abort_locked()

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


# ---------------------------------------------------------------------------- reader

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
        head = f.read(len(_MCAP_MAGIC))
        if head != _MCAP_MAGIC:
            what = 'empty file' if size == 0 else 'bad magic bytes'
            raise BatchLogError(f'{path}: not an MCAP file ({what})')
        # Footer record (opcode 0x02, 20 content bytes) + magic closes every finished file.
        if size < 2 * len(_MCAP_MAGIC) + 29:
            raise BatchLogError(f'{path}: truncated MCAP file ({size} bytes, no footer)')
        f.seek(size - len(_MCAP_MAGIC) - 29)
        tail = f.read()
    if tail[-len(_MCAP_MAGIC):] != _MCAP_MAGIC or tail[0:9] != b'\x02\x14' + b'\x00' * 7:
        raise BatchLogError(f'{path}: truncated MCAP file (no footer: the writer did not '
                            f'finish, or the file was cut; {size} bytes)')


def read_batch_log(path) -> dict:
    """Read a finished batch log back.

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
            if header.profile != 'ros2':
                raise BatchLogError(f'{path}: MCAP profile {header.profile!r}, not ros2')
            summary = reader.get_summary()
            if summary is None:
                raise BatchLogError(f'{path}: MCAP file has no summary section')
            metadata = None
            for record in reader.iter_metadata():
                if record.name == 'rosbag2':
                    text = record.metadata.get('serialized_metadata')
                    if text is None:
                        raise BatchLogError(f"{path}: 'rosbag2' metadata record has no "
                                            "'serialized_metadata'")
                    metadata = yaml.safe_load(text)
            if not isinstance(metadata, dict):
                raise BatchLogError(f"{path}: no rosbag2 metadata record (not finished by "
                                    'BatchLogWriter/rosbag2?)')
            topics = {}
            for channel in sorted(summary.channels.values(), key=lambda c: c.id):
                schema = summary.schemas.get(channel.schema_id)
                if schema is None:
                    raise BatchLogError(f'{path}: channel {channel.topic} has no schema')
                topics[channel.topic] = {'type': schema.name, 'messages': []}
            count = 0
            for _, channel, message, decoded in reader.iter_decoded_messages(
                    log_time_order=True):
                topics[channel.topic]['messages'].append(
                    (message.log_time, message.publish_time, decoded))
                count += 1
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
