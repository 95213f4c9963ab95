"""The ``state_publisher`` node: what robot_state_publisher does, for the AUVMS, from its URDF.

* ``robot_description`` (std_msgs/String; reliable, transient local, depth 1): the URDF text, for a late
  subscriber too (RViz, Foxglove).
* ``/tf_static`` (tf2_msgs/TFMessage; transient local): every fixed joint of the URDF (the end effector at the
  tip of link 2), once at start.
* ``/tf`` (tf2_msgs/TFMessage): on every ``odom`` message (nav_msgs/Odometry) world_frame -> base_frame from its
  pose; on every ``joint_states`` message (sensor_msgs/JointState: names in any order, joints not in the URDF
  ignored) each moving joint it names, parent link -> child link (base_link -> link1, link1 -> link2). Each
  transform is stamped with the stamp of the message it comes from. Forward kinematics from the URDF's joint
  origins and axes (revolute, continuous, prismatic), in plain numpy.

The URDF: parameter ``robot_description`` (its text) or ``robot_description_file`` (default: the shipped
config/auvms_planar.urdf next to the installed config), not both. Its root link must be ``base_frame``: the
vehicle, whose planar motion (the floating base) comes from odom. The frame ids inside the odom message are not
read: world_frame and base_frame say which frames it links. A message with a non-finite value, or a JointState
whose positions do not match its names, is ignored (a throttled warning; counted in the log at exit).
"""
from __future__ import annotations

import math
import os
import sys
import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np

from auvms_sim.ros.nodeutil import EXIT_BAD_PARAMS, TypedParameters, defaults_of, field_docs, run_node, usage_text, wants_help
from auvms_sim.common.params import ParamError, _f, _i, _s, config_dir, from_dict
from auvms_sim.common.stamps import NS

NODE_NAME = 'state_publisher'
URDF_NAME = 'auvms_planar.urdf'
MOVING = ('revolute', 'continuous', 'prismatic')
JOINT_TYPES = MOVING + ('fixed',)
SUMMARY = ('Publishes the URDF on robot_description, its fixed joints on /tf_static and, from odom and '
           'joint_states, the moving transforms on /tf (world -> base_link -> link1 -> link2).')
TOPICS = (
    'robot_description  (pub) std_msgs/String: the URDF; reliable, transient local, depth 1',
    '/tf_static         (pub) tf2_msgs/TFMessage: fixed joints; reliable, transient local, depth 1',
    '/tf                (pub) tf2_msgs/TFMessage: world_frame -> base_frame, and the moving joints; depth qos_depth',
    'odom               (sub) nav_msgs/Odometry: the vehicle pose in world_frame',
    'joint_states       (sub) sensor_msgs/JointState: joint positions (any order; others ignored)',
)


def default_urdf_path() -> str:
    """The shipped URDF: next to the shipped YAML (source tree, colcon install or the venv's share/)."""
    return os.path.join(config_dir(), URDF_NAME)


@dataclass
class StatePublisherParams:
    robot_description: str = _s('', doc='URDF text, instead of robot_description_file (not both)')
    robot_description_file: str = _s(default_urdf_path(), doc='URDF file (default: the shipped planar AUVMS)')
    world_frame: str = _s('world', doc='the fixed frame of odom (parent of base_frame on /tf)')
    base_frame: str = _s('base_link', doc='the vehicle frame: the root link of the URDF')
    # 500 as the simulator's: at lockstep speed (thousands of states per wall second) a recorder starved of CPU
    # for a moment must not lose /tf, and this node must not lose states (a reader's queue overflows silently).
    qos_depth: int = _i(500, 'pos', 'keep-last depth of the odom and joint_states subscriptions and of /tf')
    # As robot_state_publisher's publish_frequency (20 Hz): a viewer needs no more, and a lockstep run sends
    # thousands of states per wall second (each /tf message costs every reader, the recorder first).
    publish_period: float = _f(0.05, 'nonneg', 's of the states\' stamps between /tf messages of each input '
                                               '(odom; joint_states); 0 = one per message')


# --- URDF and kinematics (no rclpy) -----------------------------------------------------------------------------

@dataclass(frozen=True)
class Joint:
    name: str
    type: str
    parent: str
    child: str
    xyz: tuple           # origin translation in the parent link
    rot: tuple           # origin rotation, quaternion (x, y, z, w)
    axis: tuple          # unit axis in the joint frame

    def transform(self, q: float = 0.0):
        """(translation, quaternion x y z w) of the child link in the parent link at joint position ``q``."""
        t = np.array(self.xyz, float)
        r = np.array(self.rot, float)
        if self.type in ('revolute', 'continuous'):
            h = 0.5 * q
            r = quat_mul(r, np.array([*(math.sin(h) * np.array(self.axis)), math.cos(h)]))
        elif self.type == 'prismatic':
            t = t + quat_rotate(r, q * np.array(self.axis))
        return t, r


@dataclass(frozen=True)
class Robot:
    name: str
    root: str
    links: tuple
    joints: tuple        # parent before child (a tree walked from the root)

    @property
    def fixed(self):
        return [j for j in self.joints if j.type == 'fixed']

    @property
    def moving(self):
        return [j for j in self.joints if j.type in MOVING]


def quat_mul(a, b) -> np.ndarray:
    """Hamilton product of quaternions (x, y, z, w)."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return np.array([aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw,
                     aw * bw - ax * bx - ay * by - az * bz])


def quat_rotate(r, v) -> np.ndarray:
    """v rotated by the unit quaternion r (x, y, z, w)."""
    u, w = np.asarray(r[:3], float), float(r[3])
    v = np.asarray(v, float)
    return v + 2.0 * np.cross(u, np.cross(u, v) + w * v)


def rpy_to_quat(roll, pitch, yaw) -> np.ndarray:
    """URDF rpy (fixed axes: roll about x, then pitch about y, then yaw about z) as a quaternion (x, y, z, w)."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return np.array([sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
                     cr * cp * sy - sr * sp * cy, cr * cp * cy + sr * sp * sy])


def _numbers(key, text, n, what):
    parts = (text or '').split()
    try:
        values = [float(p) for p in parts]
    except ValueError:
        values = []
    if len(values) != n or not all(math.isfinite(v) for v in values):
        raise ParamError(key, f'{what}: expected {n} finite numbers, got {text!r}')
    return values


def parse_urdf(text: str, key: str = 'robot_description') -> Robot:
    """The links and joints of a URDF; ParamError(key, reason) if it is not one this node can publish."""
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise ParamError(key, f'not a URDF: XML error: {exc}') from None
    if root.tag != 'robot':
        raise ParamError(key, f'not a URDF: the root element is <{root.tag}>, not <robot>')
    links = []
    for el in root.findall('link'):
        name = el.get('name')
        if not name:
            raise ParamError(key, 'a <link> has no name')
        if name in links:
            raise ParamError(key, f'link {name!r} is defined twice')
        links.append(name)
    if not links:
        raise ParamError(key, 'the URDF has no <link>')
    joints, parent_of = {}, {}
    for el in root.findall('joint'):
        name, jtype = el.get('name'), el.get('type')
        if not name:
            raise ParamError(key, 'a <joint> has no name')
        if name in joints:
            raise ParamError(key, f'joint {name!r} is defined twice')
        if jtype not in JOINT_TYPES:
            raise ParamError(key, f'joint {name!r}: type {jtype!r} is not supported (supported: '
                                  f'{", ".join(JOINT_TYPES)}; the vehicle\'s planar motion comes from odom)')
        ends = {}
        for end in ('parent', 'child'):
            e = el.find(end)
            link = e.get('link') if e is not None else None
            if link not in links:
                raise ParamError(key, f'joint {name!r}: {end} link {link!r} is not a <link> of the URDF')
            ends[end] = link
        if ends['child'] in parent_of:
            raise ParamError(key, f'link {ends["child"]!r} is the child of two joints '
                                  f'({parent_of[ends["child"]][0]!r} and {name!r})')
        origin = el.find('origin')
        xyz = _numbers(key, origin.get('xyz', '0 0 0') if origin is not None else '0 0 0', 3,
                       f'joint {name!r} origin xyz')
        rpy = _numbers(key, origin.get('rpy', '0 0 0') if origin is not None else '0 0 0', 3,
                       f'joint {name!r} origin rpy')
        axis_el = el.find('axis')
        axis = np.array(_numbers(key, axis_el.get('xyz', '1 0 0') if axis_el is not None else '1 0 0', 3,
                                 f'joint {name!r} axis'))
        if jtype in MOVING:
            norm = float(np.linalg.norm(axis))
            if norm < 1e-12:
                raise ParamError(key, f'joint {name!r}: the axis is zero')
            axis = axis / norm
        joints[name] = Joint(name, jtype, ends['parent'], ends['child'], tuple(xyz),
                             tuple(rpy_to_quat(*rpy)), tuple(axis))
        parent_of[ends['child']] = (name, ends['parent'])
    roots = [link for link in links if link not in parent_of]
    if len(roots) != 1:
        raise ParamError(key, f'the links form no single tree: roots {roots or "none (a cycle)"}')
    ordered, frontier = [], [roots[0]]
    while frontier:  # breadth first from the root: a parent's joint comes before its children's
        link = frontier.pop(0)
        for j in joints.values():
            if j.parent == link:
                ordered.append(j)
                frontier.append(j.child)
    if len(ordered) != len(joints):
        raise ParamError(key, 'the joints form a cycle')
    return Robot(root.get('name', ''), roots[0], tuple(links), tuple(ordered))


def read_description(cfg: StatePublisherParams, default_file: str | None = None) -> tuple[str, str]:
    """(URDF text, the parameter it came from); ParamError naming that parameter."""
    default_file = default_urdf_path() if default_file is None else default_file
    if cfg.robot_description.strip():
        if cfg.robot_description_file != default_file:
            raise ParamError('robot_description', 'give either robot_description (the URDF text) or '
                                                  'robot_description_file, not both')
        return cfg.robot_description, 'robot_description'
    path = cfg.robot_description_file
    if not path:
        raise ParamError('robot_description_file', 'empty (and robot_description is empty too)')
    try:
        with open(path, encoding='utf-8') as fh:
            return fh.read(), 'robot_description_file'
    except FileNotFoundError:
        raise ParamError('robot_description_file', f'no such file: {path}') from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ParamError('robot_description_file', f'cannot read {path}: {exc}') from None


@dataclass
class StatePublisherConfig:
    node: StatePublisherParams
    urdf: str
    robot: Robot


def build_config(data: dict) -> StatePublisherConfig:
    cfg = from_dict(StatePublisherParams, data)
    for key in ('world_frame', 'base_frame'):
        if not getattr(cfg, key).strip():
            raise ParamError(key, 'empty frame name')
    if cfg.world_frame == cfg.base_frame:
        raise ParamError('world_frame', f'the same frame as base_frame ({cfg.base_frame!r})')
    text, key = read_description(cfg)
    robot = parse_urdf(text, key)
    if robot.root != cfg.base_frame:
        raise ParamError('base_frame', f'{cfg.base_frame!r} is not the root link of the URDF ({robot.root!r}, '
                                       f'from {key})')
    if cfg.world_frame in robot.links:
        raise ParamError('world_frame', f'{cfg.world_frame!r} is a link of the URDF: the world is not part of it')
    return StatePublisherConfig(cfg, text, robot)


def _frozen(name: str) -> str | None:
    return 'cannot change at runtime: the URDF and the topics are set up at start (restart the state_publisher)'


# --- the node ----------------------------------------------------------------------------------------------------

def _make_node():
    import time

    from geometry_msgs.msg import TransformStamped
    from nav_msgs.msg import Odometry
    from rclpy.node import Node
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState
    from std_msgs.msg import String
    from tf2_msgs.msg import TFMessage  # main() checked that it imports

    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)

    def transform(stamp, parent, child, t, r):
        msg = TransformStamped()
        msg.header.stamp = stamp
        msg.header.frame_id = parent
        msg.child_frame_id = child
        tr, ro = msg.transform.translation, msg.transform.rotation
        tr.x, tr.y, tr.z = float(t[0]), float(t[1]), float(t[2])
        ro.x, ro.y, ro.z, ro.w = float(r[0]), float(r[1]), float(r[2]), float(r[3])
        return msg

    class StatePublisherNode(Node):
        def __init__(self):
            super().__init__(NODE_NAME)
            self.finished = False
            self.exit_code = 0
            self.params = TypedParameters(self, defaults_of(StatePublisherParams()),
                                          field_docs(StatePublisherParams), build_config, _frozen)
            cfg = self.params.current()  # ParamError: exit 2 with the key and the reason
            self.params.watch()
            self.cfg, self.robot = cfg.node, cfg.robot
            self.moving = {j.name: j for j in self.robot.moving}
            self.counts = {'odom': 0, 'joint_states': 0, 'tf': 0, 'refused': 0}
            self._warned_at = {}
            self._odom_frame_warned = False
            self._due = {'odom': None, 'joint_states': None}  # ns: next stamp to publish (publish_period)

            self.pub_description = self.create_publisher(String, 'robot_description', latched)
            self.pub_static = self.create_publisher(TFMessage, '/tf_static', latched)
            self.pub_tf = self.create_publisher(TFMessage, '/tf', QoSProfile(
                depth=self.cfg.qos_depth, reliability=ReliabilityPolicy.RELIABLE,
                durability=DurabilityPolicy.VOLATILE))
            qos = QoSProfile(depth=self.cfg.qos_depth, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.VOLATILE)
            self.create_subscription(Odometry, 'odom', self._on_odom, qos)
            self.create_subscription(JointState, 'joint_states', self._on_joint_states, qos)

            self.pub_description.publish(String(data=cfg.urdf))
            now = self.get_clock().now().to_msg()
            self.pub_static.publish(TFMessage(transforms=[
                transform(now, j.parent, j.child, *j.transform()) for j in self.robot.fixed]))
            self.get_logger().info(
                f'URDF {self.robot.name!r}: {len(self.robot.links)} links, moving joints '
                f'{", ".join(self.moving) or "none"}, {len(self.robot.fixed)} fixed on /tf_static; '
                f'{self.cfg.world_frame} -> {self.cfg.base_frame} from odom')

        def _warn(self, key, text, every=2.0):
            self.counts['refused'] += 1
            now = time.monotonic()
            if now - self._warned_at.get(key, -math.inf) >= every:
                self._warned_at[key] = now
                self.get_logger().warning(f'{text} [{self.counts["refused"]} ignored so far]')

        def _on_odom(self, msg):
            p, o = msg.pose.pose.position, msg.pose.pose.orientation
            t = (p.x, p.y, p.z)
            r = np.array([o.x, o.y, o.z, o.w], float)
            norm = float(np.linalg.norm(r)) if np.all(np.isfinite(r)) else math.nan
            if not (all(math.isfinite(v) for v in t) and norm > 1e-9):
                self._warn('odom', 'odom ignored: pose not finite or orientation not a rotation')
                return
            if msg.header.frame_id and msg.header.frame_id != self.cfg.world_frame and not self._odom_frame_warned:
                self._odom_frame_warned = True
                self.get_logger().warning(f'odom is in frame {msg.header.frame_id!r}: published as '
                                          f'{self.cfg.world_frame} -> {self.cfg.base_frame} (world_frame)')
            self.counts['odom'] += 1
            if not self._is_due('odom', msg.header.stamp):
                return
            self.pub_tf.publish(TFMessage(transforms=[
                transform(msg.header.stamp, self.cfg.world_frame, self.cfg.base_frame, t, r / norm)]))
            self.counts['tf'] += 1

        def _on_joint_states(self, msg):
            names, pos = list(msg.name), list(msg.position)
            if len(pos) != len(names):
                self._warn('joint_states', f'joint_states ignored: {len(names)} names, {len(pos)} positions')
                return
            values = {n: float(v) for n, v in zip(names, pos) if n in self.moving}
            if not all(math.isfinite(v) for v in values.values()):
                self._warn('joint_states', 'joint_states ignored: a position is not finite')
                return
            self.counts['joint_states'] += 1
            if not values:
                return
            stamp = msg.header.stamp
            if not self._is_due('joint_states', stamp):
                return
            self.pub_tf.publish(TFMessage(transforms=[
                transform(stamp, j.parent, j.child, *j.transform(values[j.name]))
                for j in self.robot.moving if j.name in values]))
            self.counts['tf'] += 1

        def _is_due(self, key, stamp):
            """Whether a state stamped ``stamp`` is published: every publish_period of stamps (a stamp before the
            last one published, a restarted source, starts over)."""
            ns = int(stamp.sec) * NS + int(stamp.nanosec)
            due = self._due[key]
            period = int(round(self.cfg.publish_period * 1e9))
            if due is not None and due - period <= ns < due:
                return False
            self._due[key] = ns + period
            return True

        def on_shutdown(self):
            c = self.counts
            self.get_logger().info(f'{c["odom"]} odom and {c["joint_states"]} joint_states messages, {c["tf"]} '
                                   f'/tf messages, {c["refused"]} messages ignored')

    return StatePublisherNode()


def usage() -> str:
    return usage_text(NODE_NAME, SUMMARY + '\n\n' + __doc__.strip().split('\n\n')[-1],
                      defaults_of(StatePublisherParams()), field_docs(StatePublisherParams), TOPICS)


def tf2_msgs_problem() -> str | None:
    """Why tf2_msgs cannot be used here (it has no PyPI wheel), or None."""
    try:
        import tf2_msgs.msg  # noqa: F401
    except ImportError as exc:
        return (f'tf2_msgs is not importable ({exc}): `make venv` builds it into the venv '
                '(tools/build_interfaces.sh); in a ROS 2 install, install ros-jazzy-tf2-msgs')
    return None


def main(argv=None) -> int:
    argv = list(sys.argv if argv is None else argv)
    if not wants_help(argv):
        problem = tf2_msgs_problem()
        if problem:
            print(f'{NODE_NAME}: cannot start: {problem}', file=sys.stderr)
            return EXIT_BAD_PARAMS
    return run_node(_make_node, argv, usage=usage(), prog=NODE_NAME)


if __name__ == '__main__':
    sys.exit(main())
