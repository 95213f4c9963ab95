"""BagWriter / BagReader without DDS: real messages (serialized by rclpy, no node), read back by our reader and
by independent ones (rosbags, mcap + mcap_ros2), schema texts, QoS metadata, truncation and corruption."""
import os
import re
import shutil

import numpy as np
import pytest
import yaml
from builtin_interfaces.msg import Duration as DurationMsg
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped, Transform, Twist, Vector3Stamped, WrenchStamped
from mcap.reader import make_reader
from nav_msgs.msg import Odometry
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import Reader as Rosbags2Reader
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint
from visualization_msgs.msg import Marker, MarkerArray

from auvms_sim.wire.bag import (
    DELIMITER, QOS_KEYS, BagError, BagReader, BagWriter, MessageDefinitions, qos_profile,
    read_recoverable)

T0 = 1_700_000_000_000_000_000  # ns, a wall-clock-like log time
PERIOD = 10_000_000  # 100 Hz
N_STEPS = 60

RELIABLE = qos_profile()
LATCHED = qos_profile(reliability='reliable', durability='transient_local')
BEST_EFFORT = qos_profile(reliability='best_effort', history='keep_last', depth=5,
                          deadline_ns=1_500_000_000)


def _stamp(msg, ns):
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(ns, 1_000_000_000)
    return msg


def make_messages(seed=0):
    """[(topic, type, qos list, log_time_ns, message)] of several real types, each with varied content."""
    rng = np.random.default_rng(seed)
    out = []
    for k in range(N_STEPS):
        sim = k * PERIOD  # sim time stamps start at 0
        t = T0 + k * PERIOD
        v = rng.normal(size=6)
        out.append(('/clock', 'rosgraph_msgs/msg/Clock', [RELIABLE], t, Clock(clock=_sec(sim))))
        odom = _stamp(Odometry(), sim)
        odom.header.frame_id = 'world'
        odom.child_frame_id = 'base_link'
        odom.pose.pose.position.x, odom.pose.pose.position.y = float(v[0]), float(v[1])
        odom.pose.covariance = [float(x) for x in rng.normal(size=36)]
        odom.twist.twist.angular.z = float(v[2])
        out.append(('/auvms/odom', 'nav_msgs/msg/Odometry', [RELIABLE], t + 1, odom))
        js = _stamp(JointState(), sim)
        js.name = ['joint1', 'joint2']
        js.position, js.velocity, js.effort = [float(v[3]), float(v[4])], [float(v[5]), 0.5], [1.0, -2.0]
        out.append(('/auvms/joint_states', 'sensor_msgs/msg/JointState', [RELIABLE, RELIABLE], t + 2, js))
        pose = _stamp(PoseStamped(), sim)
        pose.header.frame_id = 'world'
        pose.pose.orientation.w = float(np.cos(v[0]))
        out.append(('/auvms/end_effector/pose', 'geometry_msgs/msg/PoseStamped', [RELIABLE], t + 3, pose))
        wrench = _stamp(WrenchStamped(), sim)
        wrench.wrench.force.x, wrench.wrench.torque.z = float(v[1]) * 10, float(v[2])
        out.append(('/auvms/controller/body_wrench', 'geometry_msgs/msg/WrenchStamped', [BEST_EFFORT],
                    t + 4, wrench))
        err = _stamp(Vector3Stamped(), sim)
        err.vector.x = float(v[3]) * 1e-3
        out.append(('/auvms/controller/tracking_error', 'geometry_msgs/msg/Vector3Stamped', [RELIABLE],
                    t + 5, err))
        if k % 10 == 0:
            traj = _stamp(MultiDOFJointTrajectory(), sim)
            traj.joint_names = ['end_effector']
            for i in range(3):
                p = MultiDOFJointTrajectoryPoint()
                p.transforms = [Transform()]
                p.transforms[0].translation.x = float(i + k)
                p.velocities = [Twist()]
                p.accelerations = [Twist()]
                p.time_from_start = DurationMsg(sec=i, nanosec=5)
                traj.points.append(p)
            out.append(('/auvms/trajectory', 'trajectory_msgs/msg/MultiDOFJointTrajectory', [LATCHED],
                        t + 6, traj))
            ma = MarkerArray()
            for i in range(2):
                m = _stamp(Marker(), sim)
                m.ns, m.id, m.type = 'auvms', i, Marker.CUBE
                m.scale.x = m.scale.y = m.scale.z = 0.1 * (i + 1)
                m.color.a = 1.0
                ma.markers.append(m)
            out.append(('/auvms/markers', 'visualization_msgs/msg/MarkerArray', [RELIABLE], t + 7, ma))
            diag = _stamp(DiagnosticArray(), sim)
            diag.status = [DiagnosticStatus(level=DiagnosticStatus.OK, name='sim', message='ok',
                                            values=[KeyValue(key='refused', value=str(k))])]
            out.append(('/diagnostics', 'diagnostic_msgs/msg/DiagnosticArray', [RELIABLE], t + 8, diag))
    return out


def _sec(ns):
    from builtin_interfaces.msg import Time
    s, n = divmod(ns, 1_000_000_000)
    return Time(sec=s, nanosec=n)


def write_bag(path, messages, **kwargs):
    with BagWriter(path, **kwargs) as w:
        for topic, typ, qos, _, _ in messages:
            w.add_topic(topic, typ, qos)
        for topic, _, _, t, msg in messages:
            w.write(topic, RAW[id(msg)], t)
    return w


# Each message is serialized once: rclpy (Fast-CDR) leaves alignment padding uninitialized, so two
# serializations of one message may differ in their padding bytes.
RAW = {}


@pytest.fixture(scope='module')
def messages():
    msgs = make_messages()
    for *_, msg in msgs:
        RAW[id(msg)] = serialize_message(msg)
    return msgs


@pytest.fixture(scope='module')
def bag(tmp_path_factory, messages):
    path = tmp_path_factory.mktemp('bag') / 'test.mcap'
    write_bag(path, messages, chunk_size=8 * 1024)
    return path


@pytest.fixture(scope='module')
def bag_dir(tmp_path_factory, messages):
    path = tmp_path_factory.mktemp('bagdir') / 'run1'
    write_bag(path, messages)
    return path


def expected_raw(messages):
    return [(topic, typ, t, RAW[id(msg)]) for topic, typ, _, t, msg in messages]


def per_topic_counts(messages):
    counts = {}
    for topic, *_ in messages:
        counts[topic] = counts.get(topic, 0) + 1
    return counts


# --- our reader ------------------------------------------------------------------------------------------------

def test_own_reader_returns_every_message_in_order(bag, messages):
    reader = BagReader(bag)
    got = [(m.topic, m.type, m.log_time_ns, m.data) for m in reader.messages()]
    assert got == expected_raw(messages)
    assert [m.data for m in reader] == [g[3] for g in got]  # iterating the reader: the same
    assert reader.error is None and not reader.recovered
    assert {n: t.count for n, t in reader.topics.items()} == per_topic_counts(messages)
    assert reader.message_count == len(messages)
    assert reader.duration_ns == messages[-1][3] - messages[0][3]
    assert reader.profile == 'ros2'
    assert len(reader._chunks) > 3  # 8 KiB chunks: the merge over several chunks is exercised


def test_publish_time_is_header_stamp_or_receive_time(bag, messages):
    reader = BagReader(bag)
    by_key = {(m.topic, m.log_time_ns): m for m in reader.messages()}
    for topic, _, _, t, msg in messages:
        m = by_key[(topic, t)]
        if hasattr(msg, 'header'):
            assert m.publish_time_ns == msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
        elif isinstance(msg, Clock):
            assert m.publish_time_ns == msg.clock.sec * 10**9 + msg.clock.nanosec
        else:  # MarkerArray: no header of its own
            assert m.publish_time_ns == t


def test_topic_filter_and_time_window(bag, messages):
    reader = BagReader(bag)
    start, end = T0 + 10 * PERIOD, T0 + 20 * PERIOD
    got = [(m.topic, m.log_time_ns) for m in reader.messages(['/auvms/odom', '/clock'], start, end)]
    want = [(topic, t) for topic, _, _, t, _ in messages
            if topic in ('/auvms/odom', '/clock') and start <= t < end]
    assert got == want and len(want) == 20


def test_out_of_order_log_times_come_back_sorted(tmp_path):
    rng = np.random.default_rng(3)
    times = T0 + rng.permutation(400) * 1000
    with BagWriter(tmp_path / 'shuffled.mcap', chunk_size=1024) as w:
        w.add_topic('/c', 'rosgraph_msgs/msg/Clock', [RELIABLE])
        for t in times:
            w.write('/c', serialize_message(Clock(clock=_sec(int(t) - T0))), int(t))
    got = [m.log_time_ns for m in BagReader(tmp_path / 'shuffled.mcap').messages()]
    assert got == sorted(int(t) for t in times)


def test_decoded_messages_without_ros_types(bag, messages):
    reader = BagReader(bag)
    decoded = list(reader.decoded_messages(['/auvms/odom']))
    want = [msg for topic, _, _, _, msg in messages if topic == '/auvms/odom']
    assert len(decoded) == len(want)
    for (_, d), w in zip(decoded, want):
        assert d.pose.pose.position.x == w.pose.pose.position.x
        assert list(d.pose.covariance) == list(w.pose.covariance)
        assert d.child_frame_id == 'base_link'


# --- independent readers ---------------------------------------------------------------------------------------

@pytest.mark.parametrize('which', ['file', 'directory'])
def test_rosbags_deserializes_every_message(which, bag, bag_dir, messages):
    path = bag if which == 'file' else bag_dir
    want = expected_raw(messages)
    got = []
    classes = {}
    messages_by_topic = {topic: msg for topic, *_, msg in messages}
    originals = {(topic, t): msg for topic, _, _, t, msg in messages}
    # No default typestore: rosbags must build every type from the schemas in the bag (and, for the directory,
    # check them against the RIHS01 hashes in metadata.yaml).
    with AnyReader([path]) as reader:
        assert {c.topic: c.msgcount for c in reader.connections} == per_topic_counts(messages)
        for conn, t, raw in reader.messages():
            obj = reader.deserialize(raw, conn.msgtype)
            got.append((conn.topic, conn.msgtype, t, bytes(raw), obj))
            classes[conn.topic] = type(messages_by_topic[conn.topic])
            # Every field was understood: rosbags' object, serialized by rosbags and read by rclpy, is the
            # original message.
            again = deserialize_message(bytes(reader.typestore.serialize_cdr(obj, conn.msgtype)),
                                        classes[conn.topic])
            assert again == originals[(conn.topic, t)]
    assert [g[:4] for g in got] == want
    odom = [g[4] for g in got if g[0] == '/auvms/odom']
    assert [o.pose.pose.position.x for o in odom] == [
        m.pose.pose.position.x for topic, *_, m in messages if topic == '/auvms/odom']


def test_rosbags_directory_reader_reads_metadata_yaml(bag_dir, messages):
    meta = yaml.safe_load((bag_dir / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert meta['version'] == 9 and meta['storage_identifier'] == 'mcap'
    assert meta['relative_file_paths'] == ['run1_0.mcap'] and (bag_dir / 'run1_0.mcap').is_file()
    assert meta['message_count'] == len(messages)
    with Rosbags2Reader(bag_dir) as reader:
        assert reader.message_count == len(messages)
        for conn in reader.connections:
            assert conn.digest.startswith('RIHS01_')
            assert conn.ext.offered_qos_profiles  # parsed from the metadata.yaml sequence


def test_mcap_ros2_decoder_reads_every_message(bag, messages):
    from mcap_ros2.decoder import DecoderFactory
    with open(bag, 'rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert reader.get_header().profile == 'ros2'
        got = [(c.topic, s.name, m.log_time, d) for s, c, m, d in reader.iter_decoded_messages()]
    assert [g[:3] for g in got] == [(topic, typ, t) for topic, typ, _, t, _ in messages]
    stats = summary.statistics
    assert stats.message_count == len(messages)
    for (_, _, _, d), (topic, _, _, _, msg) in zip(got, messages):
        if topic == '/auvms/joint_states':
            assert list(d.name) == msg.name and list(d.position) == list(msg.position)
        elif topic == '/auvms/trajectory':
            assert [p.transforms[0].translation.x for p in d.points] == [
                p.transforms[0].translation.x for p in msg.points]
            assert d.points[2].time_from_start.sec == 2
        elif topic == '/auvms/markers':
            assert [m.scale.x for m in d.markers] == [m.scale.x for m in msg.markers]
    for ch in summary.channels.values():
        assert ch.message_encoding == 'cdr'
        assert summary.schemas[ch.schema_id].encoding == 'ros2msg'


# --- the file's contents as docs/wire_formats.md lists them -------------------------------------------------

def test_schema_texts_parse_as_ros2_message_definitions(bag):
    store = get_typestore(Stores.ROS2_JAZZY)
    with open(bag, 'rb') as f:
        summary = make_reader(f).get_summary()
    names = set()
    for schema in summary.schemas.values():
        assert re.fullmatch(r'[a-z_]+/msg/[A-Za-z0-9]+', schema.name)
        names.add(schema.name)
        text = schema.data.decode()
        parts = text.split('\n' + DELIMITER + '\nMSG: ')
        dep_names = [p.split('\n', 1)[0] for p in parts[1:]]
        assert len(dep_names) == len(set(dep_names)), f'{schema.name}: a dependency appears twice'
        types = get_types_from_msg(text, schema.name)
        # Every nested type the definitions use is defined in the text itself.
        assert schema.name in types
        assert {f'{d.split("/")[0]}/msg/{d.split("/")[1]}' for d in dep_names} | {schema.name} == set(types)
        # The same definition as the Jazzy type store's (field names and types), and the same RIHS01 hash.
        mine = get_typestore(Stores.EMPTY)
        mine.register(types)
        assert mine.hash_rihs01(schema.name) == store.hash_rihs01(schema.name)
    assert 'visualization_msgs/msg/MarkerArray' in names and len(names) == 9
    # A dependency that several fields share (builtin_interfaces/Time via Header) appears once.
    marker = next(s for s in summary.schemas.values() if s.name == 'visualization_msgs/msg/MarkerArray')
    assert marker.data.decode().count('MSG: builtin_interfaces/Time\n') == 1


def test_channel_metadata_qos_and_type_hash(bag, messages):
    want_qos = {topic: qos for topic, _, qos, _, _ in messages}
    store = get_typestore(Stores.ROS2_JAZZY)
    with open(bag, 'rb') as f:
        summary = make_reader(f).get_summary()
    assert {c.topic for c in summary.channels.values()} == set(want_qos)
    for ch in summary.channels.values():
        profiles = yaml.safe_load(ch.metadata['offered_qos_profiles'])
        assert isinstance(profiles, list) and len(profiles) == len(want_qos[ch.topic])
        for p, want in zip(profiles, want_qos[ch.topic]):
            assert list(p) == list(QOS_KEYS) and p == want
            assert p['reliability'] in ('reliable', 'best_effort') and p['durability'] in (
                'volatile', 'transient_local')
            assert p['liveliness'] == 'automatic' and isinstance(p['deadline']['sec'], int)
        schema = summary.schemas[ch.schema_id]
        assert ch.metadata['topic_type_hash'] == store.hash_rihs01(schema.name)
    wrench = next(c for c in summary.channels.values() if c.topic == '/auvms/controller/body_wrench')
    p = yaml.safe_load(wrench.metadata['offered_qos_profiles'])[0]
    assert p['history'] == 'keep_last' and p['depth'] == 5
    assert p['deadline'] == {'sec': 1, 'nsec': 500_000_000}
    inf = yaml.safe_load(next(c for c in summary.channels.values() if c.topic == '/clock')
                         .metadata['offered_qos_profiles'])[0]['lifespan']
    assert inf == {'sec': 9223372036, 'nsec': 854775807}  # RMW_DURATION_INFINITE, as rosbag2 writes it


def test_chunked_indexed_zstd_with_complete_rosbag2_metadata(bag, messages):
    with open(bag, 'rb') as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
    assert summary.chunk_indexes and all(c.compression == 'zstd' for c in summary.chunk_indexes)
    assert all(c.message_index_offsets for c in summary.chunk_indexes)
    assert summary.statistics.chunk_count == len(summary.chunk_indexes)
    serialized = yaml.safe_load(meta['rosbag2']['serialized_metadata'])
    # Every key rosbag2's BagMetadata decoder reads (a partial record would break `ros2 bag info`).
    assert set(serialized) == {'version', 'storage_identifier', 'duration', 'starting_time', 'message_count',
                               'topics_with_message_count', 'compression_format', 'compression_mode',
                               'relative_file_paths', 'files', 'custom_data', 'ros_distro'}
    assert serialized['message_count'] == len(messages)
    assert serialized['starting_time']['nanoseconds_since_epoch'] == messages[0][3]
    counts = {t['topic_metadata']['name']: t['message_count'] for t in serialized['topics_with_message_count']}
    assert counts == per_topic_counts(messages)
    for t in serialized['topics_with_message_count']:
        assert set(t['topic_metadata']) == {'name', 'type', 'serialization_format', 'offered_qos_profiles',
                                            'type_description_hash'}
    assert BagReader(bag).rosbag2_metadata == serialized


def test_definitions_resolve_nested_and_array_dependencies():
    defs = MessageDefinitions()
    text = defs.full_text('trajectory_msgs/msg/MultiDOFJointTrajectory')
    for dep in ('std_msgs/Header', 'builtin_interfaces/Time', 'trajectory_msgs/MultiDOFJointTrajectoryPoint',
                'geometry_msgs/Transform', 'geometry_msgs/Twist', 'builtin_interfaces/Duration',
                'geometry_msgs/Vector3', 'geometry_msgs/Quaternion'):
        assert text.count(f'\n{DELIMITER}\nMSG: {dep}\n') == 1, dep
    assert text.startswith(open(os.path.join(defs.share_dirs[-1], 'trajectory_msgs', 'msg',
                                             'MultiDOFJointTrajectory.msg')).read())
    assert defs.starts_with_stamp('nav_msgs/msg/Odometry') and defs.starts_with_stamp('rosgraph_msgs/Clock')
    assert not defs.starts_with_stamp('visualization_msgs/msg/MarkerArray')
    with pytest.raises(BagError, match='no definition of nosuch_msgs/msg/Thing'):
        defs.full_text('nosuch_msgs/msg/Thing')
    with pytest.raises(BagError, match='not a message type name'):
        defs.full_text('odometry')


def test_writer_refuses_bad_input(tmp_path):
    with pytest.raises(BagError, match='compression'):
        BagWriter(tmp_path / 'a.mcap', compression='gzip')
    with pytest.raises(BagError, match='QoS reliability'):
        qos_profile(reliability='sometimes')
    w = BagWriter(tmp_path / 'b.mcap')
    with pytest.raises(BagError, match='not declared'):
        w.write('/x', b'\0\1\0\0', 1)
    with pytest.raises(BagError, match='no definition'):
        w.add_topic('/x', 'nosuch_msgs/msg/Thing')
    w.close()
    with pytest.raises(BagError, match='refusing to overwrite'):
        BagWriter(tmp_path / 'b.mcap')
    (tmp_path / 'full').mkdir()
    (tmp_path / 'full' / 'f').write_text('x')
    with pytest.raises(BagError, match='not an empty directory'):
        BagWriter(tmp_path / 'full')


# --- damage -------------------------------------------------------------------------------------------------------

def test_missing_and_non_mcap_files_give_clear_errors(tmp_path):
    with pytest.raises(BagError, match='no such bag file'):
        BagReader(tmp_path / 'nothing.mcap')
    (tmp_path / 'text.mcap').write_text('hello, this is not a bag at all')
    with pytest.raises(BagError, match='not an MCAP file'):
        read_recoverable(tmp_path / 'text.mcap')
    (tmp_path / 'empty.mcap').write_bytes(b'')
    with pytest.raises(BagError, match='empty file'):
        BagReader(tmp_path / 'empty.mcap')


def _chunk_layout(path):
    """[(end offset of the chunk record, messages in it)] of a complete file."""
    with open(path, 'rb') as f:
        summary = make_reader(f).get_summary()
    layout = [(ci.chunk_start_offset + ci.chunk_length, ci) for ci in summary.chunk_indexes]
    return layout, summary


def test_truncated_file_gives_error_and_its_complete_chunks(tmp_path, bag, messages):
    data = bag.read_bytes()
    layout, summary = _chunk_layout(bag)
    all_msgs = [(m.topic, m.log_time_ns, m.data) for m in BagReader(bag).messages()]
    ends = [end for end, _ in layout]
    data_end = summary.chunk_indexes[-1].chunk_start_offset + summary.chunk_indexes[-1].chunk_length
    cuts = sorted({20, ends[0] - 1, ends[0], ends[1] + 5, (ends[2] + ends[3]) // 2, ends[-1] - 100,
                   data_end + 50, len(data) - 10, len(data) - 1})
    seen_counts = []
    for cut in cuts:
        cut_path = tmp_path / f'cut{cut}.mcap'
        cut_path.write_bytes(data[:cut])
        with pytest.raises(BagError, match='truncated') as exc:
            BagReader(cut_path)
        assert 'strict=False' in str(exc.value)
        reader = read_recoverable(cut_path)
        assert reader.recovered and reader.error and str(cut_path) in reader.error
        got = [(m.topic, m.log_time_ns, m.data) for m in reader.messages()]
        complete = [ci for end, ci in layout if end <= cut]
        # Exactly the messages of the chunks that are wholly before the cut: nothing more, nothing less.
        want_n = sum(_messages_in_chunk(bag, ci) for ci in complete)
        assert len(got) == want_n, (cut, len(got), want_n)
        assert got == all_msgs[:want_n]
        assert reader.message_count == want_n
        seen_counts.append(want_n)
    assert seen_counts[0] == 0 and seen_counts[-1] == len(messages) and len(set(seen_counts)) >= 5


def _messages_in_chunk(path, ci):
    from mcap.data_stream import ReadDataStream
    from mcap.records import Chunk, Message
    from mcap.stream_reader import breakup_chunk
    with open(path, 'rb') as f:
        f.seek(ci.chunk_start_offset + 9)
        chunk = Chunk.read(ReadDataStream(f))
    return sum(isinstance(r, Message) for r in breakup_chunk(chunk))


def test_corrupt_chunk_is_reported_and_skipped(tmp_path, bag, messages):
    layout, summary = _chunk_layout(bag)
    victim = summary.chunk_indexes[2]
    data = bytearray(bag.read_bytes())
    middle = victim.chunk_start_offset + victim.chunk_length // 2
    data[middle] ^= 0xFF
    bad = tmp_path / 'bad.mcap'
    bad.write_bytes(bytes(data))
    with pytest.raises(BagError, match=f'damaged chunk at offset {victim.chunk_start_offset}'):
        list(BagReader(bad).messages())
    reader = read_recoverable(bad)
    got = list(reader.messages())
    assert len(got) == len(messages) - _messages_in_chunk(bag, victim)
    assert reader.error and 'damaged chunk' in reader.error


def test_unfinished_writer_leaves_its_flushed_chunks_readable(tmp_path, messages):
    """What SIGKILL leaves: the file as it is on disk while the writer is open (copied without close())."""
    path = tmp_path / 'open.mcap'
    chunk_size = 4096
    w = BagWriter(path, chunk_size=chunk_size, max_chunk_age=3600)
    for topic, typ, qos, _, _ in messages:
        w.add_topic(topic, typ, qos)
    sizes = []
    for topic, _, _, t, msg in messages:
        raw = RAW[id(msg)]
        sizes.append(len(raw))
        w.write(topic, raw, t)
    snapshot = tmp_path / 'snapshot.mcap'
    shutil.copy(path, snapshot)
    reader = read_recoverable(snapshot)
    n = reader.message_count
    lost_bytes = sum(s + 31 for s in sizes[n:])
    assert w.chunks_written > 5
    assert 0 < len(messages) - n and lost_bytes < chunk_size  # only the open chunk is lost
    assert [m.data for m in reader.messages()] == [RAW[id(m[4])] for m in messages[:n]]
    # Age bound: after max_chunk_age a poll() closes the open chunk even when no message comes.
    w.max_chunk_age = 0.05
    import time
    time.sleep(0.1)
    w.poll()
    shutil.copy(path, snapshot)
    assert read_recoverable(snapshot).message_count == len(messages)
    w.close()
    assert BagReader(path).message_count == len(messages)


def test_killed_directory_bag_is_readable_without_metadata_yaml(tmp_path, messages):
    path = tmp_path / 'killed'
    w = BagWriter(path, chunk_size=2048)
    for topic, typ, qos, _, _ in messages:
        w.add_topic(topic, typ, qos)
    for topic, _, _, t, msg in messages:
        w.write(topic, RAW[id(msg)], t)
    assert not (path / 'metadata.yaml').exists()  # written on close only
    reader = read_recoverable(path)
    assert reader.recovered and 0 < reader.message_count < len(messages)
    w.close()
    assert (path / 'metadata.yaml').exists() and BagReader(path).message_count == len(messages)
