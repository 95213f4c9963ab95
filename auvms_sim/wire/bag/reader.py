"""BagReader: a bag's topics, messages and summary; strict, or recovering what a truncated file holds."""
from __future__ import annotations

import heapq
import io
import os
import struct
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

from auvms_sim.wire.bag.definitions import BagError, MAGIC, MESSAGE_ENCODING, SCHEMA_ENCODING
from auvms_sim.wire.bag.qos import qos_from_yaml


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
