"""rosbag2-compatible MCAP bags: BagWriter and BagReader (no rclpy).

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
from __future__ import annotations

import heapq
import io
import json
import os
import re
import struct
import sys
import time
import zlib
from dataclasses import dataclass, field
from typing import Iterable, Iterator, NamedTuple

import yaml
from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.reader import SeekingReader
from mcap.records import Channel, Chunk, Header, Message, Metadata, Schema
from mcap.stream_reader import CRCValidationError, breakup_chunk
from mcap.writer import CompressionType, Writer
from auvms_sim.common.stamps import NS

MAGIC = b'\x89MCAP0\r\n'
PROFILE = 'ros2'
SCHEMA_ENCODING = 'ros2msg'
MESSAGE_ENCODING = 'cdr'
STORAGE_ID = 'mcap'
METADATA_VERSION = 9  # rosbag2_bagfile_information version of Jazzy
DELIMITER = '=' * 80
DEFAULT_CHUNK_SIZE = 768 * 1024  # rosbag2's MCAP default
DEFAULT_MAX_CHUNK_AGE = 1.0  # s
_MESSAGE_RECORD_OVERHEAD = 1 + 8 + 2 + 4 + 8 + 8  # opcode, length, channel id, sequence, log and publish time

QOS_KEYS = ('history', 'depth', 'reliability', 'durability', 'deadline', 'lifespan', 'liveliness',
            'liveliness_lease_duration', 'avoid_ros_namespace_conventions')
QOS_ENUMS = {  # Jazzy's rmw_qos_*_to_str strings
    'history': ('system_default', 'keep_last', 'keep_all', 'unknown'),
    'reliability': ('system_default', 'reliable', 'best_effort', 'unknown', 'best_available'),
    'durability': ('system_default', 'transient_local', 'volatile', 'unknown', 'best_available'),
    'liveliness': ('system_default', 'automatic', 'manual_by_topic', 'unknown', 'best_available'),
}
INFINITE_NS = 2 ** 63 - 1  # RMW_DURATION_INFINITE: {sec: 9223372036, nsec: 854775807}

PRIMITIVE_TYPES = frozenset({
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16', 'int32', 'uint32',
    'int64', 'uint64', 'string', 'wstring'})
# A field line of a .msg: its type (maybe pkg/Type), optional array bounds, then the name.
_FIELD_TYPE = re.compile(r'^\s*([A-Za-z0-9_/]+)(?:\[[^\]]*\])?\s+\S', re.M)
_TYPE_NAME = re.compile(r'^([A-Za-z0-9_]+)/(?:msg/)?([A-Za-z0-9_]+)$')
_STAMP_TYPES = ('std_msgs/Header', 'builtin_interfaces/Time')


class BagError(Exception):
    """A bag that cannot be written or read as asked (missing, truncated, corrupt, unknown type...)."""


# --- message definitions -------------------------------------------------------------------------------------

def normalize_type(type_name: str) -> tuple[str, str]:
    """('pkg', 'Type') from 'pkg/msg/Type' or 'pkg/Type'."""
    m = _TYPE_NAME.match(type_name)
    if not m:
        raise BagError(f'{type_name!r} is not a message type name (pkg/msg/Type)')
    return m.group(1), m.group(2)


def default_share_dirs() -> list[str]:
    """Where .msg files are looked for: <prefix>/share of every AMENT_PREFIX_PATH entry, then sys.prefix."""
    prefixes = [p for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p] + [sys.prefix]
    dirs = []
    for prefix in prefixes:
        share = os.path.join(prefix, 'share')
        if os.path.isdir(share) and share not in dirs:
            dirs.append(share)
    return dirs


def _field_types(text: str) -> list[str]:
    """Field types of a .msg text in order (constants included; primitives included)."""
    types = []
    for line in text.splitlines():
        line = line.split('#', 1)[0]
        m = _FIELD_TYPE.match(line)
        if m:
            types.append(m.group(1))
    return types


class MessageDefinitions:
    """Reads .msg definitions and type hashes from the share directories of installed message packages."""

    def __init__(self, share_dirs: Iterable[str] | None = None):
        self.share_dirs = list(default_share_dirs() if share_dirs is None else share_dirs)
        self._texts: dict[tuple[str, str], str] = {}

    def _find(self, pkg: str, name: str, ext: str) -> str | None:
        for share in self.share_dirs:
            path = os.path.join(share, pkg, 'msg', name + ext)
            if os.path.isfile(path):
                return path
        return None

    def msg_text(self, pkg: str, name: str) -> str:
        key = (pkg, name)
        if key not in self._texts:
            path = self._find(pkg, name, '.msg')
            if path is None:
                raise BagError(f'no definition of {pkg}/msg/{name}: {pkg}/msg/{name}.msg is in none of '
                               f'{", ".join(self.share_dirs) or "(no share directories)"}')
            with open(path, encoding='utf-8') as f:
                self._texts[key] = f.read()
        return self._texts[key]

    def dependencies(self, pkg: str, name: str) -> list[str]:
        """Sorted 'pkg/Type' names of the non-primitive field types of pkg/Type (not recursive)."""
        deps = set()
        for typ in _field_types(self.msg_text(pkg, name)):
            if typ in PRIMITIVE_TYPES:
                continue
            deps.add(typ if '/' in typ else f'{pkg}/{typ}')
        return sorted(deps)

    def full_text(self, type_name: str) -> str:
        """The schema text rosbag2 stores: the .msg of type_name, then every dependency once (depth first)."""
        pkg, name = normalize_type(type_name)
        seen = set()

        def text_of(p, n):
            parts = [self.msg_text(p, n)]
            for dep in self.dependencies(p, n):
                if dep in seen:
                    continue
                seen.add(dep)
                dp, dn = normalize_type(dep)
                parts.append(f'\n{DELIMITER}\nMSG: {dep}\n')
                parts.append(text_of(dp, dn))
            return ''.join(parts)

        return text_of(pkg, name)

    def type_hash(self, type_name: str) -> str:
        """RIHS01_... of type_name from its type description JSON, '' when there is none."""
        pkg, name = normalize_type(type_name)
        path = self._find(pkg, name, '.json')
        if path is None:
            return ''
        try:
            with open(path, encoding='utf-8') as f:
                doc = json.load(f)
            for entry in doc.get('type_hashes', []):
                if entry.get('type_name') == f'{pkg}/msg/{name}':
                    return str(entry.get('hash_string', ''))
        except (OSError, ValueError, AttributeError):
            pass
        return ''

    def starts_with_stamp(self, type_name: str) -> bool:
        """True if the first field is a std_msgs/Header or builtin_interfaces/Time: its CDR starts with the
        stamp (int32 sec, uint32 nanosec right after the 4-byte encapsulation header)."""
        pkg, name = normalize_type(type_name)
        for line in self.msg_text(pkg, name).splitlines():
            line = line.split('#', 1)[0]
            m = _FIELD_TYPE.match(line)
            if not m:
                continue
            if '=' in line:  # a constant, not a field
                continue
            typ = m.group(1)
            if '/' not in typ and typ not in PRIMITIVE_TYPES:
                typ = f'{pkg}/{typ}'
            return typ in _STAMP_TYPES and '[' not in line.split()[0]
        return False


def header_stamp_ns(data: bytes) -> int | None:
    """The stamp (ns) at the start of a CDR message whose first field is a Header or Time; None if the bytes
    do not hold a plausible one."""
    if len(data) < 12 or data[0] != 0:
        return None
    if data[1] & 1:
        sec, nsec = struct.unpack_from('<iI', data, 4)
    else:
        sec, nsec = struct.unpack_from('>iI', data, 4)
    if sec < 0 or nsec >= NS:
        return None
    return sec * NS + nsec


# --- QoS -------------------------------------------------------------------------------------------------------

def _duration(ns: int | None) -> dict:
    ns = INFINITE_NS if ns is None else int(ns)
    return {'sec': ns // NS, 'nsec': ns % NS}


def qos_profile(history: str = 'unknown', depth: int = 0, reliability: str = 'reliable',
                durability: str = 'volatile', deadline_ns: int | None = None, lifespan_ns: int | None = None,
                liveliness: str = 'automatic', liveliness_lease_duration_ns: int | None = None,
                avoid_ros_namespace_conventions: bool = False) -> dict:
    """One offered_qos_profiles entry (the nine rosbag2 keys). Durations None mean infinite. The defaults are
    what DDS discovery reports for a default rclpy publisher (history and depth are not discovered)."""
    profile = {
        'history': history, 'depth': int(depth), 'reliability': reliability, 'durability': durability,
        'deadline': _duration(deadline_ns), 'lifespan': _duration(lifespan_ns), 'liveliness': liveliness,
        'liveliness_lease_duration': _duration(liveliness_lease_duration_ns),
        'avoid_ros_namespace_conventions': bool(avoid_ros_namespace_conventions),
    }
    check_qos_profile(profile)
    return profile


def check_qos_profile(profile: dict) -> dict:
    """Refuse a profile that rosbag2 could not read back (missing key, unknown enum, bad duration)."""
    if not isinstance(profile, dict):
        raise BagError(f'QoS profile must be a mapping, got {profile!r}')
    missing = [k for k in QOS_KEYS if k not in profile]
    if missing:
        raise BagError(f'QoS profile lacks {", ".join(missing)}')
    for key, allowed in QOS_ENUMS.items():
        if profile[key] not in allowed:
            raise BagError(f'QoS {key} {profile[key]!r} is not one of {", ".join(allowed)}')
    for key in ('deadline', 'lifespan', 'liveliness_lease_duration'):
        d = profile[key]
        if not (isinstance(d, dict) and set(d) == {'sec', 'nsec'}
                and all(isinstance(d[k], int) and d[k] >= 0 for k in d)):
            raise BagError(f'QoS {key} must be {{sec, nsec}} non-negative integers, got {d!r}')
    if not isinstance(profile['depth'], int) or profile['depth'] < 0:
        raise BagError(f'QoS depth must be a non-negative integer, got {profile["depth"]!r}')
    return profile


def qos_to_yaml(profiles: Iterable[dict]) -> str:
    """offered_qos_profiles text: a YAML sequence (block style, key order as rosbag2 writes it)."""
    items = [{k: check_qos_profile(p)[k] for k in QOS_KEYS} for p in profiles]
    if not items:
        return '[]'
    return yaml.safe_dump(items, default_flow_style=False, sort_keys=False).rstrip('\n')


def qos_from_yaml(text: str) -> list[dict]:
    """Parse offered_qos_profiles (a YAML sequence of the nine-key mappings)."""
    if not text:
        return []
    try:
        items = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise BagError(f'offered_qos_profiles is not YAML: {exc}') from None
    if items is None:
        return []
    if not isinstance(items, list):
        raise BagError(f'offered_qos_profiles must be a YAML sequence, got {type(items).__name__}')
    return [check_qos_profile(p) for p in items]


# --- writer ------------------------------------------------------------------------------------------------------

@dataclass
class _Topic:
    name: str
    type: str
    channel_id: int
    stamped: bool
    qos_profiles: list
    type_hash: str
    count: int = 0


_COMPRESSION = {'zstd': CompressionType.ZSTD, 'lz4': CompressionType.LZ4, 'none': CompressionType.NONE,
                '': CompressionType.NONE}


def _library_id() -> str:
    try:
        from importlib.metadata import version
        return f'auvms bag.py, mcap {version("mcap")}'
    except Exception:  # noqa: BLE001 - the library string is informational only
        return 'auvms bag.py'


class BagWriter:
    """Writes a rosbag2-compatible MCAP bag (see the module docstring for the layout).

    Use: ``w = BagWriter(path); w.add_topic('/odom', 'nav_msgs/msg/Odometry', [qos]); w.write('/odom', cdr,
    log_time_ns); ...; w.close()`` (or as a context manager). Messages are CDR bytes, written unchanged.
    """

    def __init__(self, path, compression: str = 'zstd', chunk_size: int = DEFAULT_CHUNK_SIZE,
                 max_chunk_age: float = DEFAULT_MAX_CHUNK_AGE, definitions: MessageDefinitions | None = None,
                 custom_data: dict | None = None):
        if compression not in _COMPRESSION:
            raise BagError(f'compression {compression!r}: expected zstd, lz4 or none')
        if not (isinstance(chunk_size, int) and chunk_size > 0):
            raise BagError(f'chunk_size must be a positive integer (bytes), got {chunk_size!r}')
        if not max_chunk_age > 0:
            raise BagError(f'max_chunk_age must be > 0 s, got {max_chunk_age!r}')
        path = os.fspath(path)
        if path.endswith('.mcap'):
            self.directory = None
            self.path = path
        else:
            self.directory = path.rstrip(os.sep) or path
            if os.path.exists(self.directory) and (not os.path.isdir(self.directory)
                                                   or os.listdir(self.directory)):
                raise BagError(f'{self.directory}: exists and is not an empty directory; '
                               f'choose a new bag directory')
            self.path = os.path.join(self.directory, os.path.basename(self.directory) + '_0.mcap')
        if os.path.exists(self.path):
            raise BagError(f'{self.path}: exists; refusing to overwrite a recording')
        parent = os.path.dirname(self.path)
        if parent:
            os.makedirs(parent, exist_ok=True)
        self.compression = 'none' if compression == '' else compression
        self.chunk_size = chunk_size
        self.max_chunk_age = float(max_chunk_age)
        self.definitions = definitions or MessageDefinitions()
        self.custom_data = {str(k): str(v) for k, v in (custom_data or {}).items()}
        self._topics: dict[str, _Topic] = {}
        self._schemas: dict[str, int] = {}
        self._chunk_bytes = 0
        self._chunk_opened = None  # time.monotonic() of the open chunk's first message
        self.chunks_written = 0
        self.message_count = 0
        self.bytes_written = 0  # message payload bytes
        self.start_ns = None
        self.end_ns = None
        self.closed = False
        try:
            self._file = open(self.path, 'xb')
        except OSError as exc:
            raise BagError(f'{self.path}: cannot create: {exc.strerror}') from None
        # Chunks are closed here (size/age), not by the mcap writer: its own size limit is never reached.
        self._mcap = Writer(self._file, chunk_size=2 ** 62, compression=_COMPRESSION[compression])
        self._mcap.start(profile=PROFILE, library=_library_id())
        self._file.flush()

    # topics
    def add_topic(self, topic: str, type_name: str, qos_profiles: Iterable[dict] = (),
                  type_hash: str | None = None) -> None:
        """Declare a topic (its channel and, once per type, its schema). qos_profiles: one dict per publisher
        (see qos_profile()). type_hash: as the publisher announced it; default from the type's JSON."""
        if self.closed:
            raise BagError(f'{self.path}: closed')
        if topic in self._topics:
            known = self._topics[topic]
            if known.type != _full_type(type_name):
                raise BagError(f'{topic}: already recorded as {known.type}, not {type_name}')
            return
        full = _full_type(type_name)
        profiles = [dict(p) for p in qos_profiles]
        qos_text = qos_to_yaml(profiles)
        schema_id = self._schemas.get(full)
        if schema_id is None:
            text = self.definitions.full_text(full)
            schema_id = self._mcap.register_schema(name=full, encoding=SCHEMA_ENCODING,
                                                   data=text.encode('utf-8'))
            self._schemas[full] = schema_id
        if type_hash is None:
            type_hash = self.definitions.type_hash(full)
        channel_id = self._mcap.register_channel(
            topic=topic, message_encoding=MESSAGE_ENCODING, schema_id=schema_id,
            metadata={'offered_qos_profiles': qos_text, 'topic_type_hash': type_hash or ''})
        self._topics[topic] = _Topic(topic, full, channel_id, self.definitions.starts_with_stamp(full),
                                     profiles, type_hash or '')

    def has_topic(self, topic: str) -> bool:
        return topic in self._topics

    @property
    def counts(self) -> dict[str, int]:
        """Messages written per topic."""
        return {t.name: t.count for t in self._topics.values()}

    # messages
    def write(self, topic: str, data: bytes, log_time_ns: int, publish_time_ns: int | None = None) -> None:
        """Append one serialized (CDR) message. log_time_ns: receive time; publish_time_ns default: the header
        stamp for stamped types, else log_time_ns."""
        t = self._topics.get(topic)
        if t is None:
            raise BagError(f'{topic}: not declared (add_topic first)')
        if self.closed:
            raise BagError(f'{self.path}: closed')
        if publish_time_ns is None:
            stamp = header_stamp_ns(data) if t.stamped else None
            publish_time_ns = log_time_ns if stamp is None else stamp
        t.count += 1
        self._mcap.add_message(t.channel_id, log_time_ns, data, publish_time_ns, t.count & 0xFFFFFFFF)
        n = len(data)
        self.message_count += 1
        self.bytes_written += n
        if self.start_ns is None or log_time_ns < self.start_ns:
            self.start_ns = log_time_ns
        if self.end_ns is None or log_time_ns > self.end_ns:
            self.end_ns = log_time_ns
        self._chunk_bytes += _MESSAGE_RECORD_OVERHEAD + n
        now = time.monotonic()
        if self._chunk_opened is None:
            self._chunk_opened = now
        if self._chunk_bytes >= self.chunk_size or now - self._chunk_opened >= self.max_chunk_age:
            self.flush()

    def poll(self) -> None:
        """Close the open chunk if it is older than max_chunk_age (call periodically when input may pause)."""
        if self._chunk_opened is not None and time.monotonic() - self._chunk_opened >= self.max_chunk_age:
            self.flush()

    def flush(self) -> None:
        """Close the open chunk (if it holds messages) and hand everything to the OS."""
        if self.closed:
            return
        if self._chunk_opened is not None:
            self.chunks_written += 1
        self._mcap.flush()
        self._chunk_bytes = 0
        self._chunk_opened = None

    # close
    def metadata(self) -> dict:
        """The rosbag2 BagMetadata (version 9) of what was written so far."""
        start = self.start_ns or 0
        duration = (self.end_ns - self.start_ns) if self.start_ns is not None else 0
        name = os.path.basename(self.path)
        topics = [{
            'topic_metadata': {
                'name': t.name, 'type': t.type, 'serialization_format': MESSAGE_ENCODING,
                'offered_qos_profiles': [{k: p[k] for k in QOS_KEYS} for p in t.qos_profiles],
                'type_description_hash': t.type_hash,
            },
            'message_count': t.count,
        } for t in self._topics.values()]
        return {
            'version': METADATA_VERSION,
            'storage_identifier': STORAGE_ID,
            'duration': {'nanoseconds': duration},
            'starting_time': {'nanoseconds_since_epoch': start},
            'message_count': self.message_count,
            'topics_with_message_count': topics,
            'compression_format': '',  # chunk compression is the storage's, not rosbag2's
            'compression_mode': '',
            'relative_file_paths': [name],
            'files': [{'path': name, 'starting_time': {'nanoseconds_since_epoch': start},
                       'duration': {'nanoseconds': duration}, 'message_count': self.message_count}],
            'custom_data': dict(self.custom_data),
            'ros_distro': os.environ.get('ROS_DISTRO') or 'jazzy',
        }

    def close(self) -> None:
        """Finalize: last chunk, rosbag2 metadata record, summary, footer; metadata.yaml for a directory."""
        if self.closed:
            return
        self.flush()
        meta = self.metadata()
        text = yaml.safe_dump(meta, default_flow_style=False, sort_keys=False)
        self._mcap.add_metadata('rosbag2', {'serialized_metadata': text})
        self._mcap.finish()
        self._file.close()
        self.closed = True
        if self.directory is not None:
            target = os.path.join(self.directory, 'metadata.yaml')
            tmp = target + '.tmp'
            with open(tmp, 'w', encoding='utf-8') as f:
                yaml.safe_dump({'rosbag2_bagfile_information': meta}, f, default_flow_style=False,
                               sort_keys=False)
            os.replace(tmp, target)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _full_type(type_name: str) -> str:
    pkg, name = normalize_type(type_name)
    return f'{pkg}/msg/{name}'


# --- reader ------------------------------------------------------------------------------------------------------

class BagMessage(NamedTuple):
    topic: str
    type: str
    log_time_ns: int
    data: bytes
    publish_time_ns: int


@dataclass
class TopicInfo:
    name: str
    type: str
    count: int
    qos_profiles: list = field(default_factory=list)
    type_hash: str = ''
    message_encoding: str = MESSAGE_ENCODING
    schema_encoding: str = SCHEMA_ENCODING


@dataclass
class _ChunkRef:
    offset: int  # of the Chunk record
    length: int  # record body length
    start_ns: int
    end_ns: int


def resolve_bag_file(path) -> str:
    """The .mcap file of a bag given as a file or a rosbag2 directory."""
    path = os.fspath(path)
    if os.path.isdir(path):
        files = []
        meta = os.path.join(path, 'metadata.yaml')
        if os.path.isfile(meta):
            try:
                with open(meta, encoding='utf-8') as f:
                    info = yaml.safe_load(f)['rosbag2_bagfile_information']
                files = [os.path.join(path, os.path.basename(p)) for p in info['relative_file_paths']]
            except (OSError, yaml.YAMLError, KeyError, TypeError) as exc:
                raise BagError(f'{meta}: not a rosbag2 metadata file ({exc})') from None
        else:  # a directory whose recorder was killed before writing metadata.yaml
            files = sorted(os.path.join(path, f) for f in os.listdir(path) if f.endswith('.mcap'))
        if not files:
            raise BagError(f'{path}: no .mcap file in this bag directory')
        if len(files) > 1:
            raise BagError(f'{path}: split bags ({len(files)} files) are not supported')
        path = files[0]
    if not os.path.exists(path):
        raise BagError(f'{path}: no such bag file')
    if not os.path.isfile(path):
        raise BagError(f'{path}: not a file')
    return path


class BagReader:
    """Reads an MCAP bag (ours or any ros2-profile MCAP): topics, counts and messages in log-time order.

    strict=True (default): the file must be complete (footer and summary); a truncated or corrupt file raises
    BagError saying what is wrong. strict=False: such a file is read by scanning its records; every complete,
    CRC-valid chunk is read, ``self.error`` says what was wrong and where, ``self.recovered`` is True.
    """

    def __init__(self, path, strict: bool = True):
        self.path = resolve_bag_file(path)
        self.strict = strict
        self.error: str | None = None
        self.recovered = False
        self.profile = ''
        self.rosbag2_metadata: dict | None = None
        self._schemas: dict[int, Schema] = {}
        self._channels: dict[int, Channel] = {}
        self._counts: dict[int, int] = {}
        self._chunks: list[_ChunkRef] = []
        self._loose: list[Message] = []  # messages outside chunks (unchunked files)
        self._summary = None
        self.start_ns = 0
        self.end_ns = 0
        self.size = os.path.getsize(self.path)
        with open(self.path, 'rb') as f:
            head = f.read(8)
        if head != MAGIC:  # not recoverable either: nothing says this is MCAP at all
            raise BagError(f'{self.path}: ' + ('empty file' if not head else 'not an MCAP file (bad magic)'))
        try:
            self._open_indexed()
        except BagError as exc:
            if strict:
                raise BagError(f'{exc}; the complete chunks before the damage can be read with '
                               f'strict=False (auvms replay --recover)') from None
            self.error = str(exc)
            self.recovered = True
            self._scan()

    # opening
    def _open_indexed(self):
        with open(self.path, 'rb') as f:
            if self.size < 8 + 9 + 8:
                raise BagError(f'{self.path}: truncated ({self.size} bytes: not even a header)')
            f.seek(-8, os.SEEK_END)
            if f.read(8) != MAGIC:
                raise BagError(f'{self.path}: truncated or not finalized (no MCAP footer at the end; was the '
                               f'recorder killed?)')
            try:
                f.seek(0)
                reader = SeekingReader(f, validate_crcs=True)
                self.profile = reader.get_header().profile
                summary = reader.get_summary()
            except (McapError, struct.error, ValueError, EOFError, IndexError, KeyError) as exc:
                raise BagError(f'{self.path}: corrupt summary section ({type(exc).__name__} {exc})') from None
        if summary is None or not summary.chunk_indexes:
            # A complete file without index: a linear scan reads it (not an error).
            self._scan()
            return
        self._summary = summary
        self._schemas = dict(summary.schemas)
        self._channels = dict(summary.channels)
        if summary.statistics is not None:
            self._counts = dict(summary.statistics.channel_message_counts)
            self.start_ns = summary.statistics.message_start_time
            self.end_ns = summary.statistics.message_end_time
        self._chunks = [_ChunkRef(ci.chunk_start_offset, ci.chunk_length - 9, ci.message_start_time,
                                  ci.message_end_time) for ci in summary.chunk_indexes]
        if summary.statistics is None:
            self.start_ns = min(c.start_ns for c in self._chunks)
            self.end_ns = max(c.end_ns for c in self._chunks)
        for mi in summary.metadata_indexes:
            if mi.name == 'rosbag2':
                self._read_rosbag2_metadata(mi.offset)

    def _read_rosbag2_metadata(self, offset):
        try:
            with open(self.path, 'rb') as f:
                f.seek(offset)
                op, length = struct.unpack('<BQ', f.read(9))
                if op != Opcode.METADATA:
                    return
                rec = Metadata.read(ReadDataStream(io.BytesIO(f.read(length))))
            self.rosbag2_metadata = yaml.safe_load(rec.metadata.get('serialized_metadata', '')) or None
        except (OSError, struct.error, yaml.YAMLError, McapError):
            self.rosbag2_metadata = None

    def _scan(self):
        """Read the records one by one from the start; stop at the first damaged one."""
        problems = []
        with open(self.path, 'rb') as f:
            pos = 8
            size = self.size
            while True:
                if pos == size:
                    problems.append(f'file ends at offset {pos} without a footer')
                    break
                if size - pos < 9:
                    problems.append(f'truncated record header at offset {pos}')
                    break
                f.seek(pos)
                op, length = struct.unpack('<BQ', f.read(9))
                if pos + 9 + length > size:
                    problems.append(f'record (opcode 0x{op:02x}) at offset {pos} is cut: it needs '
                                    f'{9 + length} bytes, {size - pos} remain')
                    break
                if op == Opcode.FOOTER:
                    break
                if op in (Opcode.CHUNK, Opcode.SCHEMA, Opcode.CHANNEL, Opcode.MESSAGE, Opcode.HEADER):
                    body = f.read(length)
                    try:
                        self._scan_record(op, body, pos, length)
                    except (McapError, CRCValidationError, struct.error, ValueError, EOFError,
                            IndexError, UnicodeDecodeError, zlib.error) as exc:
                        problems.append(f'damaged record (opcode 0x{op:02x}) at offset {pos}: {exc}; skipped')
                elif op == 0:
                    problems.append(f'invalid record (opcode 0x{op:02x}) at offset {pos}')
                    break
                pos += 9 + length
        if self._chunks or self._loose:
            times = [c.start_ns for c in self._chunks] + [m.log_time for m in self._loose]
            ends = [c.end_ns for c in self._chunks] + [m.log_time for m in self._loose]
            self.start_ns, self.end_ns = min(times), max(ends)
        if problems and self.error is None:
            self.error = f'{self.path}: ' + '; '.join(problems)
        elif problems:
            self.error += '; ' + '; '.join(problems)

    def _scan_record(self, op, body, pos, length):
        stream = ReadDataStream(io.BytesIO(body))
        if op == Opcode.HEADER:
            self.profile = Header.read(stream).profile
        elif op == Opcode.SCHEMA:
            s = Schema.read(stream)
            self._schemas[s.id] = s
        elif op == Opcode.CHANNEL:
            c = Channel.read(stream)
            self._channels[c.id] = c
        elif op == Opcode.MESSAGE:
            m = Message.read(stream, length)
            self._loose.append(m)
            self._counts[m.channel_id] = self._counts.get(m.channel_id, 0) + 1
        elif op == Opcode.CHUNK:
            chunk = Chunk.read(stream)
            records = breakup_chunk(chunk, validate_crc=True)
            counts = {}
            for r in records:
                if isinstance(r, Schema):
                    self._schemas[r.id] = r
                elif isinstance(r, Channel):
                    self._channels[r.id] = r
                elif isinstance(r, Message):
                    counts[r.channel_id] = counts.get(r.channel_id, 0) + 1
            for cid, n in counts.items():
                self._counts[cid] = self._counts.get(cid, 0) + n
            if counts:
                self._chunks.append(_ChunkRef(pos, length, chunk.message_start_time, chunk.message_end_time))

    # info
    def _type_of(self, channel: Channel) -> str:
        schema = self._schemas.get(channel.schema_id)
        return schema.name if schema is not None else ''

    @property
    def topics(self) -> dict[str, TopicInfo]:
        """Topic name -> TopicInfo (type, message count, offered QoS, type hash)."""
        out = {}
        for cid, ch in self._channels.items():
            try:
                qos = qos_from_yaml(ch.metadata.get('offered_qos_profiles', ''))
            except BagError:
                qos = []
            schema = self._schemas.get(ch.schema_id)
            info = out.get(ch.topic)
            if info is None:
                out[ch.topic] = TopicInfo(ch.topic, self._type_of(ch), self._counts.get(cid, 0), qos,
                                          ch.metadata.get('topic_type_hash', ''), ch.message_encoding,
                                          schema.encoding if schema else '')
            else:
                info.count += self._counts.get(cid, 0)
        return out

    @property
    def message_count(self) -> int:
        return sum(n for cid, n in self._counts.items() if cid in self._channels)

    @property
    def duration_ns(self) -> int:
        return self.end_ns - self.start_ns if self.message_count else 0

    def schema_text(self, topic: str) -> str:
        for ch in self._channels.values():
            if ch.topic == topic:
                s = self._schemas.get(ch.schema_id)
                return s.data.decode('utf-8') if s else ''
        raise BagError(f'{topic}: not in {self.path}')

    def describe(self) -> str:
        """A `ros2 bag info`-like text."""
        lines = [f'Files:    {self.path}',
                 f'Size:     {self.size} B',
                 f'Duration: {self.duration_ns / 1e9:.3f} s',
                 f'Messages: {self.message_count}',
                 f'Chunks:   {len(self._chunks)}']
        if self.error:
            lines.append(f'Damaged:  {self.error}')
        for name, t in sorted(self.topics.items()):
            lines.append(f'  {name}  {t.type}  {t.count} msgs  {len(t.qos_profiles)} publisher QoS')
        return '\n'.join(lines)

    # messages
    def messages(self, topics: Iterable[str] | None = None, start_ns: int | None = None,
                 end_ns: int | None = None) -> Iterator[BagMessage]:
        """Messages (topic, type, log_time_ns, data, publish_time_ns) in log-time order; topics: filter by
        name; start_ns inclusive, end_ns exclusive. A damaged chunk met while reading raises BagError in
        strict mode and is skipped (and noted in self.error) otherwise."""
        wanted = None if topics is None else set(topics)
        cids = {cid for cid, ch in self._channels.items() if wanted is None or ch.topic in wanted}
        channels = self._channels
        types = {cid: self._type_of(ch) for cid, ch in channels.items()}
        # A merge like mcap's own reader: a chunk is opened when its start time comes up, so the output is in
        # global log-time order even where chunks overlap in time.
        heap = []
        seq = 0
        for c in self._chunks:
            if end_ns is not None and c.start_ns >= end_ns:
                continue
            if start_ns is not None and c.end_ns < start_ns:
                continue
            heap.append((c.start_ns, 0, seq, c))
            seq += 1
        for m in self._loose:
            heap.append((m.log_time, 1, seq, m))
            seq += 1
        heapq.heapify(heap)
        with open(self.path, 'rb') as f:
            while heap:
                t, kind, _, item = heapq.heappop(heap)
                if isinstance(item, _ChunkRef):
                    for m in self._read_chunk(f, item):
                        heapq.heappush(heap, (m.log_time, 1, seq, m))
                        seq += 1
                    continue
                m = item
                if m.channel_id not in cids:
                    continue
                if start_ns is not None and m.log_time < start_ns:
                    continue
                if end_ns is not None and m.log_time >= end_ns:
                    continue
                yield BagMessage(channels[m.channel_id].topic, types[m.channel_id], m.log_time, m.data,
                                 m.publish_time)

    def __iter__(self) -> Iterator[BagMessage]:
        return self.messages()

    def _read_chunk(self, f, ref: _ChunkRef) -> list:
        try:
            f.seek(ref.offset)
            op, length = struct.unpack('<BQ', f.read(9))
            if op != Opcode.CHUNK:
                raise McapError(f'expected a chunk record, found opcode 0x{op:02x}')
            chunk = Chunk.read(ReadDataStream(io.BytesIO(f.read(length))))
            return [r for r in breakup_chunk(chunk, validate_crc=True) if isinstance(r, Message)]
        except (McapError, CRCValidationError, struct.error, ValueError, EOFError, zlib.error) as exc:
            msg = f'{self.path}: damaged chunk at offset {ref.offset}: {exc}'
            if self.strict and not self.recovered:
                raise BagError(msg) from None
            self.error = msg if self.error is None else f'{self.error}; {msg}'
            return []

    def decoded_messages(self, topics: Iterable[str] | None = None, start_ns: int | None = None,
                         end_ns: int | None = None):
        """(BagMessage, decoded object) pairs, decoded from the bag's own schemas (mcap_ros2, no ROS
        install needed). The objects have the message's fields as attributes (msg.header.stamp.sec)."""
        from mcap_ros2.decoder import DecoderFactory
        factory = DecoderFactory()
        by_topic = {}
        for ch in self._channels.values():
            by_topic[ch.topic] = factory.decoder_for(ch.message_encoding, self._schemas.get(ch.schema_id))
        for m in self.messages(topics, start_ns, end_ns):
            decode = by_topic.get(m.topic)
            if decode is None:
                raise BagError(f'{m.topic}: no ros2msg schema to decode {m.type}')
            yield m, decode(m.data)


def read_recoverable(path) -> BagReader:
    """Open a bag, reading what can be read of a truncated or damaged one (see BagReader.error)."""
    return BagReader(path, strict=False)


def main(argv=None) -> int:
    """`python -m auvms_sim.wire.bag BAG...`: print what a bag holds (like `ros2 bag info`)."""
    import argparse
    parser = argparse.ArgumentParser(prog='python -m auvms_sim.wire.bag', description=main.__doc__)
    parser.add_argument('bags', nargs='+', metavar='BAG', help='.mcap file or rosbag2 directory')
    args = parser.parse_args(argv)
    rc = 0
    for path in args.bags:
        try:
            reader = read_recoverable(path)
        except BagError as exc:
            print(f'error: {exc}', file=sys.stderr)
            rc = 2
            continue
        print(reader.describe())
        if reader.error:
            rc = 1
    return rc


if __name__ == '__main__':
    sys.exit(main())
