"""pingpong_rtt_us: rclpy round trips between this process and an echo process (std_msgs/Header, raw echo,
the nodes' executor): the floor one lockstep period cannot beat."""
from __future__ import annotations

import statistics
import sys
import time

import numpy as np

from auvms_sim.ros.nodeutil import make_executor

from auvms_control.tools.bench.ros_side import RosSide
from auvms_control.tools.rosenv import NodeProcess

PINGPONG_QOS_DEPTH = 10


def _echo_main():
    """The other end of the ping-pong: republish every `ping` message on `pong`, raw (run as a process)."""
    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Header
    rclpy.init()
    node = rclpy.create_node('auvms_bench_echo', start_parameter_services=False)
    qos = QoSProfile(depth=PINGPONG_QOS_DEPTH, reliability=ReliabilityPolicy.RELIABLE)
    pub = node.create_publisher(Header, 'pong', qos)
    node.create_subscription(Header, 'ping', pub.publish, qos, raw=True)
    ex = make_executor(node.context)
    ex.add_node(node)
    try:
        while rclpy.ok():
            ex.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, Exception):  # noqa: BLE001 - shutting down
        pass


def bench_pingpong(ros: RosSide, env: dict, n: int = 1000) -> dict:
    """Median (and p99) of ``n`` Header round trips to an echo process."""
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Header
    echo = NodeProcess([sys.executable, '-c', 'from auvms_control.tools.bench.pingpong import _echo_main; '
                        '_echo_main()'], env=env, name='echo')
    node = ros.node
    qos = QoSProfile(depth=PINGPONG_QOS_DEPTH, reliability=ReliabilityPolicy.RELIABLE)
    got = []
    sub = node.create_subscription(Header, 'pong', lambda m: got.append(time.perf_counter_ns()), qos, raw=True)
    pub = node.create_publisher(Header, 'ping', qos)
    msg = Header()
    try:
        deadline = time.monotonic() + 30.0
        while not got and time.monotonic() < deadline:  # until the round trip works at all
            pub.publish(msg)
            ros.spin(0.1)
        if not got:
            return {'pingpong_rtt_us': None, 'pingpong_error': 'no echo within 30 s'}
        ros.spin(0.2)
        rtts = []
        for _ in range(n):
            got.clear()
            t0 = time.perf_counter_ns()
            pub.publish(msg)
            while not got and time.perf_counter_ns() - t0 < 2e9:
                ros.executor.spin_once(timeout_sec=1.0)
            if got:
                rtts.append((got[0] - t0) / 1e3)
        return {'pingpong_rtt_us': statistics.median(rtts), 'pingpong_p99_us': float(np.percentile(rtts, 99)),
                'pingpong_samples': len(rtts)}
    finally:
        node.destroy_subscription(sub)
        node.destroy_publisher(pub)
        echo.stop()
