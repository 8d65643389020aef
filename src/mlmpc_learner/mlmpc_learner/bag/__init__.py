"""Batch logs: one MCAP file per batch, laid out as rosbag2 (Jazzy) writes it.

Pure Python (mcap, mcap_ros2, ament_index_python, yaml): no rclpy, so the learner node,
the replay tools and the tests share it. Messages are stored as the CDR bytes given,
which should be what a raw subscription received. (``rclpy.serialization.serialize_message``
with Jazzy's rmw_fastrtps_cpp appends 4 stray bytes per empty float64[] in the message,
where the wire bytes are exact; rosbags refuses such a message.) One module per role, as
rosbag2_py splits its code:

* :mod:`.msgdef`   the ``ros2msg`` schema text of a type and its hash
* :mod:`.qos_meta` ``offered_qos_profiles`` YAML (metadata v9), both ways
* :mod:`.writer`   :class:`BatchLogWriter`
* :mod:`.reader`   :func:`read_batch_log`
* :mod:`.salvage`  the scan of a cut or damaged file, and its salvaged copy
"""
from .layout import BatchLogError
from .msgdef import message_definition, type_hash
from .qos_meta import METADATA_VERSION, parse_qos_metadata, qos_metadata, qos_profile_dict
from .reader import batch_of, read_batch_log
from .salvage import ScanResult, salvage_log, salvaged_path
from .salvage import scan as scan_mcap
from .writer import DEFAULT_CHUNK_SIZE, BatchLogWriter

__all__ = [
    'BatchLogError', 'BatchLogWriter', 'DEFAULT_CHUNK_SIZE', 'METADATA_VERSION', 'ScanResult',
    'batch_of', 'message_definition', 'parse_qos_metadata', 'qos_metadata',
    'qos_profile_dict', 'read_batch_log', 'salvage_log', 'salvaged_path', 'scan_mcap',
    'type_hash',
]
