"""`auvms bench`: the speed figures of the README ("Figures"), measured in one run and printed as a table.

    auvms bench [--json FILE] [--only NAME ...] [--duration S] [--lockstep-duration S] [--latency-duration S]
                [--recorder-seconds S] [--recorder-max-rate N] [--thin-period S] [--ground-truth-period S]
                [--reference-duration S] [--executor events|single] [--dds-profile FILE] [--domain-id N]

* core_rtf: plant (1 kHz) + controller (its default rate) in closed loop without ROS, as a real-time factor
  (the desired motion sampled up front, as ``auvms evaluate`` does); with the cost of one plant step and of one
  controller update (µs). ``core_over_reference`` (one per robot, with ``core_period_us``: µs per control period of
  each): the compiled implementation over the Pinocchio + NumPy reference in this run: for the planar robot the
  closed loop with ``simulation.backend`` fast (core_rtf's run) and reference; for the 6-DOF BlueROV2 + arm the
  plant of auvms_sim.model (5 RKMK4 steps a period), kernel vs reference (auvms_sim.plant.timing).
* ros_lockstep_rtf: simulator, controller, trajectory and recorder as processes (the launcher), lockstep at
  100 Hz control; sim time / wall time from the first advance to the end (start-up excluded), as the simulator
  reports it on /diagnostics. With ``lockstep_cpu_us_per_period``: the CPU time each node process used per
  control period (Linux /proc), which bounds the factor on a machine with few cores. Then the same with the
  topics only observers read (/clock, end_effector/pose, ground_truth/*, controller/*) every ``--thin-period``
  sim s (``ros_lockstep_thin_rtf``): what every message's wake-up of its readers costs.
* pingpong_rtt_us: median rclpy round trip between two processes (std_msgs/Header, raw echo, the nodes'
  executor): the floor one lockstep period cannot beat (a period is one state -> command round trip), and
  ``lockstep_period_over_rtt``, the wall time per lockstep period divided by it.
* latency_us: the same four processes in free run at the default control rate and real time; the simulator
  measures state published (stamp t) -> both commands stamped t received (median, p99 over its last 1000
  periods; /diagnostics).
  ``latency_p99_over_pingpong_p99``: that p99 over the ping-pong p99 of the same run. ``free_run_cpu_fraction``: the
  CPU of all node processes per control period over the period (5 ms at 200 Hz), every default topic published
  (its target counts with every state in the bag and nothing dropped).
* composed: the same lockstep and free-run runs with the simulator and controller composed in ONE process on one
  executor (auvms_control.ros.loop_node, the ``loop`` executable; DDS still carries every message, the recorder and
  trajectory node are separate as before): ``composed_lockstep_*``, ``composed_latency_us``,
  ``composed_free_run_*`` and the ratios above with the ``composed_`` prefix; ``composed_lockstep_same_states``:
  the states and commands in its bag are those of the separate processes' lockstep run (determinism).
* recorder_msgs_per_s: the highest rate of nav_msgs/Odometry from a publisher process at which the recorder
  loses nothing (rates tried in turn, counts compared); ``recorder_limit`` says whether the recorder or the
  publisher ran out first.

``--executor`` (AUVMS_EXECUTOR of every node: events, the default, or single) and ``--dds-profile`` (a Fast DDS
XML profile for every process instead of the shipped config/fastdds.xml; '' = Fast DDS's defaults) measure the
transport and executor variants. Everything runs on its own ROS domain (ROS_DOMAIN_ID if set, else one that no test run holds), DDS on localhost.
The shipped scenario's parameters throughout (``--ground-truth-period`` changes the simulator's in both ROS runs).
Figures on a shared 2-core machine are noisy (the load average at the start is printed): compare ratios within
one run. Nothing here asserts a speed.
"""
from __future__ import annotations

import fcntl
import json
import math
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np

from auvms_sim.ros.nodeutil import make_executor
from auvms_sim.common.params import load_yaml, plant_params
from auvms_sim.plant.plant import Plant

from auvms_control.law.controller import TaskSpaceController, controller_params
from auvms_control.tools.rosenv import NodeProcess, ros_environment
from auvms_control.trajectory.planner import Trajectory, trajectory_params
from auvms_sim.common.stamps import NS

FIGURES = ('core_rtf', 'ros_lockstep_rtf', 'pingpong_rtt_us', 'latency_us', 'composed', 'recorder_msgs_per_s')
TARGETS = {'core_rtf': ('>=', 50.0), 'ros_lockstep_rtf': ('>=', 20.0), 'latency_p99_us': ('<', 2000.0),
           # issue 16: ratios within one run
           'free_run_cpu_fraction': ('<=', 0.40),          # with every state in the bag, nothing dropped
           'lockstep_period_over_rtt': ('<=', 3.0),
           'latency_p99_over_pingpong_p99': ('<=', 4.0),
           'core_over_reference': ('>=', 50.0)}
LOCKSTEP_RATE = 100.0
NAMESPACE = '/auvms'
SIMULATOR_STATUS = 'auvms/simulator'
RECORDER_STATUS = 'recorder: recorder'
LOAD_TOPIC = '/auvms_bench/load'
RECORDER_RATES = (1000, 1400, 2000, 2800, 4000, 5600, 8000, 11000, 16000, 22000, 32000, 45000, 64000)


# --- core ----------------------------------------------------------------------------------------------------------

def _closed_loop(duration: float, scenario: str | None = None, backend: str | None = None) -> dict:
    """The closed loop without ROS (as ``evaluate.run_closed_loop`` but without its bookkeeping), with the plant's
    and the controller's ``backend`` (``simulation.backend``: fast = compiled kernels, reference = Pinocchio +
    NumPy; default the scenario's)."""
    data = load_yaml(scenario)
    if backend is not None:
        data = {**data, 'simulation': {**data.get('simulation', {}), 'backend': backend}}
    pp, cp, tp = plant_params(data), controller_params(data), trajectory_params(data)
    plant = Plant(pp)
    meas = plant.reset()
    ctrl = TaskSpaceController(cp, pp)
    ctrl.reset(meas.q, pp.simulation.seed)
    traj = Trajectory(tp, plant.model.end_effector(plant.state.q))
    sub = max(1, round(1.0 / (cp.rate * plant.dt)))
    n = max(1, int(duration * cp.rate))
    # The desired motion sampled at the control instants up front, as evaluate does (the trajectory node streams
    # it; it is not part of the control law's cost).
    mu_d, mud_d, mudd_d = traj.sample_many(np.arange(n) * sub * plant.dt)
    # warm-up: compiles and caches the kernels outside the timing
    out = ctrl.update(meas.t, meas.q, meas.qd, *traj.sample(meas.t))
    plant.advance(out.thrusters, out.joint_torques, sub)
    meas = plant.reset()
    ctrl.reset(meas.q, pp.simulation.seed)
    t_plant = t_ctrl = 0.0
    clock = time.perf_counter
    wall = clock()
    for k in range(n):
        t0 = clock()
        out = ctrl.update(meas.t, meas.q, meas.qd, mu_d[k], mud_d[k], mudd_d[k])
        t1 = clock()
        meas, _ = plant.advance(out.thrusters, out.joint_torques, sub)
        t_ctrl += t1 - t0
        t_plant += clock() - t1
    wall = clock() - wall
    return {'rtf': n * sub * plant.dt / wall, 'period_us': wall / n * 1e6, 'plant_step_us': t_plant / (n * sub) * 1e6,
            'controller_step_us': t_ctrl / n * 1e6, 'rate': cp.rate, 'sim_s': n * sub * plant.dt,
            'backend': pp.simulation.backend}


def bench_core(duration: float = 20.0, scenario: str | None = None) -> dict:
    """core_rtf: the compiled closed loop (the scenario's backend, ``fast``)."""
    r = _closed_loop(duration, scenario)
    return {'core_rtf': r['rtf'], 'plant_step_us': r['plant_step_us'], 'controller_step_us': r['controller_step_us'],
            'controller_rate_hz': r['rate'], 'core_sim_s': r['sim_s']}


PLANAR = 'planar'
ROBOT_6DOF = 'bluerov2_heavy_arm'


def bench_core_reference(fast_period_us: float | None = None, duration: float = 0.5, substeps: int = 5,
                         scenario: str | None = None) -> dict:
    """core_over_reference, one per robot: µs per control period of the compiled implementation and of the
    Pinocchio + NumPy reference, measured in this run, and reference / compiled.

    * planar (the shipped scenario): the closed loop, plant (1 kHz) + controller, with ``simulation.backend`` fast
      (the compiled plant and auvms_control.law.general.compiled; ``fast_period_us``, from core_rtf's run when given) and reference
      (``duration`` sim s).
    * bluerov2_heavy_arm (6-DOF vehicle + arm, config/bluerov2_heavy_arm.yaml): the plant of auvms_sim.model,
      ``substeps`` RKMK4 steps per control period with the commands held, compiled kernel vs the reference
      (auvms_sim.plant.timing; no controller exists for it yet)."""
    out: dict = {}
    fast = fast_period_us if fast_period_us else _closed_loop(max(duration, 2.0), scenario, 'fast')['period_us']
    ref = _closed_loop(duration, scenario, 'reference')['period_us']
    periods = {PLANAR: {'compiled': fast, 'reference': ref, 'what': 'closed loop: plant 1 kHz + controller'}}
    try:
        from auvms_sim.common.params import config_dir
        from auvms_sim.model import dynamics as D
        from auvms_sim.model import kernel as Kn
        from auvms_sim.model.description import load_description
        model = D.RobotModel(load_description(os.path.join(config_dir(), 'bluerov2_heavy_arm.yaml')))
        k = Kn.time_control_period(model, 'fast', substeps)
        r = Kn.time_control_period(model, 'reference', substeps, periods=5, repeats=1)
        periods[ROBOT_6DOF] = {'compiled': k, 'reference': r,
                               'what': f'plant: {substeps} x RKMK4 at 1 kHz (auvms_sim.model kernel)'}
    except Exception as exc:  # noqa: BLE001 - the colleague's model is optional for the rest of the figures
        out['core_reference_6dof_error'] = f'{type(exc).__name__}: {exc}'
    out['core_period_us'] = periods
    out['core_over_reference'] = {name: v['reference'] / v['compiled'] for name, v in periods.items()}
    return out


# --- ROS helpers ---------------------------------------------------------------------------------------------------

_domain_lock = None


def pick_domain_id() -> int:
    """ROS_DOMAIN_ID if set, else an id that no test run (test/conftest.py's lock files) or other bench holds."""
    global _domain_lock
    if os.environ.get('ROS_DOMAIN_ID'):
        return int(os.environ['ROS_DOMAIN_ID'])
    for domain_id in range(101, 0, -1):  # from the top: test runs search from pid % 101
        f = open(os.path.join(tempfile.gettempdir(), f'auvms-test-ros-domain-{domain_id}.lock'), 'a')
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            f.close()
            continue
        _domain_lock = f  # held until this process exits
        return domain_id
    raise RuntimeError('every ROS domain id 1..101 is locked by a test run')


def cpu_seconds(pid: int) -> float | None:
    """User + system CPU seconds of process ``pid`` so far (Linux /proc; None elsewhere or when it is gone)."""
    try:
        with open(f'/proc/{pid}/stat', encoding='ascii') as fh:
            fields = fh.read().rsplit(')', 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')
    except (OSError, ValueError, IndexError):
        return None


class RosSide:
    """This process's rclpy context and node (the ping end, the /diagnostics reader)."""

    def __init__(self, domain_id: int):
        import rclpy
        from rclpy.signals import SignalHandlerOptions
        self.rclpy = rclpy
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id, signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node('auvms_bench', context=self.context, start_parameter_services=False)
        self.executor = make_executor(self.context)
        self.executor.add_node(self.node)
        self.status = {}  # status name -> (wall receive time, {key: value}) of the latest /diagnostics

    def watch_diagnostics(self):
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.qos import QoSProfile, ReliabilityPolicy

        def on_diag(msg):
            now = time.monotonic()
            for st in msg.status:
                self.status[st.name] = (now, {kv.key: kv.value for kv in st.values})
        self.node.create_subscription(DiagnosticArray, '/diagnostics', on_diag,
                                      QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))

    def spin(self, seconds: float):
        end = time.monotonic() + seconds
        while True:
            left = end - time.monotonic()
            if left <= 0:
                return
            self.executor.spin_once(timeout_sec=min(left, 0.05))

    def close(self):
        self.executor.shutdown()
        self.node.destroy_node()
        self.rclpy.try_shutdown(context=self.context)


# --- ping-pong -----------------------------------------------------------------------------------------------------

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
    echo = NodeProcess([sys.executable, '-c', 'from auvms_control.tools.bench import _echo_main; _echo_main()'],
                       env=env, name='echo')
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


# --- ROS loop runs ---------------------------------------------------------------------------------------------------

def composed_launcher_class(via_dds: bool = False):
    """launch.Launcher with the simulator and controller composed in one process (auvms_control.ros.loop_node): the
    child named ``simulator`` runs the ``loop`` executable with both nodes' parameters, no ``controller`` child is
    started. Everything else is the launcher's own: the recorder's topic list (the same topics, the same
    publishers' names), its match before the loop starts, supervision (the simulator's end is the run's end) and
    the stop order. ``via_dds``: the loop's own messages through DDS too (loop --via-dds), not its in-process
    hand-off."""
    from auvms_control.tools import launch
    from auvms_control.tools.rosenv import entry_point_argv

    class ComposedLauncher(launch.Launcher):
        def argv(self, name):
            if name != 'simulator':
                return super().argv(name)
            args = []
            for node in ('simulator', 'controller'):
                for k, v in {**self.common, **self.overrides.get(node, {})}.items():
                    args += [f'--{node}', f'{k}:={launch.ros_value(v)}']
            if via_dds:
                args.insert(0, '--via-dds')
            return entry_point_argv(launch.ENTRY_POINTS['loop'], *args, '--ros-args', '--params-file',
                                    self.params_file, '-r', f'__ns:={self.namespace}', prog='loop')

        def start(self, names=None):
            return super().start([n for n in (names or self.nodes) if n != 'controller'])

    return ComposedLauncher


def _run_nodes(ros: RosSide, env: dict, log_dir: str, mode: str, duration: float, rate: float | None,
               timeout: float, simulator: dict | None = None, controller: dict | None = None,
               realtime_priority: int = 0, composed: bool = False, observer_period=None) -> dict:
    """Simulator, controller, trajectory and recorder via the launcher until the simulator ends; the simulator's
    last /diagnostics status (real_time_factor, steps, latency_*), the recorder's, and the CPU µs each node
    process used per control period (between the first and the last simulator status of the run once the
    trajectory node has started: no node's start-up is counted). ``simulator``, ``controller``: more parameters of those nodes. ``composed``: the simulator and
    controller in one process (``loop``, counted under that name). ``observer_period``: the launcher's (sim s of
    the observer topics, 0 = every state); None: the nodes' own defaults, recorded as they are (not the every-state
    series of the launcher's recorded runs)."""
    from auvms_control.tools import launch
    os.makedirs(log_dir, exist_ok=True)
    overrides = {
        # Frequent diagnostics for the lockstep run's short wall time; in free run the default (1 s): each costs the
        # simulator ~0.5 ms, a latency outlier (the figures come with its final status anyway).
        'simulator': {'duration': float(duration), 'mode': mode, **({'diagnostics_period': 0.25} if mode == 'lockstep'
                                                                   else {}), **(simulator or {})},
        'controller': {'wait_for_trajectory': mode == 'lockstep', **(controller or {})},
        'recorder': {'output': os.path.join(log_dir, 'bench.mcap'), 'diagnostics_period': 0.25},
    }
    common = {} if rate is None else {'controller.rate': float(rate)}
    nodes = ('simulator', 'controller', 'trajectory', 'recorder')
    ros.status.clear()
    cls = composed_launcher_class(COMPOSED_VIA_DDS[0]) if composed else launch.Launcher
    launcher = cls(None, NAMESPACE, nodes, overrides, common, log_dir=log_dir, env=env,
                   realtime_priority=realtime_priority,
                   observer_period=launch.NODE_DEFAULTS if observer_period is None else observer_period)
    launcher.start_recorded(tick=lambda: ros.spin(0.01))  # the recorder matched before the loop starts
    marks = []  # (steps, {node: cpu s}) at each new simulator status
    started = []  # the trajectory node has started its trajectory (its start-up is behind it)

    def tick():
        ros.spin(0.05)
        if not started and 'start at t =' in _read(os.path.join(log_dir, 'trajectory.err')):
            started.append(len(marks))  # the marks from here on
        st = ros.status.get(SIMULATOR_STATUS)
        if st is not None and (not marks or marks[-1][2] != st[0]):
            steps = int(_float(st[1], 'steps') or 0)
            if steps > 0:
                marks.append((steps, {n: cpu_seconds(c.proc.pid) for n, c in launcher.children.items()}, st[0]))
        return None

    result = launcher.supervise(timeout=timeout, tick=tick, interval=0.0)
    ros.spin(0.3)
    sim = ros.status.get(SIMULATOR_STATUS, (None, {}))[1]
    rec = ros.status.get(RECORDER_STATUS, (None, {}))[1]
    cpu = None
    # In free run the simulator advances before the trajectory node, started last, has even loaded its modules
    # (~1 s of CPU): not a control period's cost. From its start on when the run had two statuses after it.
    if started and len(marks) - started[0] >= 2:
        marks = marks[started[0]:]
    if len(marks) >= 2 and marks[-1][0] > marks[0][0]:
        (n0, c0, _), (n1, c1, _) = marks[0], marks[-1]
        if all(c0[k] is not None and c1[k] is not None for k in c0):
            cpu = {('loop' if composed and k == 'simulator' else k): round((c1[k] - c0[k]) / (n1 - n0) * 1e6, 1)
                   for k in c0}
            cpu['total'] = round(sum(cpu.values()), 1)
    steps = _float(sim, 'steps')
    odom = _bag_count(overrides['recorder']['output'], f'{NAMESPACE}/odom')
    fraction = odom / (steps + 1) if steps is not None and odom is not None else None
    return {'ok': result.code == 0, 'reason': result.describe(), 'simulator': sim, 'recorder': rec, 'cpu': cpu,
            'realtime': dict(launcher.realtime), 'recorded_odom_fraction': fraction,
            'dropped_samples': _recorder_dropped(os.path.join(log_dir, 'recorder.err')),
            'bag': overrides['recorder']['output']}


LOOP_TOPICS = ('odom', 'joint_states', 'cmd/thrusters', 'cmd/joint_torques')
COMPOSED_VIA_DDS = [False]  # --composed-via-dds (run())


def loop_messages(path: str) -> dict | None:
    """{topic: {stamp ns: bytes}} of the loop's messages in a lockstep run's bag: the states (odom, joint_states)
    and the commands that answer them (cmd/*), the first message of each stamp (a lockstep re-send of a state
    is the same message; a controller's zero output after its state timeout comes after its answer). The
    commands stamped with the final state are left out: the simulator has stopped and never integrates them
    (whether they reach the bag before the processes stop is a race, not a property of the run). None if the bag
    cannot be read."""
    from auvms_sim.wire.bag import BagError, BagReader, header_stamp_ns
    names = [f'{NAMESPACE}/{t}' for t in LOOP_TOPICS]
    out = {t: {} for t in names}
    try:
        for m in BagReader(path).messages(names):
            stamp = header_stamp_ns(m.data)
            if stamp is not None:
                out[m.topic].setdefault(stamp, m.data)
    except (BagError, OSError):
        return None
    last = max(out[names[0]], default=None)
    for t in names[2:]:
        out[t].pop(last, None)
    return out


def states_digest(messages: dict | None) -> str | None:
    """SHA-256 over loop_messages (per topic, in stamp order): equal digests, the same lockstep run."""
    import hashlib
    if messages is None:
        return None
    h = hashlib.sha256()
    for t in sorted(messages):
        for stamp in sorted(messages[t]):
            h.update(messages[t][stamp])
    return h.hexdigest()


def first_difference(a: dict | None, b: dict | None) -> str | None:
    """Where two runs' loop_messages differ first (topic, stamp), None if they are the same."""
    if a is None or b is None:
        return 'a bag could not be read'
    for t in sorted(a):
        for stamp in sorted(set(a[t]) | set(b.get(t, {}))):
            x, y = a[t].get(stamp), b.get(t, {}).get(stamp)
            if x != y:
                what = 'missing in the first' if x is None else 'missing in the second' if y is None else 'differs'
                return f'{t} at {stamp / 1e9:.3f} s: {what}'
    return None


def _read(path: str) -> str:
    try:
        with open(path, encoding='utf-8', errors='replace') as fh:
            return fh.read()
    except OSError:
        return ''


def _recorder_dropped(log_path: str) -> int | None:
    """The samples the recorder counted as never received (its closing summary line), None if it has none."""
    import re
    try:
        with open(log_path, encoding='utf-8', errors='replace') as fh:
            m = re.search(r'closed .*, (\d+) dropped samples', fh.read())
    except OSError:
        return None
    return int(m.group(1)) if m else None


def _float(d: dict, key: str):
    try:
        v = float(d[key])
    except (KeyError, TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


def _bag_count(path: str, topic: str) -> int | None:
    """Messages of ``topic`` in the bag the run's recorder wrote (its own figure, not a /diagnostics status that
    may be older than its end); None if it cannot be read."""
    from auvms_sim.wire.bag import BagError, BagReader
    try:
        info = BagReader(path).topics.get(topic)
    except (BagError, OSError):
        return None
    return None if info is None else info.count


def thin_observers(period: float) -> tuple[dict, dict]:
    """(simulator, controller) parameters that send the topics only observers read every ``period`` sim s:
    /clock, end_effector/pose, ground_truth/*, controller/* (the loop's own topics keep every period)."""
    return ({'clock_period': period, 'pose_period': period, 'ground_truth_period': period},
            {'observers_period': period})


def bench_lockstep(ros: RosSide, env: dict, log_dir: str, duration: float = 30.0,
                   rate: float = LOCKSTEP_RATE, simulator: dict | None = None, controller: dict | None = None,
                   name: str = 'lockstep', composed: bool = False, observer_period=None) -> dict:
    r = _run_nodes(ros, env, os.path.join(log_dir, name), 'lockstep', duration, rate,
                   timeout=120.0 + 2.0 * duration, simulator=simulator, controller=controller, composed=composed,
                   observer_period=observer_period)
    sim = r['simulator']
    rtf = _float(sim, 'real_time_factor')
    out = {'ros_lockstep_rtf': rtf, 'lockstep_rate_hz': rate,
           'lockstep_period_us': 1e6 / (rate * rtf) if rtf else None,
           'lockstep_sim_s': _float(sim, 'sim_time'),
           'lockstep_round_trip_median_us': _float(sim, 'latency_median_us'),
           'lockstep_round_trip_p99_us': _float(sim, 'latency_p99_us'),
           'lockstep_cpu_us_per_period': r['cpu']}
    if r['recorded_odom_fraction'] is not None:
        out['lockstep_recorded_odom_fraction'] = r['recorded_odom_fraction']
    out['lockstep_dropped_samples'] = r['dropped_samples']
    out['lockstep_states_digest'] = states_digest(loop_messages(r['bag']))
    out['lockstep_bag'] = r['bag']
    if not r['ok'] or rtf is None:
        out['lockstep_error'] = r['reason'] if not r['ok'] else 'no simulator diagnostics'
    return out


def bench_latency(ros: RosSide, env: dict, log_dir: str, duration: float = 8.0,
                  simulator: dict | None = None, realtime_priority: int = 0, name: str = 'free_run',
                  composed: bool = False, observer_period=None) -> dict:
    r = _run_nodes(ros, env, os.path.join(log_dir, name), 'free_run', duration, None,
                   timeout=120.0 + 2.0 * duration, simulator=simulator, realtime_priority=realtime_priority,
                   composed=composed, observer_period=observer_period)
    sim = r['simulator']
    lat = {'median': _float(sim, 'latency_median_us'), 'p99': _float(sim, 'latency_p99_us'),
           'max': _float(sim, 'latency_max_us'), 'samples': int(_float(sim, 'latency_samples') or 0)}
    rate = controller_params().rate
    out = {'latency_us': lat, 'latency_rate_hz': rate,
           'free_run_rtf': _float(sim, 'real_time_factor'), 'free_run_cpu_us_per_period': r['cpu']}
    if r['cpu']:
        # the CPU of every node process per control period, over the period: < 1 leaves the machine room
        out['free_run_cpu_fraction'] = r['cpu']['total'] / (1e6 / rate)
    if not r['ok'] or lat['median'] is None:
        out['latency_error'] = r['reason'] if not r['ok'] else 'no latency on the simulator diagnostics'
    if r['recorded_odom_fraction'] is not None:
        out['free_run_recorded_odom_fraction'] = r['recorded_odom_fraction']
    out['free_run_dropped_samples'] = r['dropped_samples']  # what the recorder said it lost (never silent)
    if realtime_priority:
        out['realtime'] = r['realtime']
    return out


# --- recorder throughput --------------------------------------------------------------------------------------------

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
    pub = NodeProcess([sys.executable, '-c', 'from auvms_control.tools.bench import _load_main; _load_main()'], env=env,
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


# --- command line ----------------------------------------------------------------------------------------------

def add_arguments(parser) -> None:
    parser.add_argument('--json', metavar='FILE', help='write the figures to FILE as JSON')
    parser.add_argument('--only', nargs='+', choices=FIGURES, help='measure only these figures')
    parser.add_argument('--duration', type=float, default=20.0, help='sim s of the core closed loop')
    parser.add_argument('--lockstep-duration', type=float, default=60.0, help='sim s of each ROS lockstep run')
    parser.add_argument('--latency-duration', type=float, default=8.0,
                        help='sim s (= wall s) of the free-run latency run')
    parser.add_argument('--pingpong-samples', type=int, default=1000, help='round trips')
    parser.add_argument('--recorder-seconds', type=float, default=2.0, help='s of load at each rate')
    parser.add_argument('--recorder-max-rate', type=float, default=RECORDER_RATES[-1],
                        help='highest load rate tried, msgs/s')
    parser.add_argument('--thin-period', type=float, default=0.1, metavar='S',
                        help='a second lockstep run with /clock, end_effector/pose, ground_truth/* and controller/* '
                             'every S sim s (default 0.1; 0 = no such run)')
    parser.add_argument('--realtime-priority', type=int, default=0, metavar='N',
                        help="a second free-run latency run with the simulator and controller SCHED_FIFO at priority "
                             "N (the launcher's --realtime-priority; 0 = no such run, the default)")
    parser.add_argument('--observer-period', type=float, default=None, metavar='S',
                        help="the launcher's --observer-period in every ROS run: sim s between the messages of "
                             '/clock, end_effector/pose, ground_truth/* and controller/* (0 = with every state, as '
                             "before issue 16); default: the nodes' own (0.05 s)")
    parser.add_argument('--composed-via-dds', action='store_true',
                        help="the composed runs' loop messages through DDS (loop --via-dds) instead of the loop's "
                             'in-process hand-off')
    parser.add_argument('--ground-truth-period', type=float, default=None, metavar='S',
                        help="the simulator's ground_truth_period in both ROS runs (default: its own, 0 = every "
                             'state)')
    parser.add_argument('--reference-duration', type=float, default=0.5, metavar='S',
                        help='sim s of the planar closed loop on the reference backend (core_over_reference)')
    parser.add_argument('--executor', choices=('events', 'single'), default=None,
                        help="every node's executor (AUVMS_EXECUTOR; default: the environment's, else events)")
    parser.add_argument('--dds-profile', metavar='FILE', default=None,
                        help='Fast DDS XML profile of every process (FASTRTPS_DEFAULT_PROFILES_FILE; default the '
                             "shipped config/fastdds.xml; '' = Fast DDS's own defaults)")
    parser.add_argument('--domain-id', type=int, default=None, help='ROS domain of every process (default: '
                                                                    'ROS_DOMAIN_ID, else a free one)')
    parser.add_argument('--keep-logs', metavar='DIR', default=None, help='keep the nodes\' logs and bags in DIR')


def _ratio(a, b):
    return a / b if isinstance(a, (int, float)) and isinstance(b, (int, float)) and b > 0 else None


def derive_ratios(res: dict) -> dict:
    """Issue 16's ratios, each from figures of this one run (so that the machine's load cancels out as far as it
    can): lockstep_period_over_rtt (lockstep period / ping-pong median), latency_p99_over_pingpong_p99 (free-run
    latency p99 / ping-pong p99) and the same for the composed variant; free_run_cpu_fraction is computed with its
    run (bench_latency), core_over_reference with the core figures."""
    out = {}
    rtt, rtt99 = res.get('pingpong_rtt_us'), res.get('pingpong_p99_us')
    for prefix in ('', 'composed_'):
        v = _ratio(res.get(f'{prefix}lockstep_period_us'), rtt)
        if v is not None:
            out[f'{prefix}lockstep_period_over_rtt'] = v
        v = _ratio((res.get(f'{prefix}latency_us') or {}).get('p99'), rtt99)
        if v is not None:
            out[f'{prefix}latency_p99_over_pingpong_p99'] = v
    return out


def _prefixed(figures: dict, prefix: str) -> dict:
    """A variant's figures under its own names: ros_lockstep_rtf -> composed_lockstep_rtf, lockstep_* ->
    composed_lockstep_*, latency_us -> composed_latency_us, free_run_* -> composed_free_run_*."""
    out = {}
    for k, v in figures.items():
        if k in ('lockstep_rate_hz', 'latency_rate_hz'):
            continue
        k = 'lockstep_rtf' if k == 'ros_lockstep_rtf' else k
        out[prefix + k] = v
    return out


def run(args) -> int:
    wanted = set(args.only or FIGURES)
    res: dict = {'cpus': os.cpu_count(), 'load_average_1min': round(os.getloadavg()[0], 2)}
    # Variants of the transport and executor for every process of the run (this one included): the executor
    # (auvms_sim.ros.nodeutil.make_executor) and the Fast DDS profile (rosenv: the shipped one unless named).
    if args.executor:
        os.environ['AUVMS_EXECUTOR'] = args.executor
    if args.dds_profile is not None:
        os.environ['FASTRTPS_DEFAULT_PROFILES_FILE'] = os.path.abspath(args.dds_profile) if args.dds_profile else ''
    res['executor'] = os.environ.get('AUVMS_EXECUTOR', 'events')
    COMPOSED_VIA_DDS[0] = bool(args.composed_via_dds)
    if args.composed_via_dds:
        res['composed_via_dds'] = True
    op = args.observer_period  # None: the nodes' own periods
    if op is not None:
        res['observer_period_s'] = op
    sim_params = {} if args.ground_truth_period is None else {'ground_truth_period': float(args.ground_truth_period)}
    if sim_params:
        res['ground_truth_period'] = sim_params['ground_truth_period']
    if 'core_rtf' in wanted:
        print('bench: core closed loop ...', file=sys.stderr)
        res.update(bench_core(args.duration))
        print('bench: compiled vs reference (planar closed loop, 6-DOF robot plant) ...', file=sys.stderr)
        res.update(bench_core_reference(1e6 / (res['controller_rate_hz'] * res['core_rtf']),
                                        duration=args.reference_duration))
    ros_figures = wanted - {'core_rtf'}
    if ros_figures:
        domain_id = args.domain_id if args.domain_id is not None else pick_domain_id()
        env = ros_environment(domain_id=domain_id)
        res['ros_domain_id'] = domain_id
        res['dds_profile'] = env.get('FASTRTPS_DEFAULT_PROFILES_FILE') or None
        log_dir = args.keep_logs or tempfile.mkdtemp(prefix='auvms-bench-')
        ros = RosSide(domain_id)
        ros.watch_diagnostics()
        try:
            if wanted & {'pingpong_rtt_us', 'ros_lockstep_rtf', 'latency_us', 'composed'}:
                print('bench: rclpy ping-pong ...', file=sys.stderr)
                res.update(bench_pingpong(ros, env, args.pingpong_samples))
            if 'ros_lockstep_rtf' in wanted:
                print(f'bench: ROS lockstep at {LOCKSTEP_RATE:g} Hz, {args.lockstep_duration:g} s sim ...',
                      file=sys.stderr)
                res.update(bench_lockstep(ros, env, log_dir, args.lockstep_duration, simulator=sim_params,
                                          observer_period=op))
                if args.thin_period > 0:
                    print(f'bench: ROS lockstep, observer topics every {args.thin_period:g} s ...', file=sys.stderr)
                    thin_sim, thin_ctrl = thin_observers(args.thin_period)
                    thin = bench_lockstep(ros, env, log_dir, args.lockstep_duration,
                                          simulator={**sim_params, **thin_sim}, controller=thin_ctrl, name='thin',
                                          observer_period=op)
                    res['thin_period_s'] = args.thin_period
                    res.update({k.replace('lockstep', 'thin', 1).replace('ros_thin_rtf', 'ros_lockstep_thin_rtf'): v
                                for k, v in thin.items()})
            if 'latency_us' in wanted:
                print(f'bench: free-run latency, {args.latency_duration:g} s ...', file=sys.stderr)
                res.update(bench_latency(ros, env, log_dir, args.latency_duration, simulator=sim_params,
                                         observer_period=op))
                if args.realtime_priority > 0:
                    print(f'bench: free-run latency, simulator and controller SCHED_FIFO {args.realtime_priority} '
                          '...', file=sys.stderr)
                    rt = bench_latency(ros, env, log_dir, args.latency_duration, simulator=sim_params,
                                       realtime_priority=args.realtime_priority, name='free_run_rt', observer_period=op)
                    res.update({f'rt_{k}': v for k, v in rt.items()})
            if 'composed' in wanted:
                print(f'bench: composed (simulator + controller in one process): lockstep '
                      f'{args.lockstep_duration:g} s sim ...', file=sys.stderr)
                res.update(_prefixed(bench_lockstep(ros, env, log_dir, args.lockstep_duration, simulator=sim_params,
                                                    name='composed_lockstep', composed=True, observer_period=op),
                                      'composed_'))
                if res.get('lockstep_bag'):  # determinism: the same states and commands as the separate processes'
                    diff = first_difference(loop_messages(res['lockstep_bag']),
                                            loop_messages(res['composed_lockstep_bag']))
                    res['composed_lockstep_same_states'] = diff is None
                    if diff:
                        res['composed_lockstep_difference'] = diff
                print(f'bench: composed: free-run latency, {args.latency_duration:g} s ...', file=sys.stderr)
                res.update(_prefixed(bench_latency(ros, env, log_dir, args.latency_duration, simulator=sim_params,
                                                   name='composed_free_run', composed=True, observer_period=op),
                                      'composed_'))
            if 'recorder_msgs_per_s' in wanted:
                print('bench: recorder throughput ...', file=sys.stderr)
                res.update(bench_recorder(ros, env, log_dir, args.recorder_seconds, args.recorder_max_rate))
        finally:
            ros.close()
            if not args.keep_logs:
                shutil.rmtree(log_dir, ignore_errors=True)
    res.update(derive_ratios(res))
    if not args.keep_logs:  # (removed with the run's logs)
        for k in [k for k in res if k.endswith('_bag')]:
            del res[k]
    print(format_table(res))
    if args.json:
        with open(args.json, 'w', encoding='utf-8') as fh:
            json.dump(res, fh, indent=2)
            fh.write('\n')
    errors = [k for k in res if k.endswith('_error')]
    for k in errors:
        print(f'bench: {k}: {res[k]}', file=sys.stderr)
    return 1 if errors else 0


# --- the table -------------------------------------------------------------------------------------------------------

def _target(key: str, value, also: bool = True) -> tuple[str, str]:
    """(target text, 'ok' / 'MISSED') of figure ``key``; ``also``: a condition the target comes with (a CPU
    fraction counts only with nothing lost in the bag)."""
    if key not in TARGETS or value is None or isinstance(value, str):
        return '', ''
    op, limit = TARGETS[key]
    ok = {'>=': value >= limit, '<=': value <= limit, '<': value < limit}[op]
    return f'{op} {limit:g}', 'ok' if ok and also else 'MISSED'


def format_table(res: dict) -> str:
    """The figures as an aligned table: figure, value, unit, target, met?"""
    def num(v, digits=1):
        return '-' if v is None else f'{v:.{digits}f}'

    rows = []

    def row(name, value, unit='', key=None, digits=1, also=True):
        target, ok = _target(key or name, value, also)
        rows.append((name, num(value, digits) if not isinstance(value, str) else value, unit, target, ok))

    def cpu_row(key):
        cpu = res.get(key)
        if cpu:
            row(f'  {key}', cpu['total'], 'µs CPU per period: ' + ', '.join(
                f'{k} {v:.0f}' for k, v in cpu.items() if k != 'total'), digits=0)

    def ratio_row(key, unit, target_key=None):
        if key in res:
            row(f'  {key}', res[key], unit, key=target_key or key, digits=2)

    def cpu_fraction_row(run):
        key = f'{run}_cpu_fraction'
        if key in res:
            rec, lost = res.get(f'{run}_recorded_odom_fraction'), res.get(f'{run}_dropped_samples')
            row(f'  {key}', res[key], 'of each control period: CPU of all nodes / period (with every state in the '
                'bag)', key='free_run_cpu_fraction', digits=2, also=rec is not None and rec >= 1.0 and lost == 0)

    def fraction_row(key):
        if key in res:
            row(f'  {key}', res[key], 'of the states in the bag (its start-up included)', digits=3)

    if 'core_rtf' in res:
        row('core_rtf', res['core_rtf'], f'x real time (control {res["controller_rate_hz"]:g} Hz)')
        row('  plant_step_us', res['plant_step_us'], 'µs per 1 kHz step', digits=2)
        row('  controller_step_us', res['controller_step_us'], 'µs per update', digits=2)
    for robot, ratio in (res.get('core_over_reference') or {}).items():
        per = res.get('core_period_us', {}).get(robot, {})
        row(f'core_over_reference {robot}', ratio, f'x: compiled {per.get("compiled", 0):.0f} µs, reference '
            f'{per.get("reference", 0):.0f} µs per control period ({per.get("what", "")})', key='core_over_reference',
            digits=0)
    if 'ros_lockstep_rtf' in res:
        row('ros_lockstep_rtf', res['ros_lockstep_rtf'], f'x real time (control {res["lockstep_rate_hz"]:g} Hz)')
        row('  lockstep_period_us', res.get('lockstep_period_us'), 'µs wall per control period', digits=0)
        row('  lockstep_round_trip_median_us', res.get('lockstep_round_trip_median_us'),
            'µs state -> commands at the simulator', digits=0)
        cpu_row('lockstep_cpu_us_per_period')
        fraction_row('lockstep_recorded_odom_fraction')
        row('  lockstep_dropped_samples', res.get('lockstep_dropped_samples'), 'samples the recorder counted lost',
            digits=0)
    if 'ros_lockstep_thin_rtf' in res:
        row('ros_lockstep_thin_rtf', res['ros_lockstep_thin_rtf'],
            f'x real time, observer topics every {res["thin_period_s"]:g} s', key='ros_lockstep_rtf')
        row('  thin_period_us', res.get('thin_period_us'), 'µs wall per control period', digits=0)
        cpu_row('thin_cpu_us_per_period')
    if 'pingpong_rtt_us' in res:
        row('pingpong_rtt_us', res['pingpong_rtt_us'], 'µs median rclpy round trip (the floor)', digits=0)
        row('  pingpong_p99_us', res.get('pingpong_p99_us'), 'µs', digits=0)
    if 'lockstep_period_over_rtt' in res:
        row('  lockstep_period_over_rtt', res['lockstep_period_over_rtt'], 'lockstep period / ping-pong median',
            key='lockstep_period_over_rtt', digits=2)
    if 'latency_us' in res:
        lat = res['latency_us']
        rate = res.get('latency_rate_hz')
        row('latency_us median', lat.get('median'), f'µs free run ({rate:g} Hz, {lat.get("samples")} periods)',
            digits=0)
        row('latency_us p99', lat.get('p99'), 'µs', key='latency_p99_us', digits=0)
        ratio_row('latency_p99_over_pingpong_p99', 'free-run latency p99 / ping-pong p99')
        cpu_row('free_run_cpu_us_per_period')
        cpu_fraction_row('free_run')
        fraction_row('free_run_recorded_odom_fraction')
        row('  free_run_dropped_samples', res.get('free_run_dropped_samples'), 'samples the recorder counted lost',
            digits=0)
    if 'composed_lockstep_rtf' in res:
        row('composed_lockstep_rtf', res['composed_lockstep_rtf'],
            'x real time, simulator + controller in one process (loop)', key='ros_lockstep_rtf')
        row('  composed_lockstep_period_us', res.get('composed_lockstep_period_us'), 'µs wall per control period',
            digits=0)
        ratio_row('composed_lockstep_period_over_rtt', 'lockstep period / ping-pong median', 'lockstep_period_over_rtt')
        cpu_row('composed_lockstep_cpu_us_per_period')
        fraction_row('composed_lockstep_recorded_odom_fraction')
        row('  composed_lockstep_dropped_samples', res.get('composed_lockstep_dropped_samples'),
            'samples the recorder counted lost', digits=0)
        if 'composed_lockstep_same_states' in res:
            row('  composed_lockstep_same_states', 'yes' if res['composed_lockstep_same_states'] else 'NO',
                'states and commands in the bag identical to the separate processes\' run'
                + ('' if res['composed_lockstep_same_states'] else f': {res.get("composed_lockstep_difference")}'))
    if 'composed_latency_us' in res:
        lat = res['composed_latency_us']
        row('composed latency_us median', lat.get('median'), f'µs free run, one process ({lat.get("samples")} '
            'periods)', digits=0)
        row('composed latency_us p99', lat.get('p99'), 'µs', key='latency_p99_us', digits=0)
        ratio_row('composed_latency_p99_over_pingpong_p99', 'free-run latency p99 / ping-pong p99',
                  'latency_p99_over_pingpong_p99')
        cpu_row('composed_free_run_cpu_us_per_period')
        cpu_fraction_row('composed_free_run')
        fraction_row('composed_free_run_recorded_odom_fraction')
        row('  composed_free_run_dropped_samples', res.get('composed_free_run_dropped_samples'),
            'samples the recorder counted lost', digits=0)
    if 'rt_latency_us' in res:
        lat = res['rt_latency_us']
        refused = [str(v) for v in res.get('rt_realtime', {}).values() if v is not True]
        how = 'SCHED_FIFO' if not refused else 'SCHED_FIFO refused: ' + '; '.join(refused)
        row('latency_us median (rt)', lat.get('median'), f'µs, simulator and controller {how}', digits=0)
        row('latency_us p99 (rt)', lat.get('p99'), 'µs', key='latency_p99_us', digits=0)
        fraction_row('rt_free_run_recorded_odom_fraction')
    if 'recorder_msgs_per_s' in res:
        row('recorder_msgs_per_s', res['recorder_msgs_per_s'], f'Odometry msgs/s without loss '
            f'(limit: {res.get("recorder_limit")})', digits=0)
    if res.get('executor') or res.get('dds_profile'):
        row('variant', f'{res.get("executor", "events")}', 'executor (AUVMS_EXECUTOR); Fast DDS profile '
            f'{os.path.basename(res["dds_profile"]) if res.get("dds_profile") else "Fast DDS defaults"}')
    if 'load_average_1min' in res:
        row('machine', f'{res["cpus"]} cpus', f'load average {res["load_average_1min"]:g} at the start (shared: '
            'figures are noisy)')
    w = [max(len(r[i]) for r in rows) for i in range(5)] if rows else [0] * 5
    head = ('figure', 'value', 'unit', 'target', '')
    w = [max(w[i], len(head[i])) for i in range(5)]
    lines = [f'{head[0]:<{w[0]}}  {head[1]:>{w[1]}}  {head[2]:<{w[2]}}  {head[3]:<{w[3]}}  {head[4]}'.rstrip()]
    lines += [f'{r[0]:<{w[0]}}  {r[1]:>{w[1]}}  {r[2]:<{w[2]}}  {r[3]:<{w[3]}}  {r[4]}'.rstrip() for r in rows]
    return '\n'.join(lines)
