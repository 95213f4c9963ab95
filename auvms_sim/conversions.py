"""Message <-> core conversions for the simulator and controller nodes. Pure functions, no rclpy.

The nodes only move data between these functions and their publishers/subscriptions, so everything that can
go wrong with a message (NaN, wrong lengths, unknown names, bad stamps) is decided here, where a test (also a
property-based one) can feed it directly.

Conventions (docs/topics, REP-103/105): frames ``world`` (x forward/east-ish, z up, planar) and ``base_link``;
odometry twist in base_link (u, v, r); times are integer nanoseconds on the wire, so that a command can be
paired with the state it answers by exact equality of stamps.
"""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import (Point, PoseStamped, Quaternion, Vector3, Vector3Stamped, WrenchStamped)
from nav_msgs.msg import Odometry
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

WORLD = 'world'
BASE_LINK = 'base_link'
JOINT_NAMES = ('joint1', 'joint2')
THRUSTER_NAMES = ('thruster_1', 'thruster_2', 'thruster_3', 'thruster_4')
NS = 1_000_000_000


class MessageError(ValueError):
    """A message that cannot be used (the reason says why); the node refuses it and counts it."""


# --- time -------------------------------------------------------------------------------------------------------

def time_to_ns(t: float) -> int:
    """Seconds -> integer nanoseconds (rounded: k * dt lands on the same integer every time)."""
    return int(round(float(t) * NS))


def split_ns(ns: int) -> tuple[int, int]:
    """Integer nanoseconds -> (sec, nanosec) of a builtin_interfaces/Time; MessageError for a negative time."""
    if ns < 0:
        raise MessageError(f'negative time {ns} ns')
    return divmod(int(ns), NS)


def ns_to_stamp(ns: int) -> Time:
    sec, nanosec = split_ns(ns)
    return Time(sec=sec, nanosec=nanosec)


def to_stamp(t: float) -> Time:
    return ns_to_stamp(time_to_ns(t))


def stamp_ns(stamp) -> int:
    """builtin_interfaces/Time -> integer nanoseconds; MessageError for a negative time or nanosec >= 1e9 (the
    message type allows both; neither is a time)."""
    sec, nanosec = int(stamp.sec), int(stamp.nanosec)
    if sec < 0 or not 0 <= nanosec < NS:
        raise MessageError(f'bad stamp sec={sec} nanosec={nanosec} (want sec >= 0, 0 <= nanosec < 1e9)')
    return sec * NS + nanosec


def ns_to_time(ns: int) -> float:
    return ns / NS


def clock_msg(t: float) -> Clock:
    return Clock(clock=to_stamp(t))


# --- orientation ------------------------------------------------------------------------------------------------

def yaw_quaternion(psi: float) -> Quaternion:
    """Rotation about world z by psi (REP-103: z up, yaw counter-clockwise)."""
    return Quaternion(x=0.0, y=0.0, z=math.sin(0.5 * psi), w=math.cos(0.5 * psi))


def quaternion_yaw(q) -> float:
    """Yaw of a quaternion (any roll/pitch is projected out; planar system)."""
    return yaw_of(q.x, q.y, q.z, q.w)


def yaw_of(x: float, y: float, z: float, w: float) -> float:
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def unwrap(angle: float, previous: float | None) -> float:
    """``angle`` shifted by a multiple of 2 pi to lie within pi of ``previous`` (a continuous heading)."""
    if previous is None or not math.isfinite(previous):
        return angle
    return angle + 2.0 * math.pi * round((previous - angle) / (2.0 * math.pi))


def _finite(name: str, values) -> None:
    for i, v in enumerate(values):
        if not math.isfinite(v):
            raise MessageError(f'{name}[{i}] is not finite ({v})')


# Plausibility bounds of a measured state: far beyond anything this vehicle does (60 N thrusters: ~1.5 m/s), so
# only a corrupt message trips them; the law is not meant for, e.g., a 1e12 m position or a 1e6 rad/s joint.
MAX_POSITION = 1.0e4      # m, |x|, |y| of the vehicle
MAX_SPEED = 50.0          # m/s, |u|, |v|
MAX_RATE = 100.0          # rad/s, |r| and joint rates
MAX_JOINT_ANGLE = 1.0e3   # rad (multi-turn joints allowed)


def _in_range(name: str, values, limit: float) -> None:
    for i, v in enumerate(values):
        if abs(v) > limit:
            raise MessageError(f'{name}[{i}] = {v:g} is out of range (|value| <= {limit:g})')


def clamp(values, limit: float) -> tuple[np.ndarray, int]:
    """(values clipped to +-limit, how many were beyond it): out-of-range commands are clamped, and counted."""
    values = np.asarray(values, float)
    return np.clip(values, -limit, limit), int(np.count_nonzero(np.abs(values) > limit))


# --- simulator -> world: states -----------------------------------------------------------------------------------

def odometry_msg(t: float, q: Sequence[float], nu: Sequence[float], pose_var=(0.0, 0.0, 0.0),
                 twist_var=(0.0, 0.0, 0.0), frame_id: str = WORLD, child_frame_id: str = BASE_LINK) -> Odometry:
    """The vehicle: pose (x, y, psi) in ``world``, twist nu = (u, v, r) in ``base_link`` (REP-105).

    pose_var / twist_var: variances of (x, y, psi) and (u, v, r) on the covariance diagonals; the out-of-plane
    entries are 0 (the motion is planar by construction).
    """
    msg = Odometry()
    msg.header.stamp = to_stamp(t)
    msg.header.frame_id = frame_id
    msg.child_frame_id = child_frame_id
    msg.pose.pose.position = Point(x=float(q[0]), y=float(q[1]), z=0.0)
    msg.pose.pose.orientation = yaw_quaternion(float(q[2]))
    msg.twist.twist.linear = Vector3(x=float(nu[0]), y=float(nu[1]), z=0.0)
    msg.twist.twist.angular = Vector3(x=0.0, y=0.0, z=float(nu[2]))
    pc = [0.0] * 36
    tc = [0.0] * 36
    for i, k in enumerate((0, 7, 35)):  # x, y, yaw / u, v, r on the 6x6 diagonals
        pc[k] = float(pose_var[i])
        tc[k] = float(twist_var[i])
    msg.pose.covariance = pc
    msg.twist.covariance = tc
    return msg


def joint_state_msg(t: float, names: Sequence[str], position=(), velocity=(), effort=()) -> JointState:
    msg = JointState()
    msg.header.stamp = to_stamp(t)
    msg.name = list(names)
    msg.position = [float(v) for v in position]
    msg.velocity = [float(v) for v in velocity]
    msg.effort = [float(v) for v in effort]
    return msg


def arm_state_msg(t: float, q: Sequence[float], qd: Sequence[float], torque: Sequence[float]) -> JointState:
    """The arm from a 5-vector state: position, velocity and applied motor torque of joint1, joint2."""
    return joint_state_msg(t, JOINT_NAMES, q[3:5], qd[3:5], torque)


def pose_msg(t: float, xy: Sequence[float], yaw: float = 0.0, frame_id: str = WORLD) -> PoseStamped:
    msg = PoseStamped()
    msg.header.stamp = to_stamp(t)
    msg.header.frame_id = frame_id
    msg.pose.position = Point(x=float(xy[0]), y=float(xy[1]), z=0.0)
    msg.pose.orientation = yaw_quaternion(float(yaw))
    return msg


def end_effector_msg(t: float, q: Sequence[float], mu: Sequence[float]) -> PoseStamped:
    """End-effector pose: position mu, heading of link 2 (psi + theta1 + theta2)."""
    return pose_msg(t, mu, float(q[2] + q[3] + q[4]))


# --- world -> controller: states ------------------------------------------------------------------------------------

def odometry_to_vehicle(msg: Odometry) -> tuple[int, np.ndarray, np.ndarray]:
    """(stamp ns, [x, y, psi] with psi in (-pi, pi], nu = [u, v, r]) of an Odometry; MessageError if unusable
    (not finite, not a unit quaternion, beyond the MAX_* plausibility bounds, a bad stamp)."""
    p, o = msg.pose.pose.position, msg.pose.pose.orientation
    tw = msg.twist.twist
    return vehicle_from_fields(msg.header.stamp, (p.x, p.y), (o.x, o.y, o.z, o.w),
                               (tw.linear.x, tw.linear.y, tw.angular.z))


def vehicle_from_fields(stamp, xy, quaternion, twist) -> tuple[int, np.ndarray, np.ndarray]:
    """The checks and result of odometry_to_vehicle, from the fields it reads (stamp: anything with sec and
    nanosec; quaternion x, y, z, w; twist: linear x, y and angular z). auvms_sim.cdr's fast readers call it too."""
    ox, oy, oz, ow = quaternion
    _finite('odom pose', (xy[0], xy[1], ox, oy, oz, ow))
    _finite('odom twist', twist)
    if abs(ox * ox + oy * oy + oz * oz + ow * ow - 1.0) > 1e-3:
        raise MessageError('odom orientation is not a unit quaternion')
    _in_range('odom position', xy, MAX_POSITION)
    _in_range('odom linear velocity', twist[:2], MAX_SPEED)
    _in_range('odom angular velocity', twist[2:], MAX_RATE)
    stamp = stamp_ns(stamp)
    psi = yaw_of(ox, oy, oz, ow)
    return stamp, np.array([xy[0], xy[1], psi]), np.array(twist, dtype=float)


def _by_name(msg_names, values, wanted: Sequence[str], field: str, what: str) -> np.ndarray:
    """``values`` reordered as ``wanted`` (by the message's names); MessageError for lengths and names (the caller
    checks the numbers)."""
    if len(values) != len(msg_names):
        raise MessageError(f'{what}: {len(msg_names)} names but {len(values)} {field} values')
    index = {}
    for i, n in enumerate(msg_names):
        if n in index:
            raise MessageError(f'{what}: name {n!r} given twice')
        index[n] = i
    unknown = sorted(set(index) - set(wanted))
    if unknown:
        raise MessageError(f'{what}: unknown name(s) {", ".join(map(repr, unknown))} '
                           f'(expected {", ".join(wanted)})')
    missing = [n for n in wanted if n not in index]
    if missing:
        raise MessageError(f'{what}: missing {", ".join(missing)}')
    return np.array([float(values[index[n]]) for n in wanted])


def joint_state_to_arm(msg: JointState) -> tuple[int, np.ndarray, np.ndarray]:
    """(stamp ns, [theta1, theta2], [theta1_dot, theta2_dot]) of the arm's JointState (names in any order)."""
    pos = _by_name(msg.name, msg.position, JOINT_NAMES, 'position', 'joint_states')
    vel = _by_name(msg.name, msg.velocity, JOINT_NAMES, 'velocity', 'joint_states')
    return arm_from_fields(msg.header.stamp, pos, vel)


def arm_from_fields(stamp, pos: np.ndarray, vel: np.ndarray) -> tuple[int, np.ndarray, np.ndarray]:
    """The checks and result of joint_state_to_arm once the values are in JOINT_NAMES order."""
    _finite('joint_states position', pos)
    _finite('joint_states velocity', vel)
    _in_range('joint_states position', pos, MAX_JOINT_ANGLE)
    _in_range('joint_states velocity', vel, MAX_RATE)
    return stamp_ns(stamp), pos, vel


def state_from_messages(vehicle_pose, nu, arm_pos, arm_vel, previous_psi: float | None = None):
    """(q, qd): generalized position and world-frame rates from the vehicle and arm measurements.

    The heading is unwrapped against ``previous_psi`` (odometry carries it modulo 2 pi); the world rates are the
    body velocity rotated by the measured heading, as the plant's sensors compute them.
    """
    psi = unwrap(float(vehicle_pose[2]), previous_psi)
    c, s = math.cos(psi), math.sin(psi)
    q = np.array([vehicle_pose[0], vehicle_pose[1], psi, arm_pos[0], arm_pos[1]], float)
    qd = np.array([c * nu[0] - s * nu[1], s * nu[0] + c * nu[1], nu[2], arm_vel[0], arm_vel[1]], float)
    return q, qd


# --- commands ---------------------------------------------------------------------------------------------------

def command_msg(stamp, names: Sequence[str], effort: Sequence[float]) -> JointState:
    """A command (thruster forces or joint torques) as JointState effort; ``stamp`` is the answered state's."""
    msg = JointState()
    msg.header.stamp = stamp if isinstance(stamp, Time) else ns_to_stamp(stamp)
    msg.name = list(names)
    msg.effort = [float(v) for v in effort]
    return msg


def parse_command(msg: JointState, names: Sequence[str], what: str) -> tuple[int, np.ndarray]:
    """(stamp ns, efforts ordered as ``names``) of a command; MessageError (NaN/Inf, lengths, names, a bad stamp)
    otherwise. Values beyond the actuator limits are not refused here: the simulator clamps and counts them.

    Only ``effort`` is read; position and velocity may be empty or anything.
    """
    return command_from_fields(msg.header.stamp, _by_name(msg.name, msg.effort, names, 'effort', what), what)


def command_from_fields(stamp, values: np.ndarray, what: str) -> tuple[int, np.ndarray]:
    """The checks and result of parse_command once the values are in the expected names' order."""
    _finite(f'{what} effort', values)
    return stamp_ns(stamp), values


# --- trajectory ---------------------------------------------------------------------------------------------------

def trajectory_msg(stamp_ns: int, offsets_ns, pos, vel, acc, joint_name: str, frame_id: str = WORLD):
    """MultiDOFJointTrajectory of one joint: per point a translation (x, y, 0) with identity rotation, linear
    velocity and acceleration (x, y, 0), time_from_start = offsets_ns (the trajectory node sends the same
    message as CDR bytes: auvms_sim.cdr.TrajectoryWriter; this is its reference)."""
    from builtin_interfaces.msg import Duration
    from geometry_msgs.msg import Transform, Twist
    from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint
    msg = MultiDOFJointTrajectory()
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.header.frame_id = frame_id
    msg.joint_names = [joint_name]
    points = []
    for k, p, v, a in zip(np.asarray(offsets_ns).tolist(), np.asarray(pos).tolist(), np.asarray(vel).tolist(),
                          np.asarray(acc).tolist()):
        pt = MultiDOFJointTrajectoryPoint()
        tr = Transform()
        tr.translation.x, tr.translation.y = p
        tr.rotation.w = 1.0
        tw, ta = Twist(), Twist()
        tw.linear.x, tw.linear.y = v
        ta.linear.x, ta.linear.y = a
        pt.transforms, pt.velocities, pt.accelerations = [tr], [tw], [ta]
        sec, nanosec = divmod(int(k), NS)
        pt.time_from_start = Duration(sec=sec, nanosec=nanosec)
        points.append(pt)
    msg.points = points
    return msg


# --- controller outputs -----------------------------------------------------------------------------------------

def wrench_msg(stamp, wrench: Sequence[float], frame_id: str = BASE_LINK) -> WrenchStamped:
    """Body wrench [X, Y, N] (force x, y, moment about z) in base_link."""
    msg = WrenchStamped()
    msg.header.stamp = stamp if isinstance(stamp, Time) else ns_to_stamp(stamp)
    msg.header.frame_id = frame_id
    msg.wrench.force = Vector3(x=float(wrench[0]), y=float(wrench[1]), z=0.0)
    msg.wrench.torque = Vector3(x=0.0, y=0.0, z=float(wrench[2]))
    return msg


def vector_msg(stamp, xy: Sequence[float], frame_id: str = WORLD) -> Vector3Stamped:
    msg = Vector3Stamped()
    msg.header.stamp = stamp if isinstance(stamp, Time) else ns_to_stamp(stamp)
    msg.header.frame_id = frame_id
    msg.vector = Vector3(x=float(xy[0]), y=float(xy[1]), z=0.0)
    return msg


# --- markers ----------------------------------------------------------------------------------------------------

def _color(r, g, b, a=1.0) -> ColorRGBA:
    return ColorRGBA(r=r, g=g, b=b, a=a)


def _lying_cylinder(phi: float) -> Quaternion:
    """Orientation that lays a marker cylinder (axis z) along the in-plane direction phi: yaw(phi) * pitch(pi/2)."""
    c, s = math.cos(0.5 * phi), math.sin(0.5 * phi)
    h = math.sqrt(0.5)
    # (w, x, y, z) product of (c, 0, 0, s) and (h, 0, h, 0)
    return Quaternion(w=c * h, x=-s * h, y=c * h, z=s * h)


def markers_msg(t: float, q: Sequence[float], frames: dict, hull: Sequence[float],
                link_radii: Sequence[float], frame_id: str = WORLD) -> MarkerArray:
    """Hull box at base_link, one cylinder per link between the frame origins, a sphere at the end effector.

    frames: AUVMSModel.frame_positions(q) ('base_link', 'link1', 'link2', 'end_effector' -> world xy);
    hull: (length, width, height).
    """
    stamp = to_stamp(t)
    out = MarkerArray()

    def marker(mid, kind, xy, orientation, scale, color):
        m = Marker()
        m.header.stamp = stamp
        m.header.frame_id = frame_id
        m.ns = 'auvms'
        m.id = mid
        m.type = kind
        m.action = Marker.ADD
        m.pose.position = Point(x=float(xy[0]), y=float(xy[1]), z=0.0)
        m.pose.orientation = orientation
        m.scale = Vector3(x=float(scale[0]), y=float(scale[1]), z=float(scale[2]))
        m.color = color
        out.markers.append(m)

    marker(0, Marker.CUBE, frames['base_link'], yaw_quaternion(float(q[2])), hull, _color(0.95, 0.75, 0.1))
    ends = [frames['link1'], frames['link2'], frames['end_effector']]
    for i in range(2):
        a, b = np.asarray(ends[i], float), np.asarray(ends[i + 1], float)
        d = b - a
        length = float(math.hypot(d[0], d[1]))
        r = float(link_radii[i])
        marker(1 + i, Marker.CYLINDER, 0.5 * (a + b), _lying_cylinder(math.atan2(d[1], d[0])),
               (2 * r, 2 * r, length), _color(0.3, 0.5, 0.9))
    marker(3, Marker.SPHERE, frames['end_effector'], Quaternion(w=1.0), (0.05, 0.05, 0.05), _color(0.9, 0.2, 0.2))
    return out


# --- diagnostics ------------------------------------------------------------------------------------------------

def diagnostics_msg(t: float, name: str, counters: dict, message: str = 'ok', level: int | None = None,
                    hardware_id: str = 'auvms') -> DiagnosticArray:
    """One DiagnosticStatus of ``counters`` (key -> value). Level WARN when a count of refused input is > 0."""
    if level is None:
        level = DiagnosticStatus.OK
    msg = DiagnosticArray()
    msg.header.stamp = to_stamp(t)
    st = DiagnosticStatus(level=bytes([level]) if isinstance(level, int) else level, name=name,
                          message=message, hardware_id=hardware_id)
    st.values = [KeyValue(key=str(k), value=str(v)) for k, v in counters.items()]
    msg.status = [st]
    return msg
