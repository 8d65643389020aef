"""``offered_qos_profiles`` as rosbag2 (Jazzy, metadata version 9) writes it, both ways.

rosbag2_storage's ``serialize_rclcpp_qos_vector`` dumps one YAML sequence of profiles,
policies as names (v9, older bags hold rmw ints), durations as {sec, nsec}, in yaml-cpp's
style. Our own code because: rclpy has no YAML form of a profile, and rosbags'
``parse_qos`` / ``dump_qos_v9`` work on its own Qos type, turn an unknown policy into
UNKNOWN without a word, and leave the YAML text to the caller. :func:`rosbag2_yaml` is
yaml-cpp's style; the writer also dumps the bag metadata record with it.
"""
import yaml

__all__ = ['METADATA_VERSION', 'parse_qos_metadata', 'qos_metadata', 'qos_profile_dict',
           'profiles', 'rosbag2_yaml']

METADATA_VERSION = 9          # rosbag2_storage BagMetadata::version in Jazzy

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


def rosbag2_yaml(data) -> str:
    """``data`` as rosbag2's yaml-cpp ``YAML::Dump`` writes it: block style, keys in the
    given order, no trailing newline."""
    return yaml.dump(data, Dumper=_RosbagDumper, sort_keys=False,
                     default_flow_style=False, allow_unicode=True, width=1 << 16).rstrip('\n')


def profiles(qos) -> list:
    """One profile or a list of them, each as :func:`qos_profile_dict` gives it."""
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
    return rosbag2_yaml(profiles(qos))
