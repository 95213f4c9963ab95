"""`replay` / `auvms replay` as real processes: a bag written here is played to a real subscriber process (this
file run as a script), which must receive the same bytes, in order, at the recorded relative timing.

Run as a script, this file is that subscriber: `python test_replay.py listen OUT TOPIC=TYPE[:latched] ...` writes
one JSON line per message received (topic, wall receive time, hex bytes) to OUT.
"""
import json
import os
import signal
import subprocess
import sys
import time

import pytest

from auvms_control.tools.rosenv import scaled

pytestmark = pytest.mark.ros

T0 = 1_700_000_000_000_000_000  # ns: recorded (wall) log times


# --- the subscriber process ----------------------------------------------------------------------------------

def listener_main(argv):
    import rclpy
    import rclpy.signals
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    from auvms_sim.common.topics import message_class
    out_path, specs = argv[0], argv[1:]
    stop = []
    signal.signal(signal.SIGINT, lambda *_: stop.append(1))
    signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
    rclpy.init(signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    node = rclpy.create_node('test_listener')
    out = open(out_path, 'w')
    subs = []
    for spec in specs:
        topic, typ = spec.split('=')
        latched = typ.endswith(':latched')
        typ = typ.removesuffix(':latched')
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)

        def callback(data, topic=topic):
            out.write(json.dumps({'topic': topic, 't': time.time_ns(), 'data': data.hex()}) + '\n')
            out.flush()
        subs.append(node.create_subscription(message_class(typ), topic, callback, qos, raw=True))
    print('READY', flush=True)
    while not stop:
        rclpy.spin_once(node, timeout_sec=0.05)
    out.close()
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


# --- helpers ---------------------------------------------------------------------------------------------------

def _wait_for(predicate, timeout, what):
    deadline = time.monotonic() + scaled(timeout)
    while time.monotonic() < deadline:
        if predicate():
            return
        time.sleep(0.05)
    raise AssertionError(f'timed out after {timeout} s waiting for {what}')


def start_listener(spawn, out, *specs):
    proc = spawn([sys.executable, __file__, 'listen', out, *specs], name='listener')
    _wait_for(lambda: 'READY' in proc.output()[0] or not proc.running(), 30, 'the listener')
    assert proc.running(), proc.output()
    return proc


def received(path):
    with open(path) as f:
        return [json.loads(line) for line in f if line.strip()]


def replay_argv(*args):
    from auvms_control.tools.rosenv import entry_point_argv
    return entry_point_argv('auvms_sim.ros.replay_node:main', *args, prog='replay')


def auvms_argv(*args):
    from auvms_control.tools.rosenv import entry_point_argv
    return entry_point_argv('auvms_control.tools.cli:main', *args, prog='auvms')


def write_bag(path, with_clock=True):
    """Two bursts 0.5 s long at 20 Hz with a 1 s gap between; a latched trajectory at the start; /clock."""
    from builtin_interfaces.msg import Time
    from nav_msgs.msg import Odometry
    from rclpy.serialization import serialize_message
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from trajectory_msgs.msg import MultiDOFJointTrajectory

    from auvms_sim.wire.bag import BagWriter, qos_profile
    reliable = qos_profile()
    latched = qos_profile(durability='transient_local')
    times = [k * 50_000_000 for k in range(10)] + [1_500_000_000 + k * 50_000_000 for k in range(10)]
    msgs = []
    traj = MultiDOFJointTrajectory(joint_names=['end_effector'])
    msgs.append(('/replay_test/trajectory', 0, traj))
    for i, t in enumerate(times):
        if with_clock:
            msgs.append(('/clock', t, Clock(clock=Time(sec=t // 10**9, nanosec=t % 10**9))))
        odom = Odometry()
        odom.header.stamp.sec = i
        odom.pose.pose.position.x = 0.1 * i
        msgs.append(('/replay_test/odom', t + 1000, odom))
        js = JointState(name=['joint1', 'joint2'], position=[float(i), -float(i)])
        js.header.stamp.sec = i
        msgs.append(('/replay_test/joint_states', t + 2000, js))
    types = {'/clock': 'rosgraph_msgs/msg/Clock', '/replay_test/odom': 'nav_msgs/msg/Odometry',
             '/replay_test/joint_states': 'sensor_msgs/msg/JointState',
             '/replay_test/trajectory': 'trajectory_msgs/msg/MultiDOFJointTrajectory'}
    raw = []
    with BagWriter(path) as w:
        for topic, typ in types.items():
            if topic != '/clock' or with_clock:
                w.add_topic(topic, typ, [latched if topic.endswith('trajectory') else reliable])
        for topic, t, msg in msgs:
            data = serialize_message(msg)
            w.write(topic, data, T0 + t)
            raw.append((topic, T0 + t, data))
    return raw


SPECS = ['/clock=rosgraph_msgs/msg/Clock', '/replay_test/odom=nav_msgs/msg/Odometry',
         '/replay_test/joint_states=sensor_msgs/msg/JointState',
         '/replay_test/trajectory=trajectory_msgs/msg/MultiDOFJointTrajectory:latched']


def run_replay(spawn, *args, timeout=60):
    proc = spawn(replay_argv(*args), name='replay')
    rc = proc.wait(timeout=timeout)
    return rc, proc.output()[1]


# --- tests -----------------------------------------------------------------------------------------------------

def test_help_and_bad_input_exit_without_ros(tmp_path):
    env = {**os.environ, 'ROS_DOMAIN_ID': '0'}  # none of these may start DDS
    out = subprocess.run(replay_argv('--help'), capture_output=True, text=True, timeout=30, env=env)
    assert out.returncode == 0 and '--rate' in out.stdout and '--loop' in out.stdout
    out = subprocess.run(auvms_argv('replay', '--help'), capture_output=True, text=True, timeout=30, env=env)
    assert out.returncode == 0 and '--start' in out.stdout
    missing = tmp_path / 'nothing.mcap'
    for argv in (replay_argv(missing), auvms_argv('replay', missing)):
        out = subprocess.run(argv, capture_output=True, text=True, timeout=30, env=env)
        assert out.returncode == 2 and 'no such bag file' in out.stderr and 'Traceback' not in out.stderr
    bag = tmp_path / 'ok.mcap'
    write_bag(bag)
    out = subprocess.run(auvms_argv('replay', bag, '--rate', '0'), capture_output=True, text=True, timeout=30,
                         env=env)
    assert out.returncode == 2 and '--rate must be > 0' in out.stderr
    out = subprocess.run(auvms_argv('replay', bag, '--topics', '/nope'), capture_output=True, text=True,
                         timeout=30, env=env)
    assert out.returncode == 2 and '/nope: not in' in out.stderr and '/replay_test/odom' in out.stderr
    cut = tmp_path / 'cut.mcap'
    data = bag.read_bytes()
    cut.write_bytes(data[:len(data) // 2])
    out = subprocess.run(auvms_argv('replay', cut), capture_output=True, text=True, timeout=30, env=env)
    assert out.returncode == 2 and 'truncated' in out.stderr and '--recover' in out.stderr
    assert 'Traceback' not in out.stderr


def test_subscriber_gets_the_same_bytes_in_order_at_recorded_timing(spawn, tmp_path):
    bag = tmp_path / 'play.mcap'
    raw = write_bag(bag)
    out = tmp_path / 'got.jsonl'
    listener = start_listener(spawn, out, *SPECS)
    rate = 2.0
    rc, err = run_replay(spawn, bag, '--rate', rate, '--wait-for-subscribers')
    assert rc == 0, err
    _wait_for(lambda: len(received(out)) >= len(raw), 10, 'every message at the listener')
    listener.stop()
    got = received(out)
    for topic in {t for t, _, _ in raw}:
        want = [d.hex() for t, _, d in raw if t == topic]
        assert [g['data'] for g in got if g['topic'] == topic] == want, topic  # same bytes, same order
    # Relative timing (loose): each message arrives near its log time / rate after the first one; the 1 s gap
    # between the bursts arrives as 0.5 s.
    odom_log = [t for topic, t, _ in raw if topic == '/replay_test/odom']
    odom_rx = [g['t'] for g in got if g['topic'] == '/replay_test/odom']
    offsets = [(rx - odom_rx[0]) / 1e9 - (lt - odom_log[0]) / 1e9 / rate for rx, lt in zip(odom_rx, odom_log)]
    assert max(abs(o) for o in offsets) < 0.2, offsets
    gap = (odom_rx[10] - odom_rx[9]) / 1e9
    assert 0.4 < gap < 0.7, gap


def test_clock_from_log_times_start_offset_and_topic_filter(spawn, tmp_path):
    bag = tmp_path / 'noclock.mcap'
    raw = write_bag(bag, with_clock=False)
    out = tmp_path / 'got.jsonl'
    listener = start_listener(spawn, out, *SPECS)
    rc, err = run_replay(spawn, bag, '--start', '1.0', '--topics', '/replay_test/odom', '--clock-rate', '20',
                         '--rate', '2', '--wait-for-subscribers')
    assert rc == 0, err
    want = [d.hex() for t, lt, d in raw if t == '/replay_test/odom' and lt >= T0 + 1_000_000_000]
    _wait_for(lambda: sum(g['topic'] == '/replay_test/odom' for g in received(out)) >= len(want), 10,
              'the odometry at the listener')
    listener.stop()
    got = received(out)
    assert [g['data'] for g in got if g['topic'] == '/replay_test/odom'] == want  # from the offset on
    assert not [g for g in got if g['topic'] == '/replay_test/joint_states']  # filtered out
    from builtin_interfaces.msg import Time  # noqa: F401  (the type the clock bytes decode to)
    from rclpy.serialization import deserialize_message
    from rosgraph_msgs.msg import Clock
    clocks = [deserialize_message(bytes.fromhex(g['data']), Clock).clock for g in got if g['topic'] == '/clock']
    clock_ns = [c.sec * 10**9 + c.nanosec for c in clocks]
    first = T0 + 1_500_001_000  # the first odometry at or after --start (the second burst)
    # Made-up /clock: the log times, from the first message played, every 1/20 s of bag time.
    assert clock_ns == [first + k * 50_000_000 for k in range(len(clock_ns))]
    assert len(clock_ns) == 10  # 0.45 s of bag time played at 20 Hz: ticks at 0, 0.05, ..., 0.45 s


def test_loop_plays_again_until_sigint(spawn, tmp_path):
    bag = tmp_path / 'loop.mcap'
    raw = write_bag(bag)
    out = tmp_path / 'got.jsonl'
    listener = start_listener(spawn, out, '/replay_test/joint_states=sensor_msgs/msg/JointState')
    proc = spawn(replay_argv(bag, '--loop', '--rate', '10', '--topics', '/replay_test/joint_states',
                             '--no-clock', '--wait-for-subscribers'), name='replay')
    n = sum(t == '/replay_test/joint_states' for t, _, _ in raw)
    _wait_for(lambda: len(received(out)) >= 2 * n + 1, 30, 'a second pass')
    proc.popen.send_signal(signal.SIGINT)
    assert proc.wait(timeout=10) == 0
    listener.stop()
    got = [g['data'] for g in received(out)]
    first = [d.hex() for t, _, d in raw if t == '/replay_test/joint_states']
    assert got[:2 * n] == first + first
    assert all(g['topic'] != '/clock' for g in received(out))


def test_replays_a_bag_made_by_the_recorder(spawn, tmp_path):
    """The whole path: publisher -> recorder process -> bag -> replay process -> listener, same bytes."""
    from auvms_control.tools.rosenv import entry_point_argv
    from auvms_sim.wire.bag import BagReader
    publisher_script = os.path.join(os.path.dirname(__file__), 'test_recorder.py')
    bag = tmp_path / 'recorded.mcap'
    pub = spawn([sys.executable, publisher_script, 'publish', '--count', '100', '--rate', '100',
                 '--wait-for', '/rec_test/odom', '/rec_test/joint_states'], name='publisher')
    rec = spawn(entry_point_argv('auvms_sim.ros.recorder_node:main', '--ros-args', '-p', f'output:={bag}',
                                 '-p', 'discovery_period:=0.2', '-p', 'regex:=^/rec_test/(odom|joint_states)$',
                                 prog='recorder'), name='recorder')
    _wait_for(lambda: 'DONE' in pub.output()[0], 60, 'the publisher')
    rec.stop()  # SIGINT: finalized
    pub.stop()
    recorded = [(m.topic, m.data) for m in BagReader(bag).messages()]
    assert sorted({t for t, _ in recorded}) == ['/rec_test/joint_states', '/rec_test/odom']
    assert len(recorded) == 200
    out = tmp_path / 'got.jsonl'
    listener = start_listener(spawn, out, '/rec_test/odom=nav_msgs/msg/Odometry',
                              '/rec_test/joint_states=sensor_msgs/msg/JointState')
    rc, err = run_replay(spawn, bag, '--rate', '4', '--wait-for-subscribers')
    assert rc == 0, err
    _wait_for(lambda: len(received(out)) >= len(recorded), 10, 'every message at the listener')
    listener.stop()
    got = received(out)
    for topic in ('/rec_test/odom', '/rec_test/joint_states'):
        assert [g['data'] for g in got if g['topic'] == topic] == [d.hex() for t, d in recorded if t == topic]


def test_recover_plays_the_readable_part(spawn, tmp_path):
    from auvms_sim.wire.bag import read_recoverable
    bag = tmp_path / 'whole.mcap'
    from auvms_sim.wire.bag import BagWriter, qos_profile
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState
    with BagWriter(bag, chunk_size=600) as w:  # small chunks: a cut keeps some of them
        w.add_topic('/replay_test/joint_states', 'sensor_msgs/msg/JointState', [qos_profile()])
        for i in range(40):
            w.write('/replay_test/joint_states', serialize_message(JointState(position=[float(i)])),
                    T0 + i * 1_000_000)
    from mcap.reader import make_reader
    with open(bag, 'rb') as f:
        chunks = make_reader(f).get_summary().chunk_indexes
    cut = tmp_path / 'cut.mcap'
    cut.write_bytes(bag.read_bytes()[:chunks[len(chunks) // 2].chunk_start_offset + 20])  # into a chunk
    readable = read_recoverable(cut).message_count
    assert 0 < readable < 40
    out = tmp_path / 'got.jsonl'
    listener = start_listener(spawn, out, '/replay_test/joint_states=sensor_msgs/msg/JointState')
    rc, err = run_replay(spawn, '--recover', cut, '--no-clock', '--wait-for-subscribers')
    assert rc == 0 and 'warning' in err and 'truncated' in err, err
    _wait_for(lambda: len(received(out)) >= readable, 10, 'the readable messages')
    listener.stop()
    assert len(received(out)) == readable


if __name__ == '__main__':
    if sys.argv[1:2] == ['listen']:
        sys.exit(listener_main(sys.argv[2:]))
    sys.exit(f'usage: {sys.argv[0]} listen OUT TOPIC=TYPE[:latched] ...')
