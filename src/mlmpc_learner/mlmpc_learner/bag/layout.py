"""What writer, reader and salvage agree on: the rosbag2 (Jazzy) MCAP layout and the error.

The MCAP framing itself (magic, opcodes, footer size) comes from the ``mcap`` library;
only the rosbag2 conventions on top of it are named here.
"""
from mcap.reader import FOOTER_SIZE   # noqa: F401  (re-exported for the reader's check)
from mcap.writer import MCAP0_MAGIC as MAGIC   # noqa: F401

PROFILE = 'ros2'                         # MCAP header profile
SCHEMA_ENCODING = 'ros2msg'
MESSAGE_ENCODING = 'cdr'
QOS_KEY = 'offered_qos_profiles'         # channel metadata
HASH_KEY = 'topic_type_hash'             # channel metadata
METADATA_RECORD = 'rosbag2'              # metadata record written on close
METADATA_KEY = 'serialized_metadata'     # its one entry: the bag metadata YAML


class BatchLogError(Exception):
    """A batch log cannot be written or read; the message names the file and the problem."""
