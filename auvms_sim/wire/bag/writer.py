"""BagWriter: a rosbag2-compatible MCAP bag, crash-safe chunk by chunk (see the package docstring)."""
from __future__ import annotations

import os
import time
from dataclasses import dataclass
from typing import Iterable

import yaml
from mcap.writer import CompressionType, Writer

from auvms_sim.wire.bag.definitions import (
    BagError, DEFAULT_CHUNK_SIZE, DEFAULT_MAX_CHUNK_AGE, MESSAGE_ENCODING, METADATA_VERSION, MessageDefinitions,
    PROFILE, SCHEMA_ENCODING, STORAGE_ID, header_stamp_ns, normalize_type)
from auvms_sim.wire.bag.qos import QOS_KEYS, qos_to_yaml

# opcode, length, channel id, sequence, log and publish time
_MESSAGE_RECORD_OVERHEAD = 1 + 8 + 2 + 4 + 8 + 8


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
        return f'auvms wire.bag, mcap {version("mcap")}'
    except Exception:  # noqa: BLE001 - the library string is informational only
        return 'auvms wire.bag'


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
