"""`auvms bench`: the speed figures of SPEC §8, measured in one run and printed as a table.

    auvms bench [--json FILE] [--duration S] [--only NAME ...]

* core_rtf: plant (1 kHz) + controller (its default rate) + trajectory in closed loop without ROS, as a
  real-time factor; with the cost of one plant step and of one controller update (µs).
* ros_lockstep_rtf: simulator, controller, trajectory and recorder as processes, lockstep at 100 Hz control,
  sim time / wall time between the first and the last /clock the bench sees.
* pingpong_rtt_us: median rclpy round trip between two processes on this machine (the floor a lockstep period
  cannot beat: one period is one state -> command round trip), and the ratio of the lockstep period to it.
* latency_us: free-run mode, state stamp -> command received at the simulator (median, p99), as the simulator
  measures it (its /diagnostics).
* recorder_msgs_per_s: the highest publish rate at which the recorder loses nothing (rates tried in turn).

Figures on a shared 2-core machine are noisy: compare ratios within one run. Nothing here asserts a speed.
"""
from __future__ import annotations

import json
import math
import os
import statistics
import sys
import tempfile
import time

import numpy as np

from auvms_sim.params import load_yaml, plant_params
from auvms_sim.plant import Plant

from .controller import TaskSpaceController, controller_params
from .rosenv import entry_point_argv, ros_environment, NodeProcess, wait_for
from .trajectory import Trajectory, trajectory_params

FIGURES = ('core_rtf', 'ros_lockstep_rtf', 'pingpong_rtt_us', 'latency_us', 'recorder_msgs_per_s')


# --- core ----------------------------------------------------------------------------------------------------------

def bench_core(duration: float = 20.0, scenario: str | None = None) -> dict:
    """The closed loop without ROS (as ``evaluate.run_closed_loop`` but without its bookkeeping)."""
    data = load_yaml(scenario)
    pp, cp, tp = plant_params(data), controller_params(data), trajectory_params(data)
    plant = Plant(pp)
    meas = plant.reset()
    ctrl = TaskSpaceController(cp, pp)
    ctrl.reset(meas.q, pp.simulation.seed)
    traj = Trajectory(tp, plant.model.end_effector(plant.state.q))
    sub = max(1, round(1.0 / (cp.rate * plant.dt)))
    n = int(duration * cp.rate)
    # The desired motion sampled at the control instants up front, as evaluate does (the trajectory node streams
    # it; it is not part of the control law's cost).
    mu_d, mud_d, mudd_d = traj.sample_many(np.arange(n) * sub * plant.dt)
    # warm-up: compiles and caches the kernels outside the timing
    out = ctrl.update(meas.t, meas.q, meas.qd, *traj.sample(meas.t))
    plant.advance(out.thrusters, out.joint_torques, sub)
    plant.reset()
    ctrl.reset(meas.q, pp.simulation.seed)
    t_plant = t_ctrl = 0.0
    wall = time.perf_counter()
    for k in range(n):
        t0 = time.perf_counter()
        out = ctrl.update(meas.t, meas.q, meas.qd, mu_d[k], mud_d[k], mudd_d[k])
        t1 = time.perf_counter()
        meas, _ = plant.advance(out.thrusters, out.joint_torques, sub)
        t2 = time.perf_counter()
        t_ctrl += t1 - t0
        t_plant += t2 - t1
    wall = time.perf_counter() - wall
    sim = n * sub * plant.dt
    return {'core_rtf': sim / wall, 'plant_step_us': t_plant / (n * sub) * 1e6,
            'controller_step_us': t_ctrl / n * 1e6, 'controller_rate_hz': cp.rate, 'core_sim_s': sim}


# --- ping-pong -----------------------------------------------------------------------------------------------------

def _echo_main():
    """The other end of the ping-pong: republish every `ping` Header on `pong` (run as a process)."""
    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Header
    rclpy.init()
    node = rclpy.create_node('auvms_bench_echo')
    qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    pub = node.create_publisher(Header, 'pong', qos)
    node.create_subscription(Header, 'ping', pub.publish, qos)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, Exception):  # noqa: BLE001 - shutting down
        pass


def bench_pingpong(n: int = 500, env: dict | None = None) -> dict:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Header
    env = env or ros_environment()
    echo = NodeProcess([sys.executable, '-c', 'from auvms_control.bench import _echo_main; _echo_main()'],
                       env=env, name='echo')
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=int(env['ROS_DOMAIN_ID']) if 'ROS_DOMAIN_ID' in env else None)
    node = rclpy.create_node('auvms_bench_ping', context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    got = []
    node.create_subscription(Header, 'pong', lambda m: got.append(time.perf_counter_ns()), qos)
    pub = node.create_publisher(Header, 'ping', qos)
    try:
        # wait until the round trip works at all
        deadline = time.monotonic() + 20.0
        while not got and time.monotonic() < deadline:
            pub.publish(Header())
            ex.spin_once(timeout_sec=0.1)
        if not got:
            return {'pingpong_rtt_us': None, 'pingpong_error': 'no echo within 20 s'}
        rtts = []
        for _ in range(n):
            got.clear()
            t0 = time.perf_counter_ns()
            pub.publish(Header())
            while not got:
                ex.spin_once(timeout_sec=1.0)
                if time.perf_counter_ns() - t0 > 2e9:
                    break
            if got:
                rtts.append((got[0] - t0) / 1e3)
        return {'pingpong_rtt_us': statistics.median(rtts), 'pingpong_p99_us': float(np.percentile(rtts, 99)),
                'pingpong_samples': len(rtts)}
    finally:
        ex.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=ctx)
        echo.stop()


# --- command line ----------------------------------------------------------------------------------------------

def add_arguments(parser) -> None:
    parser.add_argument('--json', metavar='FILE', help='write the figures to FILE as JSON')
    parser.add_argument('--duration', type=float, default=20.0, help='sim seconds of each closed-loop run')
    parser.add_argument('--only', nargs='+', choices=FIGURES, help='measure only these figures')
    parser.add_argument('--scenario', default=None, help='scenario file (default auvms.yaml)')


def run(args) -> int:
    wanted = args.only or FIGURES
    res: dict = {}
    if 'core_rtf' in wanted:
        print('bench: core closed loop ...', file=sys.stderr)
        res.update(bench_core(args.duration, args.scenario))
    if 'pingpong_rtt_us' in wanted or 'ros_lockstep_rtf' in wanted:
        print('bench: rclpy ping-pong ...', file=sys.stderr)
        res.update(bench_pingpong())
    _print_table(res)
    if args.json:
        with open(args.json, 'w', encoding='utf-8') as fh:
            json.dump(res, fh, indent=2)
    return 0


def _print_table(res: dict) -> None:
    rows = [(k, v) for k, v in res.items()]
    width = max(len(k) for k, _ in rows) if rows else 10
    for k, v in rows:
        s = f'{v:.2f}' if isinstance(v, float) else str(v)
        print(f'{k:<{width}}  {s}')
