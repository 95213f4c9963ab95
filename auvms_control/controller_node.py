"""The ``controller`` node: the task-space controller (auvms_control.controller) on ROS 2 topics.

It pairs ``odom`` and ``joint_states`` by stamp, evaluates the desired end-effector state at that stamp from the
latest ``trajectory`` (a horizon of points), runs the control law and answers with ``cmd/thrusters`` and
``cmd/joint_torques`` stamped with the state's stamp (the lockstep handshake), plus the body wrench before
allocation, the tracking error and the disturbance estimate.

Without a trajectory covering the state's stamp it answers nothing when ``wait_for_trajectory`` is true (a
lockstep simulator then waits, which keeps runs deterministic; a free-running one zeroes its actuators after its
command timeout), or zero commands when false (beyond the horizon it then holds the horizon's last point).
When the state stops for ``state_timeout`` wall seconds it publishes zero commands once.
A state stamp seen before is answered with the same command (a re-sent state is not integrated twice).

Bad input is refused, counted on /diagnostics and warned about (throttled), never used: odom and joint_states
that are not finite, malformed or beyond the plausibility bounds (conversions); a state stamped more than
``stamp_tolerance`` s ahead of the clock (``future_states``) or before the last answered one (``stale_states``;
after ``state_timeout`` without state such a state is taken as a restarted simulator and resets the law); a
trajectory that is malformed, not in frame world, beyond the bounds, or starts ``stamp_tolerance`` s after / ends
before the clock (``refused_trajectories``; the previous one is kept). The stamp checks against the clock apply
once /clock has been received.

The clock is the newest /clock, read from its bytes (rclpy's sim-time clock, use_sim_time, costs ~0.1 ms of Python
per /clock message, on the loop's critical path); without /clock no stamp is judged against a clock. Its timers
run on wall time.
"""
from __future__ import annotations

import math
import struct
import sys
import time
from dataclasses import dataclass

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Vector3Stamped, WrenchStamped
from nav_msgs.msg import Odometry
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock as RosClock
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import MultiDOFJointTrajectory

from auvms_sim import cdr
from auvms_sim import conversions as cv
from auvms_sim.nodeutil import (TypedParameters, defaults_of, field_docs, run_node, start_only_reason,
                                usage_text)
from auvms_sim.params import PLANT_SECTIONS, PlantParams, _b, _f, _i, from_dict

from .controller import ControllerParams, TaskSpaceController
from .trajectory import from_points, trajectory_from_cdr

NODE_NAME = 'controller'
_CLOCK = struct.Struct('<iI')  # builtin_interfaces/Time in a serialized rosgraph_msgs/Clock


@dataclass
class ControllerNodeParams:
    """The controller node's own parameters (top-level ROS names)."""
    wait_for_trajectory: bool = _b(True, 'answer no state that the trajectory does not cover (lockstep); '
                                         'false: zero commands / hold the last point')
    # Keep it above the simulator's lockstep_timeout (0.2 s): a live lockstep simulator re-sends its state that
    # often while it waits, so only a simulator that is gone triggers the zero output (stamped like the last
    # answer: a second answer for one stamp, which the simulator takes after the first, in order).
    state_timeout: float = _f(0.5, 'pos', 'wall s without a state after which zero commands are published once')
    stamp_tolerance: float = _f(1.0, 'pos', 'sim s a state or trajectory stamp may lead the clock (else refused)')
    diagnostics_period: float = _f(1.0, 'pos', 'wall s between /diagnostics messages')
    # Only observers read them (recorder, plots), and every message costs each reader a wake-up.
    observers_period: float = _f(0.0, 'nonneg', 'sim s between controller/* messages (body_wrench, '
                                                'tracking_error, disturbance_estimate); 0 = with every answer')
    qos_depth: int = _i(500, 'pos', 'keep-last depth of the state and command topics')


@dataclass
class ControllerConfig:
    plant: PlantParams
    controller: ControllerParams
    node: ControllerNodeParams


def build_config(data: dict) -> ControllerConfig:
    plant = from_dict(PlantParams, {k: data[k] for k in PLANT_SECTIONS if k in data})
    ctrl = from_dict(ControllerParams, data.get('controller'), 'controller.')
    node = from_dict(ControllerNodeParams,
                     {k: data[k] for k in data if k in ControllerNodeParams.__annotations__})
    return ControllerConfig(plant, ctrl, node)


def frozen_reason(name: str) -> str | None:
    return start_only_reason(name, "the controller's model", 'controller')


def all_defaults() -> dict:
    d = defaults_of(PlantParams())
    d.update(defaults_of(ControllerParams(), 'controller.'))
    d.update(defaults_of(ControllerNodeParams()))
    return d


def all_docs() -> dict:
    d = field_docs(PlantParams)
    d.update(field_docs(ControllerParams, 'controller.'))
    d.update(field_docs(ControllerNodeParams))
    return d


TOPICS = ('odom [nav_msgs/Odometry] (in)', 'joint_states [sensor_msgs/JointState] (in)', '/clock [rosgraph_msgs/Clock] (in)',
          'trajectory [trajectory_msgs/MultiDOFJointTrajectory, transient local] (in)',
          'cmd/thrusters [sensor_msgs/JointState: thruster_1..4 effort N] (out)',
          'cmd/joint_torques [sensor_msgs/JointState: joint1, joint2 effort N m] (out)',
          'controller/body_wrench [geometry_msgs/WrenchStamped, base_link] (out)',
          'controller/tracking_error [geometry_msgs/Vector3Stamped, world, m] (out)',
          'controller/disturbance_estimate [geometry_msgs/Vector3Stamped, world, N] (out)',
          '/diagnostics [diagnostic_msgs/DiagnosticArray] (out)')


# --- helpers (pure) ------------------------------------------------------------------------------------------------

MAX_TRAJECTORY_ACCELERATION = 100.0  # m/s^2: a plausibility bound, as conversions.MAX_* for states


def check_trajectory(sampler, now: float | None, tolerance: float) -> None:
    """ValueError unless the trajectory's points are within the plausibility bounds and, when the clock is known
    (``now`` s; None before the first /clock), it neither starts more than ``tolerance`` s after it nor ends more
    than ``tolerance`` s before it (a message from another run, or a clock gone wrong)."""
    for name, values, limit in (('position', sampler.pos, cv.MAX_POSITION), ('velocity', sampler.vel, cv.MAX_SPEED),
                                ('acceleration', sampler.acc, MAX_TRAJECTORY_ACCELERATION)):
        worst = float(np.abs(values).max())
        if worst > limit:
            raise ValueError(f'{name} {worst:g} is out of range (|value| <= {limit:g})')
    if now is None:
        return
    if sampler.t_start > now + tolerance:
        raise ValueError(f'starts at {sampler.t_start:.3f} s, {sampler.t_start - now:.3f} s after the clock')
    if sampler.t_end < now - tolerance:
        raise ValueError(f'ended at {sampler.t_end:.3f} s, {now - sampler.t_end:.3f} s before the clock')


def desired_at(sampler, t: float, wait: bool):
    """(mu_d, mu_dot_d, mu_ddot_d) at t from a trajectory.PointSampler, or None when the controller must wait.

    Before the horizon's first point the sampler holds it (the start point, at rest): covered. After the last
    point: None when ``wait`` (lockstep: the next message will cover it), else the last point held at rest.
    """
    if sampler is None or (wait and t > sampler.t_end):
        return None
    return sampler.sample(t)


def warm_up(cfg: ControllerConfig) -> None:
    """Two updates of a throwaway controller at the initial state: the law's compiled kernels (numba cache) load
    now, not at the first state, which would otherwise wait 0.2-0.8 s for its answer (a hole in a free run)."""
    ctrl = TaskSpaceController(cfg.controller, cfg.plant)
    q, zero = np.array(cfg.plant.initial.q, float), np.zeros(2)
    for t in (0.0, ctrl.period):
        ctrl.update(t, q, np.zeros(len(q)), zero, zero, zero)


# --- the node -----------------------------------------------------------------------------------------------------

class ControllerNode(Node):
    """The controller; see the module docstring."""

    def __init__(self, **node_kwargs):
        super().__init__(NODE_NAME, **node_kwargs)
        self.finished = False
        self.exit_code = 0
        self.params = TypedParameters(self, all_defaults(), all_docs(), build_config, frozen_reason,
                                      self._on_params_changed,
                                      owned=tuple(f'{s}.' for s in PLANT_SECTIONS) + ('controller.',))
        self.cfg = self.params.current()  # ParamError ends the node (exit 2)
        self.params.watch()
        self.ctrl = TaskSpaceController(self.cfg.controller, self.cfg.plant)
        warm_up(self.cfg)
        self.seed = self.cfg.plant.simulation.seed

        qos = QoSProfile(depth=self.cfg.node.qos_depth, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)
        traj_qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                              durability=DurabilityPolicy.TRANSIENT_LOCAL)
        pub = self.create_publisher
        self.pub_thr = pub(JointState, 'cmd/thrusters', qos)
        self.pub_jt = pub(JointState, 'cmd/joint_torques', qos)
        self.pub_wrench = pub(WrenchStamped, 'controller/body_wrench', qos)
        self.pub_error = pub(Vector3Stamped, 'controller/tracking_error', qos)
        self.pub_dist = pub(Vector3Stamped, 'controller/disturbance_estimate', qos)
        self.pub_diag = pub(DiagnosticArray, '/diagnostics', qos)
        # The newest state only: a controller that falls behind a free-running simulator answers the present,
        # not a queue of past states (lockstep has one state in flight, so nothing is lost there).
        latest = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
        # Raw, read by auvms_sim.cdr and checked by the conversions (an rclpy Odometry object costs tens of µs).
        self.create_subscription(Odometry, 'odom', self._on_odom, latest, raw=True)
        self.create_subscription(JointState, 'joint_states', self._on_joint_states, latest, raw=True)
        # The outputs as CDR bytes (auvms_sim.cdr; test_cdr.py checks them against rclpy's serialization).
        self.wire_thr = cdr.JointStateWriter(cv.THRUSTER_NAMES, positions=False, velocities=False)
        self.wire_jt = cdr.JointStateWriter(cv.JOINT_NAMES, positions=False, velocities=False)
        self.wire_wrench = cdr.PlanarVectorWriter('wrench', cv.BASE_LINK)
        self.wire_vector = cdr.PlanarVectorWriter('vector', cv.WORLD)
        self.wire_vehicle, self.wire_arm = cdr.VehicleReader(), cdr.ArmReader()
        # Raw: rclpy would build ~10 Python objects per point (~2 ms a message, a stall of the loop); the few
        # numbers needed are read from the bytes (trajectory.trajectory_from_cdr).
        self.create_subscription(MultiDOFJointTrajectory, 'trajectory', self._on_trajectory, traj_qos, raw=True)
        self.sim_clock_ns = None  # the newest /clock (_clock_ns)
        self.create_subscription(RosClock, '/clock', self._on_clock, latest, raw=True)

        self.counters = {'states': 0, 'answers': 0, 'repeated_answers': 0, 'refused_odom': 0,
                         'refused_joint_states': 0, 'stale_states': 0, 'future_states': 0, 'trajectories': 0,
                         'refused_trajectories': 0,
                         'waiting_for_trajectory': 0, 'zero_outputs': 0, 'state_timeouts': 0, 'resets': 0,
                         'parameter_changes_refused': 0}
        self.odom = None    # (stamp ns, pose, nu)
        self.arm = None     # (stamp ns, pos, vel)
        self.desired = None
        self.pending = None  # a paired state waiting for a trajectory that covers it
        self.last_stamp = None
        self.last_answer = None  # the messages of the last answer, re-sent for a repeated stamp
        self.psi_prev = None
        self.started = False
        self.last_state_wall = None
        self.next_observers_t = -math.inf  # sim s: controller/* topics due (observers_period)
        self.timed_out = False
        self._warned_at = {}
        # On wall time, not the node's (sim) clock: when the simulator stops, /clock stops with its state, and a
        # sim-time timer would never see the state go stale.
        wall = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(0.1, self._check_state_timeout, clock=wall)
        self.create_timer(self.cfg.node.diagnostics_period, self._publish_diagnostics, clock=wall)
        self.get_logger().info(f'variant {self.cfg.controller.variant} at {self.cfg.controller.rate:g} Hz')

    # --- parameters -------------------------------------------------------------------------------------------
    def _on_params_changed(self, cfg, names):
        old = self.ctrl
        self.cfg = cfg
        if any(n.startswith('controller.') for n in names):
            new = TaskSpaceController(cfg.controller, cfg.plant)
            new.continue_from(old)  # the one place a run is carried over (integrators, estimator, counters)
            self.ctrl = new
        self.get_logger().info(f'parameters changed: {", ".join(sorted(names))}')

    def _warn(self, key, text, every=2.0):
        now = time.monotonic()
        if now - self._warned_at.get(key, -math.inf) >= every:
            self._warned_at[key] = now
            self.get_logger().warning(text)

    # --- inputs -----------------------------------------------------------------------------------------------
    def _clock_ns(self):
        """The newest /clock, ns; None before the first one: no stamp is judged against a clock."""
        return self.sim_clock_ns

    def _on_clock(self, data):
        if len(data) >= 12 and data[:2] == b'\x00\x01':  # (a malformed /clock is not ours to judge: ignored)
            sec, nanosec = _CLOCK.unpack_from(data, 4)
            if sec >= 0 and nanosec < cv.NS and (sec or nanosec):
                self.sim_clock_ns = sec * cv.NS + nanosec

    def _stamp_ok(self, stamp: int, what: str) -> bool:
        """False (counted, warned) for a state stamped ahead of the clock, or before the last answered state while
        states flow (after state_timeout without any, an earlier stamp is a restarted simulator: accepted)."""
        now = self._clock_ns()
        if now is not None and stamp > now + cv.time_to_ns(self.cfg.node.stamp_tolerance):
            self.counters['future_states'] += 1
            self._warn('future', f'{what} stamped {stamp / cv.NS:.3f} s, {(stamp - now) / cv.NS:.3f} s ahead of the '
                                 f'clock: refused [{self.counters["future_states"]} so far]')
            return False
        if self.last_stamp is not None and stamp < self.last_stamp and not self.timed_out:
            self.counters['stale_states'] += 1
            self._warn('stale', f'{what} stamped {stamp / cv.NS:.3f} s, before the last state answered '
                                f'({self.last_stamp / cv.NS:.3f} s): refused [{self.counters["stale_states"]} so far]')
            return False
        return True

    def _on_odom(self, data):
        try:
            odom = self.wire_vehicle.read(data)
        except cv.MessageError as exc:
            self.counters['refused_odom'] += 1
            self._warn('odom', f'odom refused: {exc} [{self.counters["refused_odom"]} so far]')
            return
        if self._stamp_ok(odom[0], 'odom'):
            self.odom = odom
            self._try_pair()

    def _on_joint_states(self, data):
        try:
            arm = self.wire_arm.read(data)
        except cv.MessageError as exc:
            self.counters['refused_joint_states'] += 1
            self._warn('js', f'joint_states refused: {exc} [{self.counters["refused_joint_states"]} so far]')
            return
        if self._stamp_ok(arm[0], 'joint_states'):
            self.arm = arm
            self._try_pair()

    def _on_trajectory(self, data):
        try:
            frame_id, points = trajectory_from_cdr(data)
            if frame_id not in (cv.WORLD, ''):
                raise ValueError(f'frame {frame_id!r}, expected {cv.WORLD!r}')
            sampler = from_points(*points)
            now = self._clock_ns()
            check_trajectory(sampler, None if now is None else cv.ns_to_time(now), self.cfg.node.stamp_tolerance)
        except ValueError as exc:
            self.counters['refused_trajectories'] += 1
            self._warn('traj', f'trajectory refused (the previous one is kept): {exc} '
                               f'[{self.counters["refused_trajectories"]} so far]')
            return
        self.desired = sampler
        self.counters['trajectories'] += 1
        if self.pending is not None:
            state, self.pending = self.pending, None
            self._answer(*state)

    def _try_pair(self):
        if self.odom is None or self.arm is None or self.odom[0] != self.arm[0]:
            return
        (stamp, pose, nu), (_, pos, vel) = self.odom, self.arm
        self.odom = self.arm = None  # a re-sent state pairs again, once
        self.last_state_wall = time.monotonic()
        if self.timed_out:
            self.timed_out = False
            self.get_logger().info('state again')
        self._answer(stamp, pose, nu, pos, vel)

    # --- the answer -------------------------------------------------------------------------------------------
    def _answer(self, stamp, pose, nu, pos, vel):
        if stamp == self.last_stamp and self.last_answer is not None:
            self.counters['repeated_answers'] += 1
            for pub, msg in zip((self.pub_thr, self.pub_jt), self.last_answer):
                pub.publish(msg)
            return
        if self.last_stamp is not None and stamp < self.last_stamp:
            self.get_logger().warning('state time went backwards (simulator restarted?): controller reset')
            self.started = False
            self.psi_prev = None
        t = cv.ns_to_time(stamp)
        wait = self.cfg.node.wait_for_trajectory
        desired = desired_at(self.desired, t, wait)
        if desired is None:
            if wait:
                self.pending = (stamp, pose, nu, pos, vel)
                self.counters['waiting_for_trajectory'] += 1
                self._warn('wait', f'waiting for a trajectory that covers t = {t:.3f} s', every=5.0)
            else:
                self._publish_zero(stamp)
            return
        q, qd = cv.state_from_messages(pose, nu, pos, vel, self.psi_prev)
        self.psi_prev = q[2]
        if not self.started:
            self.ctrl.reset(q, self.seed)
            self.started = True
            self.counters['resets'] += 1
        out = self.ctrl.update(t, q, qd, *desired)
        self.counters['states'] += 1
        self._publish(stamp, out.thrusters, out.joint_torques)
        period = self.cfg.node.observers_period
        if period > 0 and t < self.next_observers_t - 1e-9:
            return
        self.next_observers_t = t + period
        self.pub_wrench.publish(self.wire_wrench.encode(stamp, out.body_wrench))
        self.pub_error.publish(self.wire_vector.encode(stamp, out.error))
        self.pub_dist.publish(self.wire_vector.encode(stamp, out.tau_dis_hat))

    def _publish(self, stamp, thrusters, torques):
        msgs = (self.wire_thr.encode(stamp, thrusters), self.wire_jt.encode(stamp, torques))
        self.pub_thr.publish(msgs[0])
        self.pub_jt.publish(msgs[1])
        self.last_stamp = stamp
        self.last_answer = msgs
        self.counters['answers'] += 1

    def _publish_zero(self, stamp):
        self.counters['zero_outputs'] += 1
        self._publish(stamp, np.zeros(4), np.zeros(2))

    def _check_state_timeout(self):
        if self.last_state_wall is None or self.timed_out or self.pending is not None:
            return  # (pending: a state came, the wait is for a trajectory that covers it)
        if time.monotonic() - self.last_state_wall > self.cfg.node.state_timeout:
            self.timed_out = True
            self.counters['state_timeouts'] += 1
            self.get_logger().warning(f'no state for {self.cfg.node.state_timeout:g} s: zero commands')
            if self.last_stamp is not None:
                self._publish_zero(self.last_stamp)

    def _publish_diagnostics(self):
        self.counters['parameter_changes_refused'] = self.params.refused
        c = dict(self.counters)
        c.update({f'law_{k}': v for k, v in self.ctrl.stats.items()})
        c['variant'] = self.cfg.controller.variant
        refused = (c['refused_odom'] + c['refused_joint_states'] + c['refused_trajectories'] + c['stale_states']
                   + c['future_states'])
        level = 1 if refused or self.timed_out else 0
        text = 'ok' if not level else ('input refused' if refused else 'no state')
        now = (self._clock_ns() or 0) * 1e-9
        self.pub_diag.publish(cv.diagnostics_msg(now, f'auvms/{self.get_name()}', c, text, level))

    def on_shutdown(self):
        pass


def main(argv=None) -> int:
    argv = list(sys.argv if argv is None else argv)
    usage = usage_text('controller', __doc__.strip().splitlines()[0], all_defaults(), all_docs(), TOPICS)
    return run_node(ControllerNode, argv, usage, 'controller')


if __name__ == '__main__':
    sys.exit(main())
