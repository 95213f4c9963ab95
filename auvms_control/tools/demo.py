"""`auvms demo`: the paper's uncertain-condition scenario as real ROS nodes, in lockstep by default.

    auvms demo [--duration S] [--seed N] [--out DIR] [--free-run] [--scenario FILE] [--variant V] [--settle-time S]

The launcher (auvms_control.tools.launch) starts simulator, controller and trajectory (and the recorder, when it is
built) as separate processes in /auvms with the scenario as their parameter file. This process runs a small
monitor node that counts the messages of every contract topic, shows progress on stderr (sim time / duration,
real-time factor) and keeps the series the figures need: the true end effector (ground truth), the desired one
(the controller's tracking error + the measured end effector it was computed from), the commands and the
disturbance estimate, at each state stamp. At the end it writes DIR/metrics.json: the keys of `auvms evaluate`
for the run's variant (the same ``tracking_metrics``), plus ``message_counts`` per topic and the lockstep
``real_time_factor``; DIR/series.npz (the aligned series); with the recorder, DIR/demo.mcap and its report
(DIR/report/); the nodes' logs and the parameter file in DIR/logs/.

The trajectory starts at the true initial end-effector position at t = 0, as in `auvms evaluate`, so that the
two can be compared (test_demo.py does).

A URDF robot (``--scenario config/scenarios/bluerov2_circle.yaml``, or a robot YAML): the same run, the simulator
and controller with ``robot:=`` the scenario (``launch.robot_overrides``; --seed and --variant go into a copy of
it in DIR/logs), duration by default the scenario's. Its metrics and figures come from the bag, through the
report (``auvms_control.tools.report``: 3-D task, 6-DOF vehicle, the true lumped disturbance), with the run's
figures over them (message counts, real-time factor, the recorder's lost samples, the control periods missing);
test_robot_demo.py compares it with the offline general loop.
"""
from __future__ import annotations

import json
import math
import os
import signal
import sys
import time
from types import SimpleNamespace

import numpy as np

from auvms_sim.common.topics import CONTRACT, message_class

from auvms_control.tools.cli import UserError
from auvms_sim.common.stamps import NS

NAMESPACE = '/auvms'
DEFAULT_DURATION = 60.0
STALL_TIMEOUT = 60.0   # wall s without sim progress: the run is declared stuck
START_TIMEOUT = 90.0   # wall s for the simulator to reach the monitor
QOS_DEPTH = 500        # publisher history of the simulator and the controller in the demo
TRAJECTORY_HORIZON = 10.0  # s of points per trajectory message in the demo

# Every topic of the contract (relative to the namespace), by type.
TOPIC_TYPES = {t.name: t.type for t in CONTRACT}


def add_arguments(parser) -> None:
    parser.add_argument('--duration', type=float, default=None,
                        help=f'sim seconds (default {DEFAULT_DURATION:g}: one lap of the circle; a URDF robot: its '
                             "scenario's simulation.duration)")
    parser.add_argument('--seed', type=int, default=None, help='noise and initial-estimate seed '
                                                               '(default simulation.seed)')
    parser.add_argument('--out', metavar='DIR', default=None,
                        help='output directory (default bags/demo_<date>_<time>)')
    parser.add_argument('--free-run', action='store_true',
                        help='simulator in free-run mode at its real_time_factor (default: lockstep)')
    parser.add_argument('--scenario', default=None, help='scenario file (default config/auvms.yaml)')
    parser.add_argument('--variant', default=None, help='controller variant (default: the scenario\'s)')
    parser.add_argument('--settle-time', type=float, default=None, metavar='S',
                        help='RMS/max error and the disturbance figure over t > S (default 10 s, as auvms evaluate)')


# --- the monitor --------------------------------------------------------------------------------------------------

class Monitor:
    """A node in this process: message counts of every contract topic, sim progress, and per-stamp records.

    It must keep up with a lockstep run that may go several times faster than real time on a loaded machine
    (else the publishers' queues overflow and it loses messages): it subscribes raw (serialized), only counts and
    keeps the bytes while the run goes, and deserializes after it (``decode``). /clock and /diagnostics, and the
    first ground-truth state (for the start-up), are read at once.

    ``records[key][stamp ns]`` after ``decode``: 'mu_true', 'mu_meas', 'error', 'dist' (2 each), 'thrusters'
    (4), 'torques' (2), 'gt_odom' (x, y, psi, u, v, r), 'gt_js' (theta 2, theta_dot 2, applied torque 2),
    'gt_thrust' (applied thrust 4).
    """

    KEEP = ('ground_truth/odom', 'ground_truth/joint_states', 'ground_truth/end_effector/pose',
            'ground_truth/thrusters', 'end_effector/pose', 'controller/tracking_error',
            'controller/disturbance_estimate', 'cmd/thrusters', 'cmd/joint_torques')

    def __init__(self, namespace: str = NAMESPACE, keep: bool = True):
        import rclpy
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
        from rclpy.serialization import deserialize_message
        from rclpy.signals import SignalHandlerOptions

        from auvms_sim.ros.nodeutil import make_executor

        self._rclpy = rclpy
        self._deserialize = deserialize_message
        self.context = rclpy.Context()
        # No rclpy signal handlers: the demo handles Ctrl-C itself (see spin), and the context lives on
        # to drain the last messages.
        rclpy.init(context=self.context, signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node('demo_monitor', namespace=namespace, context=self.context,
                                      start_parameter_services=False)
        self.executor = make_executor(self.context)
        self.executor.add_node(self.node)
        self.counts = {t: 0 for t in TOPIC_TYPES}
        self.raw = {t: [] for t in self.KEEP}
        self.records = {k: {} for k in ('mu_true', 'mu_meas', 'error', 'dist', 'thrusters', 'torques',
                                        'gt_odom', 'gt_js', 'gt_thrust')}
        self.diagnostics = {}   # status name -> {key: value} (latest)
        self.stop_requested = False
        self.sim_time = 0.0
        self.first_state = None  # wall time of the first ground-truth state
        self.wall_first_advance = None
        self.sim_first_advance = None
        self.wall_last = None
        reliable = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                              durability=DurabilityPolicy.VOLATILE)
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.types = {t: message_class(n) for t, n in TOPIC_TYPES.items()}
        live = {'/clock': self._on_clock, '/diagnostics': self._on_diagnostics}
        self.subs = {}
        for t in CONTRACT:
            topic = t.name
            if topic in live:
                cb = self._live(topic, live[topic])
            elif topic in self.KEEP and keep:
                cb = self._keeper(topic)
            else:
                cb = self._counter(topic)
            self.subs[topic] = self.node.create_subscription(self.types[topic], topic, cb,
                                                             latched if t.transient_local else reliable, raw=True)

    # --- during the run: cheap -----------------------------------------------------------------------------------
    def _counter(self, topic):
        counts = self.counts

        def cb(raw):
            counts[topic] += 1
        return cb

    def _keeper(self, topic):
        counts, keep = self.counts, self.raw[topic]

        def cb(raw):
            counts[topic] += 1
            keep.append(raw)
            if self.first_state is None and topic == 'ground_truth/odom':
                self.first_state = time.monotonic()
        return cb

    def _live(self, topic, handler):
        msg_type = self.types[topic]

        def cb(raw):
            self.counts[topic] += 1
            handler(self._deserialize(raw, msg_type))
        return cb

    def _on_clock(self, msg):
        t = msg.clock.sec + msg.clock.nanosec * 1e-9
        now = time.monotonic()
        if t > self.sim_time and self.wall_first_advance is None:
            # The first advance: the lockstep loop runs from here (start-up and discovery are not counted).
            self.wall_first_advance, self.sim_first_advance = now, self.sim_time
        self.sim_time = max(self.sim_time, t)
        self.wall_last = now

    def _on_diagnostics(self, msg):
        for st in msg.status:
            self.diagnostics[st.name] = {kv.key: kv.value for kv in st.values}

    # --- after the run --------------------------------------------------------------------------------------------
    def decode(self):
        """Deserialize what was kept into ``records`` (by stamp; a re-sent state overwrites itself)."""
        from auvms_sim.wire import conversions as cv
        R = self.records

        def ns(m):
            return m.header.stamp.sec * NS + m.header.stamp.nanosec

        def each(topic):
            for raw in self.raw[topic]:
                yield self._deserialize(raw, self.types[topic])

        for m in each('ground_truth/odom'):
            p, o, tw = m.pose.pose.position, m.pose.pose.orientation, m.twist.twist
            R['gt_odom'][ns(m)] = (p.x, p.y, cv.quaternion_yaw(o), tw.linear.x, tw.linear.y, tw.angular.z)
        for m in each('ground_truth/joint_states'):
            R['gt_js'][ns(m)] = (*m.position[:2], *m.velocity[:2], *m.effort[:2])
        for m in each('ground_truth/thrusters'):
            try:
                R['gt_thrust'][ns(m)] = tuple(cv.parse_command(m, cv.THRUSTER_NAMES, 'ground_truth/thrusters')[1])
            except cv.MessageError:
                continue
        for topic, key in (('ground_truth/end_effector/pose', 'mu_true'), ('end_effector/pose', 'mu_meas')):
            for m in each(topic):
                R[key][ns(m)] = (m.pose.position.x, m.pose.position.y)
        # The controller's outputs: the first answer of a stamp counts (a re-sent state gets the same answer; the
        # zero output after its state timeout, at the end, repeats the last stamp and must not replace it).
        for topic, key in (('controller/tracking_error', 'error'), ('controller/disturbance_estimate', 'dist')):
            for m in each(topic):
                R[key].setdefault(ns(m), (m.vector.x, m.vector.y))
        for topic, key, names in (('cmd/thrusters', 'thrusters', cv.THRUSTER_NAMES),
                                  ('cmd/joint_torques', 'torques', cv.JOINT_NAMES)):
            for m in each(topic):
                try:
                    stamp, values = cv.parse_command(m, names, topic)
                except cv.MessageError:
                    continue
                R[key].setdefault(stamp, tuple(values))
        self.raw = {t: [] for t in self.KEEP}
        return R

    def set_parameters(self, node: str, timeout: float = 30.0, **values) -> str | None:
        """Set parameters of node ``node`` (in the namespace); None when accepted, else the reason."""
        from rcl_interfaces.srv import SetParameters
        from rclpy.parameter import Parameter
        cli = self.node.create_client(SetParameters, self._full(f'{node}/set_parameters'))
        try:
            if not cli.wait_for_service(timeout_sec=timeout):
                return f'{node} offers no parameter service'
            req = SetParameters.Request()
            req.parameters = [Parameter(k, value=v).to_parameter_msg() for k, v in values.items()]
            fut = cli.call_async(req)
            end = time.monotonic() + timeout
            while not fut.done() and time.monotonic() < end:
                self.spin(0.05)
            if not fut.done():
                return f'{node} did not answer'
            bad = [r.reason for r in fut.result().results if not r.successful]
            return '; '.join(bad) or None
        finally:
            self.node.destroy_client(cli)

    def unmatched(self, nodes) -> set:
        """The topics of ``nodes`` (their publisher in the contract) this monitor has no matched publisher of."""
        self.spin(0.0)
        return {t.name for t in CONTRACT if t.publisher in nodes and self.subs[t.name].get_publisher_count() == 0}

    def subscribers(self, topic: str) -> int:
        """Readers of ``topic`` (relative to the namespace) in the graph, this monitor's own included."""
        return self.node.count_subscribers(self._full(topic))

    def publishers(self, topic: str) -> int:
        return self.node.count_publishers(self._full(topic))

    def _full(self, topic: str) -> str:
        return topic if topic.startswith('/') else f'{self.node.get_namespace().rstrip("/")}/{topic}'

    def spin(self, budget: float = 0.05):
        """Handle what has arrived, for about ``budget`` wall seconds. A stop request (``stop_requested``, set by
        the demo's SIGINT/SIGTERM handler) becomes a KeyboardInterrupt here, in plain Python, never inside an
        executor callback."""
        end = time.monotonic() + budget
        while time.monotonic() < end and self.context.ok():
            if self.stop_requested:
                raise KeyboardInterrupt
            self.executor.spin_once(timeout_sec=min(0.01, max(0.0, end - time.monotonic())))

    def real_time_factor(self) -> float | None:
        if self.wall_first_advance is None or self.wall_last is None:
            return None
        wall = self.wall_last - self.wall_first_advance
        return (self.sim_time - self.sim_first_advance) / wall if wall > 0 else None

    def close(self):
        self.executor.shutdown()
        self.node.destroy_node()
        self._rclpy.try_shutdown(context=self.context)


# --- figures from the records (pure) ------------------------------------------------------------------------------

def series_from_records(records: dict) -> dict:
    """Aligned arrays at the stamps where every record is present: t, mu_d (= error + measured end effector, what
    the controller tracked), mu_true, thrusters, joint_torques (commanded), tau_dis_hat, q_true, qd_true, and the
    applied thrust and joint torque (thrust_true, torque_true) when the simulator publishes them."""
    need = ('mu_true', 'mu_meas', 'error', 'thrusters', 'torques', 'gt_odom', 'gt_js')
    stamps = sorted(set.intersection(*(set(records[k]) for k in need)))
    width = {'mu_true': 2, 'mu_meas': 2, 'error': 2, 'thrusters': 4, 'torques': 2, 'gt_odom': 6, 'gt_js': 6}
    arr = {k: np.array([records[k][s] for s in stamps], float).reshape(len(stamps), width[k]) for k in need}
    t = np.array(stamps, dtype=np.int64) / 1e9
    psi = np.unwrap(arr['gt_odom'][:, 2]) if len(stamps) else np.zeros(0)
    c, s = np.cos(psi), np.sin(psi)
    u, v, r = arr['gt_odom'][:, 3], arr['gt_odom'][:, 4], arr['gt_odom'][:, 5]
    q = np.column_stack([arr['gt_odom'][:, 0], arr['gt_odom'][:, 1], psi, arr['gt_js'][:, 0], arr['gt_js'][:, 1]])
    qd = np.column_stack([c * u - s * v, s * u + c * v, r, arr['gt_js'][:, 2], arr['gt_js'][:, 3]])
    out = {'stamps': stamps, 't': t, 'mu_d': arr['error'] + arr['mu_meas'], 'mu_true': arr['mu_true'],
           'thrusters': arr['thrusters'], 'joint_torques': arr['torques'], 'q_true': q, 'qd_true': qd}
    if stamps and all(s in records['dist'] for s in stamps):
        out['tau_dis_hat'] = np.array([records['dist'][s] for s in stamps], float)
    if stamps and all(s in records['gt_thrust'] for s in stamps):
        out['thrust_true'] = np.array([records['gt_thrust'][s] for s in stamps], float)
        out['torque_true'] = arr['gt_js'][:, 4:6]
    return out


def true_lumped_disturbance(series: dict, plant, ctrl_params) -> np.ndarray:
    """tau_dis at every sample as `auvms evaluate` has it (evaluate.lumped_disturbance): the true acceleration
    from the true state and the applied actuator forces, the controller's model at the true state."""
    from auvms_sim.model.actuators import thruster_matrix
    from auvms_sim.model.planar import AUVMSModel

    from auvms_control.law.controller import TaskSpaceController
    from auvms_control.tools.evaluate import lumped_disturbance, truth_model
    model = AUVMSModel(plant.model)
    truth = truth_model(plant)
    ctrl = TaskSpaceController(ctrl_params, plant)
    fake = SimpleNamespace(model=model, B=thruster_matrix(plant.thrusters), state=None)
    out = np.empty((len(series['t']), 2))
    for i in range(len(out)):
        fake.state = SimpleNamespace(q=series['q_true'][i], qd=series['qd_true'][i], thrust=series['thrust_true'][i],
                                     joint_torque=series['torque_true'][i])
        out[i] = lumped_disturbance(ctrl, fake, truth, series['thrusters'][i], series['joint_torques'][i])
    return out


def demo_metrics(series: dict, plant, ctrl_params, extra: dict | None = None, settle_time: float | None = None) -> dict:
    """The `auvms evaluate` figures (tracking_metrics) of a ROS run's series, plus ``extra``."""
    from auvms_sim.model.actuators import thruster_matrix

    from auvms_control.law.controller import control_norm
    from auvms_control.tools.evaluate import tracking_metrics
    B = thruster_matrix(plant.thrusters)
    error = series['mu_d'] - series['mu_true']
    norms = control_norm(series['thrusters'] @ B.T, series['joint_torques']) if len(series['t']) else []
    est = ctrl_params.has_estimator and 'tau_dis_hat' in series
    tau_dis, reference = None, None
    if est and 'thrust_true' in series:
        tau_dis, reference = true_lumped_disturbance(series, plant, ctrl_params), 'noise-free (true state)'
    elif est:  # no applied thrust on the wire: mu_ddot from the recorded truth by central differences
        from auvms_control.tools.report import lumped_disturbance
        tau_dis = lumped_disturbance(series, plant, ctrl_params)
        reference = 'ground truth, mu_ddot by central differences (report.lumped_disturbance)'
    kw = {} if settle_time is None else {'settle_time': settle_time}
    m = tracking_metrics(series['t'], error, norms, series.get('tau_dis_hat') if est else None, tau_dis, **kw)
    if est:
        m['disturbance_reference'] = reference
    m.update(extra or {})
    return m


# --- the run --------------------------------------------------------------------------------------------------------

class Progress:
    """One line on stderr: a bar when it is a terminal, a line every 10 % otherwise."""

    def __init__(self, duration: float, stream=sys.stderr):
        self.duration = duration
        self.stream = stream
        self.tty = hasattr(stream, 'isatty') and stream.isatty()
        self.next_pct = 10
        self.last = 0.0

    def show(self, sim_time: float, rtf: float | None, force: bool = False):
        frac = min(1.0, sim_time / self.duration) if self.duration > 0 else 0.0
        rtf_text = '-' if rtf is None else f'{rtf:.1f}x'
        if self.tty:
            now = time.monotonic()
            if not force and now - self.last < 0.2:
                return
            self.last = now
            bar = '#' * int(30 * frac) + '-' * (30 - int(30 * frac))
            self.stream.write(f'\rauvms demo [{bar}] {sim_time:6.2f}/{self.duration:g} s sim  '
                              f'{rtf_text} real time ')
            self.stream.flush()
        elif 100 * frac >= self.next_pct or (force and self.next_pct <= 100):
            self.stream.write(f'auvms demo: {sim_time:.2f}/{self.duration:g} s sim ({100 * frac:.0f} %), '
                              f'{rtf_text} real time\n')
            self.stream.flush()
            while 100 * frac >= self.next_pct:
                self.next_pct += 10

    def end(self):
        if self.tty:
            self.stream.write('\n')
            self.stream.flush()


def _gate(launcher, monitor, ready, what: str, timeout: float = START_TIMEOUT):
    """Spin the monitor until ``ready()``, a node ends, or ``timeout`` s (x time_scale()): then UserError."""
    from auvms_control.tools.rosenv import scaled
    deadline = time.monotonic() + scaled(timeout)
    while not ready():
        monitor.spin(0.05)
        if launcher.ended() or time.monotonic() > deadline:
            raise UserError(f'start-up: {what} ' + ('(a node ended)' if launcher.ended() else
                                                    f'within {scaled(timeout):.0f} s'))


def _default_out() -> str:
    return os.path.join('bags', time.strftime('demo_%Y%m%d_%H%M%S'))


def _planar_setup(args, duration: float) -> SimpleNamespace:
    """The paper's robot: the scenario checked as the launcher does, its plant and controller parameters."""
    from auvms_sim.model.planar import AUVMSModel
    from auvms_sim.common.params import ParamError, from_dict, PlantParams, PLANT_SECTIONS

    from auvms_control.tools import launch
    from auvms_control.law.controller import ControllerParams
    try:
        data = launch.scenario_parameters(args.scenario)
        plant = from_dict(PlantParams, {k: data[k] for k in PLANT_SECTIONS})
        cdata = dict(data.get('controller') or {})
        if args.variant:
            cdata['variant'] = args.variant
        ctrl = from_dict(ControllerParams, cdata, 'controller.')
    except ParamError as exc:
        raise UserError(f'bad scenario: {exc}') from None
    seed = plant.simulation.seed if args.seed is None else int(args.seed)
    # The trajectory from the true initial end effector at t = 0 (as `auvms evaluate`), not the first noisy pose.
    mu0 = AUVMSModel(plant.model).end_effector(np.array(plant.initial.q, float))
    return SimpleNamespace(robot=None, plant=plant, ctrl=ctrl, seed=seed, variant=ctrl.variant, rate=ctrl.rate,
                           scenario=args.scenario, mu0=mu0[:2], overrides={},
                           common={'simulation.seed': seed, 'controller.variant': ctrl.variant})


def _robot_setup(args, robot, out: str) -> SimpleNamespace:
    """A URDF robot (its scenario or robot YAML): the simulator and controller get it as ``robot:=`` (the
    launcher's ``robot_overrides``; --seed and --variant go into a copy of the scenario in DIR/logs, since the
    robot's nodes take both from it), the trajectory node its trajectory section."""
    import yaml

    from auvms_sim.common.params import ParamError
    from auvms_control.tools import launch
    from auvms_control.tools.report.robot import UrdfRobot
    path = robot.path
    if args.seed is not None or args.variant is not None:
        scn = dict(robot.scn)
        scn['simulation'] = {**scn['simulation'], **({'seed': int(args.seed)} if args.seed is not None else {})}
        scn['controller'] = {**scn['controller'], **({'variant': args.variant} if args.variant else {})}
        path = os.path.join(out, 'logs', 'robot_scenario.yaml')
        with open(path, 'w', encoding='utf-8') as fh:
            fh.write(f'# auvms demo: {robot.path} with --seed/--variant\n')
            yaml.safe_dump(scn, fh, default_flow_style=None, sort_keys=False)
        robot = UrdfRobot(path)
    per = {}
    try:
        launch.robot_overrides(path, per)
    except ParamError as exc:
        raise UserError(f'bad robot scenario: {exc}') from None
    mu0 = robot.end_effector(robot.q0)  # the true initial end effector: the path's start, as the offline loop's
    return SimpleNamespace(robot=robot, plant=None, ctrl=None, seed=robot.seed, variant=robot.params.variant,
                           rate=robot.params.rate, scenario=None, mu0=mu0[:2], overrides=per, common={})


def run(args) -> int:
    from auvms_control.tools import launch
    from auvms_control.law.controller import VARIANTS
    from auvms_control.tools.evaluate import SETTLE_TIME
    from auvms_control.tools.report.robot import robot_of

    duration = DEFAULT_DURATION if args.duration is None else float(args.duration)
    if not (duration > 0 and math.isfinite(duration)):
        raise UserError(f'--duration must be a positive number of seconds, got {args.duration}')
    if args.seed is not None and args.seed < 0:
        raise UserError(f'--seed must be >= 0, got {args.seed}')
    if args.variant is not None and args.variant not in VARIANTS:
        raise UserError(f'unknown variant {args.variant!r} (known: {", ".join(VARIANTS)})')
    settle = SETTLE_TIME if getattr(args, 'settle_time', None) is None else float(args.settle_time)
    if not (math.isfinite(settle) and settle >= 0):
        raise UserError(f'--settle-time must be a non-negative number of seconds, got {args.settle_time}')
    robot = robot_of(args.scenario)
    if robot is not None and args.duration is None:
        duration = float(robot.scn['simulation'].get('duration', DEFAULT_DURATION))
    out = os.path.abspath(args.out or _default_out())
    if robot is None:
        setup = _planar_setup(args, duration)
    else:
        os.makedirs(os.path.join(out, 'logs'), exist_ok=True)
        setup = _robot_setup(args, robot, out)
    seed = setup.seed
    os.makedirs(os.path.join(out, 'logs'), exist_ok=True)
    free_run = bool(args.free_run)

    # Deeper publisher queues: the monitor and the recorder may fall behind a lockstep run by more than the
    # contract's 10 messages for a moment (a loaded machine); they must not lose any. A long first horizon: the
    # trajectory node, started last, may take seconds to match /clock, while its first message must carry the run.
    overrides = setup.overrides
    for node, values in {
        # Free run starts in lockstep too (the staged start-up below) and is switched over once the loop runs.
        'simulator': {'duration': duration, 'mode': 'lockstep', 'qos_depth': QOS_DEPTH},
        'controller': {'qos_depth': QOS_DEPTH},
        'trajectory': {'trajectory.start_from_state': False, 'trajectory.start': [float(x) for x in setup.mu0],
                       'trajectory.start_time': 0.0, 'trajectory.horizon': TRAJECTORY_HORIZON},
    }.items():
        overrides.setdefault(node, {}).update(values)
    nodes = ['simulator', 'controller', 'trajectory', 'recorder']
    from auvms_sim.ros.state_publisher_node import tf2_msgs_problem
    problem = tf2_msgs_problem()
    if problem:  # the run goes on without /tf: nothing of the loop needs it
        print(f'auvms demo: no /tf in the bag: {problem}', file=sys.stderr)
        overrides.pop('state_publisher', None)
    else:
        nodes.append('state_publisher')  # /tf, /tf_static, robot_description: the robot in Foxglove from the bag
    bag = os.path.join(out, 'demo.mcap')
    if os.path.exists(bag):
        raise UserError(f'{bag} exists (an earlier run): give another --out, or remove it')
    overrides['recorder'] = {'output': bag}
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    if not os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE'):
        os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'

    launcher = launch.Launcher(setup.scenario, NAMESPACE, nodes, overrides, setup.common,
                               log_dir=os.path.join(out, 'logs'))
    what = setup.variant if robot is None else f'{setup.robot.name}, {setup.variant}'
    print(f'auvms demo: {what}, {duration:g} s sim, seed {seed}, '
          f'{"free run" if free_run else "lockstep"}; output in {out}', file=sys.stderr)
    # The monitor keeps the planar robot's messages for its own series; a URDF robot's figures come from the bag.
    monitor = Monitor(NAMESPACE, keep=robot is None)
    progress = Progress(duration)
    result = None

    def request_stop(signum, frame):
        monitor.stop_requested = True
    previous = {sig: signal.signal(sig, request_stop) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        # Start-up in stages so that the recorder and the monitor see the run from t = 0 (discovery on one host
        # can take seconds): the recorder, the simulator (lockstep: it re-sends the state at t = 0 until answered)
        # and the controller (it answers nothing before it has a trajectory); once the recorder and this monitor
        # have matched the publisher of every topic of theirs, the trajectory node, which starts the loop.
        try:
            launcher.start_recorded(tick=lambda: monitor.spin(0.01), observers=1,
                                    also=lambda: {f'{t} (monitor)' for t in monitor.unmatched(('simulator',
                                                                                               'controller'))})
        except launch.LaunchError as exc:
            raise UserError(f'start-up: {exc}') from None
        if free_run:
            _gate(launcher, monitor, lambda: monitor.wall_first_advance is not None, 'the loop did not advance')
            reason = monitor.set_parameters('simulator', mode='free_run')
            if reason:
                raise UserError(f'cannot switch the simulator to free run: {reason}')
        stall = {'t': -1.0, 'wall': time.monotonic()}

        def tick():
            monitor.spin(0.05)
            progress.show(monitor.sim_time, monitor.real_time_factor())
            now = time.monotonic()
            if monitor.sim_time > stall['t']:
                stall.update(t=monitor.sim_time, wall=now)
            elif now - stall['wall'] > STALL_TIMEOUT:
                return f'no progress for {STALL_TIMEOUT:g} s at t = {monitor.sim_time:.3f} s'
            return None

        result = launcher.supervise(tick=tick, interval=0.0)
        monitor.stop_requested = False
        monitor.spin(0.5)  # what is still on its way
    except KeyboardInterrupt:
        launcher.stop()
    finally:
        launcher.stop()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        progress.show(monitor.sim_time, monitor.real_time_factor(), force=True)
        progress.end()
    code = 130 if result is None else result.code
    if result is not None and result.code != 0:
        print(f'auvms demo: {result.describe()}', file=sys.stderr)

    period = 1.0 / setup.rate
    expected = int(math.floor(min(monitor.sim_time, duration) / period + 1e-9)) + 1
    extra = {
        'variant': setup.variant, 'duration_s': 0.0, 'seed': seed,
        'rate_hz': setup.rate, 'mode': 'free_run' if free_run else 'lockstep',
        'real_time_factor': monitor.real_time_factor(),
        'samples': 0, 'expected_samples': expected,
        'message_counts': dict(monitor.counts),
        'dropped_samples': _recorder_dropped(os.path.join(out, 'logs', 'recorder.err')),
    }
    cdiag = next((v for k, v in monitor.diagnostics.items() if k.endswith('/controller')), {})
    for key, name in (('held_outputs', 'law_held'), ('saturated_updates', 'law_saturated')):
        if name in cdiag:
            extra[key] = int(cdiag[name])
    if code != 0:
        extra['incomplete'] = result.reason if result is not None else 'interrupted'
    if robot is None:
        metrics = _planar_metrics(monitor, setup, extra, expected, period, out, settle)
        monitor.close()
        _write_metrics(metrics, out)
        if bag and code == 0 and os.path.exists(bag):
            _report(bag, out, launcher.params_file, settle)
        return code
    monitor.close()
    metrics = dict(extra)
    if code == 0 and os.path.exists(bag):
        metrics = _robot_metrics(bag, out, setup.robot, extra, expected, period, settle)
    _write_metrics(metrics, out)
    return code


def _planar_metrics(monitor, setup, extra, expected, period, out, settle) -> dict:
    """The planar run's metrics from the monitor's records (the same tracking_metrics as the offline loop) and
    its series (DIR/series.npz)."""
    series = series_from_records(monitor.decode())
    extra.update(duration_s=float(series['t'][-1]) if len(series['t']) else 0.0, samples=len(series['t']))
    incomplete = _missing(monitor.records, expected, period)
    if incomplete:
        extra['missing_samples'] = incomplete
    metrics = demo_metrics(series, setup.plant, setup.ctrl, extra, settle) if len(series['t']) else {**extra}
    metrics['settle_time_s'] = settle
    if len(series['t']):
        # The series behind the figures, for comparisons (test_demo.py against `auvms evaluate`'s loop).
        np.savez(os.path.join(out, 'series.npz'), t=series['t'], mu_d=series['mu_d'], mu_true=series['mu_true'],
                 thrusters=series['thrusters'], joint_torques=series['joint_torques'],
                 **({'tau_dis_hat': series['tau_dis_hat']} if 'tau_dis_hat' in series else {}))
    return metrics


def _robot_metrics(bag, out, robot, extra, expected, period, settle) -> dict:
    """A URDF robot's run: its report from the bag (DIR/report/: the same series, metrics and figures as
    ``auvms report BAG --scenario``), and its metrics with the run's (``extra``: the monitor's message counts, the
    lockstep real-time factor, the recorder's lost samples) over the report's; DIR/series.npz."""
    from auvms_control.tools.report import write_report
    try:
        r = write_report(bag, os.path.join(out, 'report'), scenario=robot, settle_time=settle)
    except UserError as exc:
        print(f'auvms demo: no report: {exc}', file=sys.stderr)
        return dict(extra)
    print(f'auvms demo: report in {r["out_dir"]}')
    m = dict(r['metrics'])
    series = r['series']
    t = series['t']
    # Every control period from t = 0 has its state, its true error and its commands in the bag?
    ok = np.isfinite(series['mu_d'] - series['mu_true']).all(axis=1) & np.isfinite(series['thrusters']).all(axis=1)
    have = {int(round(x / period)) for x in t[ok]}
    miss = sorted(set(range(expected)) - have)
    m['bag_message_counts'] = m.pop('message_counts')
    m['bag_dropped_samples'] = m.pop('dropped_samples')
    m.update({k: v for k, v in extra.items() if k not in ('duration_s', 'samples')})
    m['samples'] = int(ok.sum())
    if miss:
        m['missing_samples'] = {'count': len(miss), 'first_s': [round(k * period, 6) for k in miss[:5]]}
    np.savez(os.path.join(out, 'series.npz'), t=t, mu_d=series['mu_d'], mu_true=series['mu_true'],
             thrusters=series['thrusters'], joint_torques=series['joint_torques'],
             **{k: series[k] for k in ('tau_dis_hat', 'tau_dis', 'error_measured') if k in series})
    return m


def _write_metrics(metrics: dict, out: str):
    path = os.path.join(out, 'metrics.json')
    with open(path, 'w', encoding='utf-8') as fh:
        json.dump(metrics, fh, indent=2)
        fh.write('\n')
    _print_summary(metrics, path)


def _recorder_dropped(log_path: str) -> int | None:
    """The samples the recorder counted lost (its closing summary line), None if it has none."""
    from auvms_control.tools.bench import _recorder_dropped as dropped
    return dropped(log_path)


def _missing(records: dict, expected: int, period: float) -> dict:
    """{record: {'count': n, 'first_s': [...]}} of the control periods missing from each record (lost messages)."""
    out = {}
    for key, rows in records.items():
        have = {int(round(s * 1e-9 / period)) for s in rows}
        miss = sorted(set(range(expected)) - have)
        if miss and not (key == 'dist' and not rows):
            out[key] = {'count': len(miss), 'first_s': [round(k * period, 6) for k in miss[:5]]}
    return out


def _print_summary(m: dict, path: str):
    def mm(v):
        return '-' if v is None else f'{v * 1e3:.3f} mm'
    settle = f'{m.get("settle_time_s", 10.0):g} s'
    what = m['variant'] if not m.get('robot') else f'{m["robot"]}, {m["variant"]}'
    lines = [f'auvms demo: {what} over ROS ({m["mode"]}), {m["duration_s"]:g} s sim',
             f'  rms error after {settle:<6} {mm(m.get("rms_error_m"))}',
             f'  max error after {settle:<6} {mm(m.get("max_error_m"))}',
             f'  converged (< 1 cm) at  ' + ('-' if m.get('convergence_time_s') is None
                                            else f'{m["convergence_time_s"]:.2f} s'),
             f'  max |tau|              ' + ('-' if m.get('max_control_norm') is None
                                            else f'{m["max_control_norm"]:.1f}')]
    if m.get('disturbance_estimate_error') is not None:
        lines.append(f'  disturbance estimate   {100 * m["disturbance_estimate_error"]:.1f} % off')
    rtf = m.get('real_time_factor')
    lines.append(f'  real-time factor       ' + ('-' if rtf is None else f'{rtf:.2f}x'))
    lines.append(f'  samples                {m["samples"]}/{m["expected_samples"]}')
    lines.append('  messages               ' + ', '.join(f'{k} {v}' for k, v in m['message_counts'].items()))
    lines.append(f'  written to {path}')
    print('\n'.join(lines))


def _report(bag: str, out: str, params_file: str, settle: float):
    try:
        from auvms_control.tools.report import write_report
    except ImportError:
        return
    try:
        r = write_report(bag, os.path.join(out, 'report'), scenario=params_file, settle_time=settle)
        print(f'auvms demo: report in {r["out_dir"]}')
    except UserError as exc:
        print(f'auvms demo: no report: {exc}', file=sys.stderr)
