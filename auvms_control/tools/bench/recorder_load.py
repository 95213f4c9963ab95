"""recorder_msgs_per_s: the recorder alone against a publisher process of nav_msgs/Odometry, rates tried in turn
until it loses messages (or the publisher cannot go faster)."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import time

from auvms_sim.common.stamps import NS

from auvms_control.tools.bench.ros_side import NAMESPACE, RECORDER_STATUS, RosSide
from auvms_control.tools.rosenv import NodeProcess

LOAD_TOPIC = '/auvms_bench/load'
RECORDER_RATES = (1000, 1400, 2000, 2800, 4000, 5600, 8000, 11000, 16000, 22000, 32000, 45000, 64000)


def _load_main():
    """Publisher process of the recorder benchmark: 'RATE SECONDS' on stdin -> publishes nav_msgs/Odometry on
    LOAD_TOPIC at RATE for SECONDS, then prints {"sent", "seconds", "achieved"} as a JSON line."""
    import rclpy
    from nav_msgs.msg import Odometry
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    rclpy.init()
    node = rclpy.create_node('auvms_bench_load', start_parameter_services=False)
    pub = node.create_publisher(Odometry, LOAD_TOPIC, QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
    msg = Odometry()
    msg.header.frame_id, msg.child_frame_id = 'world', 'base_link'
    msg.pose.pose.position.x, msg.twist.twist.linear.x = 1.0, 0.5
    deadline = time.monotonic() + 30.0
    while pub.get_subscription_count() < 1 and time.monotonic() < deadline:
        time.sleep(0.05)
    print(json.dumps({'ready': pub.get_subscription_count() >= 1}), flush=True)
    try:
        _publish_on_request(pub, msg)
    except KeyboardInterrupt:
        pass
    node.destroy_node()
    rclpy.try_shutdown()


def _publish_on_request(pub, msg):
    clock = time.perf_counter
    for line in sys.stdin:
        rate, seconds = float(line.split()[0]), float(line.split()[1])
        n = max(1, int(rate * seconds))
        k = 0
        t0 = clock()
        while k < n:
            due = min(n, int((clock() - t0) * rate) + 1)
            while k < due:
                msg.header.stamp.nanosec = k % NS
                pub.publish(msg)
                k += 1
            wait = k / rate - (clock() - t0)
            if wait > 2e-4:
                time.sleep(wait)
        elapsed = clock() - t0
        print(json.dumps({'sent': n, 'seconds': elapsed, 'achieved': n / elapsed}), flush=True)


def bench_recorder(ros: RosSide, env: dict, log_dir: str, seconds: float = 2.0,
                   max_rate: float = RECORDER_RATES[-1]) -> dict:
    from auvms_control.tools import launch
    log_dir = os.path.join(log_dir, 'recorder')
    os.makedirs(log_dir, exist_ok=True)
    ros.status.clear()
    launcher = launch.Launcher(None, NAMESPACE, ('recorder',), {'recorder': {
        'output': os.path.join(log_dir, 'load.mcap'), 'topics': [LOAD_TOPIC], 'diagnostics_period': 0.2,
        'discovery_period': 0.2}}, log_dir=log_dir, env=env)
    launcher.start()
    pub = NodeProcess([sys.executable, '-c',
                       'from auvms_control.tools.bench.recorder_load import _load_main; _load_main()'], env=env,
                      name='load', stdin=subprocess.PIPE, stdout=subprocess.PIPE)
    steps = []
    best, limit, error = None, None, None

    def recorded():
        st = ros.status.get(RECORDER_STATUS)
        return None if st is None else int(st[1].get(LOAD_TOPIC, 0))

    def settled(expected, timeout=10.0):
        """The recorder's count once it reaches ``expected`` or stops growing for 1 s."""
        last, since = recorded(), time.monotonic()
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            ros.spin(0.1)
            now = recorded()
            if now is not None and now >= expected:
                return now
            if now != last:
                last, since = now, time.monotonic()
            elif now is not None and time.monotonic() - since > 1.0:
                return now
        return recorded()

    try:
        ready = json.loads(pub.popen.stdout.readline() or '{}')
        if not ready.get('ready'):
            return {'recorder_msgs_per_s': None, 'recorder_error': 'the recorder never subscribed to the load'}
        before = settled(0, timeout=5.0) or 0
        rates = [r for r in RECORDER_RATES if r <= max_rate] or [RECORDER_RATES[0]]
        for rate in rates:
            pub.popen.stdin.write(f'{rate} {seconds}\n'.encode())
            pub.popen.stdin.flush()
            done = json.loads(pub.popen.stdout.readline())
            after = settled(before + done['sent'])
            got = (after or 0) - before
            before = after or before
            lost = done['sent'] - got
            steps.append({'rate': rate, 'achieved': round(done['achieved'], 1), 'sent': done['sent'],
                          'recorded': got})
            if lost > 0:
                limit = 'recorder'
                break
            best = done['achieved']
            if done['achieved'] < 0.9 * rate:
                limit = 'publisher'  # it could not publish faster: the recorder kept up with all it got
                break
        else:
            limit = f'none up to {rates[-1]} msgs/s (the highest rate tried)'
    except (ValueError, OSError) as exc:
        error = f'publisher process: {exc}'
    finally:
        try:
            pub.popen.stdin.close()  # ends its loop
            pub.wait(timeout=5.0)
        except (OSError, subprocess.TimeoutExpired):
            pass
        pub.stop()
        launcher.stop()
    out = {'recorder_msgs_per_s': best, 'recorder_limit': limit, 'recorder_steps': steps}
    if error:
        out['recorder_error'] = error
    return out
