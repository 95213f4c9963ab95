"""rosbag2-compatible MCAP bags: BagWriter and BagReader (no rclpy).

Modules: ``definitions`` (schema text, type hashes, format constants), ``qos`` (offered_qos_profiles),
``writer``, ``reader``, ``info`` (``python -m auvms_sim.wire.bag BAG``).

What a written file holds (docs/wire_formats.md; the layout rosbag2's MCAP storage plugin writes in Jazzy):

* profile ``ros2``; one Schema per message type, named ``pkg/msg/Type``, encoding ``ros2msg``, whose text is the
  type's ``.msg`` followed by each dependency once, depth first in name order, as ``\\n`` + 80 ``=`` +
  ``\\nMSG: pkg/Type\\n`` + its ``.msg`` (the definitions are read from ``<prefix>/share/<pkg>/msg/`` of the
  venv's ``sys.prefix`` and every ``AMENT_PREFIX_PATH`` entry);
* one Channel per topic, message encoding ``cdr``, metadata ``offered_qos_profiles`` (a YAML sequence, one
  entry per publisher, the nine rosbag2 keys with Jazzy string enums) and ``topic_type_hash`` (RIHS01, from
  ``share/<pkg>/msg/<Type>.json``, or as the publisher announced it);
* Messages with log time = receive time (ns) and publish time = the message's header stamp (types whose first
  field is a ``std_msgs/Header`` or a ``builtin_interfaces/Time``, e.g. ``rosgraph_msgs/Clock``), else the
  receive time;
* zstd-compressed chunks, message indexes, and on close a ``rosbag2`` Metadata record (the complete
  ``BagMetadata`` YAML, ``serialized_metadata``) and the summary (schemas, channels, statistics, chunk and
  metadata indexes).

Output layout: a path ending in ``.mcap`` is written as that single file; any other path is a rosbag2 bag
directory ``<path>/<name>_0.mcap`` with ``<path>/metadata.yaml`` (``rosbag2_bagfile_information`` version 9),
written on close. Both open with ``ros2 bag``, rosbags and Foxglove.

Crash safety: a chunk is closed and handed to the OS as soon as it holds ``chunk_size`` bytes of messages or
its first message is ``max_chunk_age`` seconds old (checked on every write and on ``poll()``). A process
killed with SIGKILL therefore loses only the open chunk: at most ``chunk_size`` bytes (768 KiB) and at most
``max_chunk_age`` (1 s) plus the caller's poll period of messages. ``BagReader(path, strict=False)`` reads such
a file (no footer, no summary) by scanning its complete chunks.
"""

from auvms_sim.wire.bag.definitions import (  # noqa: F401 - the package's public names
    DEFAULT_CHUNK_SIZE, DEFAULT_MAX_CHUNK_AGE, DELIMITER, MAGIC, MESSAGE_ENCODING, METADATA_VERSION, PRIMITIVE_TYPES,
    PROFILE, SCHEMA_ENCODING, STORAGE_ID, BagError, MessageDefinitions, default_share_dirs, header_stamp_ns,
    normalize_type)
from auvms_sim.wire.bag.qos import (  # noqa: F401
    INFINITE_NS, QOS_ENUMS, QOS_KEYS, check_qos_profile, qos_from_yaml, qos_profile, qos_to_yaml)
from auvms_sim.wire.bag.writer import BagWriter  # noqa: F401
from auvms_sim.wire.bag.reader import BagMessage, BagReader, TopicInfo, read_recoverable, resolve_bag_file  # noqa: F401
from auvms_sim.wire.bag.info import main  # noqa: F401
