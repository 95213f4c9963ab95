"""Smoke test of the ROS plumbing: two real rclpy nodes in separate processes pass messages on this run's
own domain, and the process helper (auvms_control.tools.rosenv) that the launcher and the tests share."""
import json
import os
import signal
import sys
import uuid

import pytest

from auvms_control.tools.rosenv import (NodeProcess, scaled, entry_point_argv, ros_environment, start_node,
                                  wait_for)

TALKER = r'''
import sys
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import String

topic, token = sys.argv[1:3]
rclpy.init()
node = rclpy.create_node('smoke_talker')
pub = node.create_publisher(String, topic, QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
count = 0

def tick():
    global count
    pub.publish(String(data=f'{token} {count}'))
    count += 1

node.create_timer(0.05, tick)
try:
    rclpy.spin(node)   # until SIGINT: the test stops us
except (KeyboardInterrupt, ExternalShutdownException):
    pass
print(f'published {count}')
'''

LISTENER = r'''
import json, os, sys, time
import rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import String

topic, wanted, deadline = sys.argv[1], int(sys.argv[2]), float(sys.argv[3])
rclpy.init()
node = rclpy.create_node('smoke_listener')
got = []
node.create_subscription(String, topic, lambda m: got.append(m.data),
                         QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
end = time.monotonic() + deadline
while len(got) < wanted and time.monotonic() < end:
    rclpy.spin_once(node, timeout_sec=0.1)
print(json.dumps({'received': got[:wanted], 'domain_id': node.context.get_domain_id(),
                  'discovery_range': os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE')}))
sys.exit(0 if len(got) >= wanted else 3)
'''


@pytest.mark.ros
def test_message_passes_between_two_node_processes(spawn, ros_domain_id):
    token = uuid.uuid4().hex
    topic = f'auvms_smoke_{token[:8]}'
    wanted = 5
    listener = spawn([sys.executable, '-c', LISTENER, topic, wanted, scaled(60)], name='listener')
    talker = spawn([sys.executable, '-c', TALKER, topic, token], name='talker')

    assert listener.wait(timeout=90) == 0, 'listener got fewer messages than wanted before its deadline'
    report = json.loads(listener.output()[0].strip().splitlines()[-1])
    # Both ran on this run's domain, discovery on this host only.
    assert report['domain_id'] == ros_domain_id != 0
    assert report['discovery_range'] == 'LOCALHOST'
    # The talker's own messages, in order and none lost once matched (reliable QoS).
    words = [m.split() for m in report['received']]
    assert [w[0] for w in words] == [token] * wanted
    seq = [int(w[1]) for w in words]
    assert seq == list(range(seq[0], seq[0] + wanted))

    # SIGINT alone ends an rclpy node cleanly.
    assert talker.stop(timeout=10) == 0
    assert talker.stop_signal == signal.SIGINT
    published = int(talker.output()[0].split()[-1])
    assert published >= seq[-1] + 1


def test_ros_environment_forces_localhost_and_domain():
    from auvms_control.tools.rosenv import dds_profile
    env = ros_environment({'PATH': '/bin'}, domain_id=42)
    profile = dds_profile()
    assert profile and profile.endswith('fastdds.xml') and os.path.isfile(profile)
    assert env == {'PATH': '/bin', 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST', 'ROS_DOMAIN_ID': '42',
                   'PYTHONUNBUFFERED': '1', 'FASTRTPS_DEFAULT_PROFILES_FILE': profile}
    # The user's own profile (or an empty value: Fast DDS's defaults), or another RMW: left alone.
    for base in ({'FASTRTPS_DEFAULT_PROFILES_FILE': ''}, {'FASTRTPS_DEFAULT_PROFILES_FILE': '/x.xml'},
                 {'RMW_IMPLEMENTATION': 'rmw_cyclonedds_cpp'}):
        assert ros_environment(base).get('FASTRTPS_DEFAULT_PROFILES_FILE') == base.get(
            'FASTRTPS_DEFAULT_PROFILES_FILE')
    # The user's explicit range wins; an empty one counts as unset; no domain id: left as it was.
    base = {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET', 'ROS_DOMAIN_ID': '7'}
    assert ros_environment(base)['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'SUBNET'
    assert ros_environment(base)['ROS_DOMAIN_ID'] == '7'
    assert base == {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET', 'ROS_DOMAIN_ID': '7'}  # not mutated
    assert ros_environment({'ROS_AUTOMATIC_DISCOVERY_RANGE': ''})['ROS_AUTOMATIC_DISCOVERY_RANGE'] \
        == 'LOCALHOST'
    # Default base: this process's environment, which conftest set to this run's domain.
    assert ros_environment()['ROS_DOMAIN_ID'] == os.environ['ROS_DOMAIN_ID']
    for bad in (-1, 102, 214, 233):
        with pytest.raises(ValueError, match=f'ROS_DOMAIN_ID={bad}'):
            ros_environment({}, domain_id=bad)


# A child that reports ready, then ignores the signals named in argv.
STUBBORN = r'''
import signal, sys, time
for name in sys.argv[1:]:
    signal.signal(getattr(signal, name), signal.SIG_IGN)
print('ready', flush=True)
time.sleep(600)
'''


@pytest.mark.parametrize('ignored, ended_by', [
    ((), signal.SIGINT),
    (('SIGINT',), signal.SIGTERM),
    (('SIGINT', 'SIGTERM'), signal.SIGKILL),
], ids=['sigint', 'ignores-sigint', 'ignores-sigint-and-sigterm'])
def test_stop_escalates_sigint_sigterm_sigkill(tmp_path, ignored, ended_by):
    proc = NodeProcess([sys.executable, '-c', STUBBORN, *ignored], stdout=tmp_path / 'out',
                       stderr=tmp_path / 'err')
    try:
        assert wait_for(lambda: 'ready' in proc.output()[0], timeout=30)
        rc = proc.stop(timeout=0.5)
    finally:
        proc.stop(timeout=0.1)
    assert proc.stop_signal == ended_by
    # Python dies of an unhandled KeyboardInterrupt by re-raising SIGINT, hence -SIGINT too.
    assert rc == -ended_by


GRANDPARENT = r'''
import subprocess, sys, time
child = subprocess.Popen([sys.executable, '-c', 'import time; time.sleep(600)'])
print(child.pid, flush=True)
time.sleep(600)
'''


def _alive(pid):
    try:
        with open(f'/proc/{pid}/stat') as f:
            return f.read().rsplit(')', 1)[1].split()[0] != 'Z'  # a zombie is dead, waiting for reaping
    except FileNotFoundError:
        return False


@pytest.mark.skipif(not sys.platform.startswith('linux'), reason='reads /proc')
def test_stop_ends_the_whole_process_group(tmp_path):
    with NodeProcess([sys.executable, '-c', GRANDPARENT], stdout=tmp_path / 'out') as proc:
        assert wait_for(lambda: proc.output()[0].strip(), timeout=30)
        grandchild = int(proc.output()[0])
        assert _alive(grandchild)
    assert not proc.running()
    assert wait_for(lambda: not _alive(grandchild), timeout=10)


def test_start_node_runs_an_entry_point_with_the_ros_environment(tmp_path):
    proc = start_node('auvms_control.tools.cli:main', '--help', env={'PATH': os.environ['PATH']}, domain_id=5,
                      stdout=tmp_path / 'help.out', stderr=tmp_path / 'help.err')
    assert proc.wait(timeout=60) == 0, proc.output()[1]
    assert proc.output()[0].startswith('usage: auvms')

    dump_env = [sys.executable, '-c', 'import os, json; print(json.dumps(dict(os.environ)))']
    proc = start_node(dump_env, env={'PATH': os.environ['PATH']}, domain_id=5, stdout=tmp_path / 'env')
    assert proc.wait(timeout=60) == 0
    child_env = json.loads(proc.output()[0])
    assert {k: child_env.get(k) for k in ('ROS_AUTOMATIC_DISCOVERY_RANGE', 'ROS_DOMAIN_ID',
                                          'PYTHONUNBUFFERED')} == {
        'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST', 'ROS_DOMAIN_ID': '5', 'PYTHONUNBUFFERED': '1'}


def test_entry_point_argv_forms():
    assert entry_point_argv('pkg.mod', 'a', 1) == [sys.executable, '-m', 'pkg.mod', 'a', '1']
    argv = entry_point_argv('pkg.mod:main', '--x', prog='exe')
    assert argv[:2] == [sys.executable, '-c'] and argv[3:] == ['--x']
    assert "sys.argv[0] = 'exe'" in argv[2] and 'from pkg.mod import main' in argv[2]
