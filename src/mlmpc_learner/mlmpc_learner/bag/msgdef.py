"""The ``ros2msg`` schema text of a ROS type, as rosbag2 (Jazzy) stores it, and its hash.

rosbag2_cpp's ``LocalMessageDefinitionSource::get_full_text`` copies the installed .msg
byte-exact and appends every nested type once. No Python library does this here:
rosbag2_py is not in the pip ROS, mcap_ros2 stores whatever text it is given, and rosbags'
``generate_msgdef`` renders a normalised text from its own type store (comments, spacing
and constant syntax lost), which is not the bytes rosbag2 writes. So the text is built
here, from the .msg files in the ament index, and checked against the built type.
"""
import functools
import json
import re
from pathlib import Path

from ament_index_python.packages import PackageNotFoundError, get_package_share_directory

from .layout import BatchLogError

__all__ = ['FULL_TYPE_NAME', 'message_definition', 'type_hash']

_DELIMITER = '=' * 80 + '\n'
# rosbag2_cpp's list; 'wstring' added because rosidl accepts it and it is never a package type.
_PRIMITIVES = frozenset((
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
    'int32', 'uint32', 'int64', 'uint64', 'string', 'wstring'))
_NAME = r'[A-Za-z][A-Za-z0-9_]*'
_TYPE_2 = re.compile(rf'^({_NAME})/({_NAME})$')
FULL_TYPE_NAME = re.compile(rf'^({_NAME})/({_NAME})/({_NAME})$')   # pkg/msg/Name
# First token of a field line: type, optional array suffix ([], [N], [<=N]),
# optional bound on strings (string<=N); then whitespace.
_FIELD_TYPE = re.compile(r'^([A-Za-z0-9_/]+)(?:<=\d+)?(?:\[[^\]]*\])?\s')
# What follows the type: a name, and '=' if the line is a constant.
_FIELD_NAME = re.compile(r'([A-Za-z][A-Za-z0-9_]*)\s*(=)?')


def _split_type(type_name):
    """'pkg/Name' or 'pkg/msg/Name' -> (pkg, 'msg', Name), as rosbag2 accepts both."""
    m = FULL_TYPE_NAME.match(type_name)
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
