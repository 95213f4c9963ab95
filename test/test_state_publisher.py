"""config/auvms_planar.urdf against the model, and the state_publisher node (auvms_sim/ros/state_publisher_node.py).

Without ROS: the URDF built by Pinocchio (planar base) has the masses, inertias, mass matrix and end-effector
position of auvms_sim.model.planar.AUVMSModel for the numbers of config/auvms.yaml; the node's numpy kinematics from the
URDF agree too; bad URDFs are refused naming the parameter.

As a process (ros): robot_description for a late subscriber (transient local), the end effector's fixed joint on
/tf_static, and /tf from odom + joint_states composing world -> ... -> end_effector to the model's end effector
for the same q (1e-9 m). Needs tf2_msgs, which has no wheel: `make venv` builds it (tools/build_interfaces.sh);
without it the process tests skip and say so.
"""
import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from auvms_control.tools.rosenv import entry_point_argv, wait_for
from auvms_sim.model.planar import AUVMSModel
from auvms_sim.common.params import ParamError, plant_params
from auvms_sim.ros.state_publisher_node import (StatePublisherParams, build_config, default_urdf_path, parse_urdf,
                                            read_description)

REPO = Path(__file__).resolve().parent.parent
URDF = REPO / 'config' / 'auvms_planar.urdf'
ENTRY = 'auvms_sim.ros.state_publisher_node:main'
NS = '/auvms'
SEC = 1_000_000_000
# A few configurations q = [x, y, psi, theta1, theta2]: the start posture, yaw and joints of both signs, large.
QS = [[0.0, 0.0, 0.0, 0.6, -1.2], [1.5, -2.0, 0.7, -0.4, 2.1], [-3.2, 4.1, -2.9, 3.0, -2.8],
      [0.25, 0.5, 1.5707963267948966, 0.0, 0.0]]


def _tf2_msgs_missing():
    try:
        import tf2_msgs.msg  # noqa: F401
    except ImportError as exc:
        return (f'tf2_msgs is not importable ({exc}): it has no PyPI wheel; `make venv` builds it into the venv '
                '(tools/build_interfaces.sh)')
    return None


needs_tf2_msgs = pytest.mark.skipif(_tf2_msgs_missing() is not None, reason=str(_tf2_msgs_missing()))


@pytest.fixture(scope='module')
def params():
    return plant_params()  # config/auvms.yaml


@pytest.fixture(scope='module')
def model(params):
    return AUVMSModel(params.model)


def _urdf_q(q):
    """The model's q as the URDF's with a planar base: [x, y, cos psi, sin psi, theta1, theta2]."""
    return np.array([q[0], q[1], math.cos(q[2]), math.sin(q[2]), q[3], q[4]])


# --- the URDF against the model ----------------------------------------------------------------------------------

def test_urdf_with_pinocchio_matches_the_model(model):
    import pinocchio as pin
    urdf = pin.buildModelFromUrdf(str(URDF), pin.JointModelPlanar())
    ref = model.pin_model
    assert [urdf.names[i] for i in range(1, urdf.njoints)] == ['root_joint', 'joint1', 'joint2']
    # Bodies: the vehicle on the planar joint / the model's yaw joint, then the two links.
    for u, r in ((1, ref.getJointId('yaw')), (2, ref.getJointId('joint1')), (3, ref.getJointId('joint2'))):
        iu, ir = urdf.inertias[u], ref.inertias[r]
        assert iu.mass == pytest.approx(ir.mass, abs=1e-12)
        np.testing.assert_allclose(iu.lever, ir.lever, atol=1e-12)
        np.testing.assert_allclose(iu.inertia, ir.inertia, atol=1e-12)
    assert sum(i.mass for i in urdf.inertias) == pytest.approx(sum(i.mass for i in ref.inertias), abs=1e-12)
    data = urdf.createData()
    ee = urdf.getFrameId('end_effector')
    rng = np.random.default_rng(13)
    for q in [*QS, *rng.uniform(-4, 4, (20, 5))]:
        pin.framesForwardKinematics(urdf, data, _urdf_q(q))
        p = data.oMf[ee].translation
        np.testing.assert_allclose(p[:2], model.end_effector(np.asarray(q)), atol=1e-12)
        assert abs(p[2]) < 1e-12
        # The planar joint's velocity is in the body frame: q_dot (world rates) = T(psi) v, so
        # M_urdf = T^T M_model T.
        T = np.eye(5)
        c, s = math.cos(q[2]), math.sin(q[2])
        T[:2, :2] = [[c, -s], [s, c]]
        M_urdf = pin.crba(urdf, data, _urdf_q(q))
        M_urdf = np.triu(M_urdf) + np.triu(M_urdf, 1).T
        np.testing.assert_allclose(M_urdf, T.T @ model.rigid_mass_matrix(np.asarray(q)) @ T, atol=1e-10)


def test_urdf_geometry_is_the_config(params):
    """Visuals, joint origins and axes, effort limits: the numbers of config/auvms.yaml."""
    v, a = params.model.vehicle, params.model.arm
    root = ET.parse(URDF).getroot()
    assert root.find('link[@name="world"]') is None, 'the world is not part of the robot'
    links = {el.get('name'): el for el in root.findall('link')}
    assert set(links) == {'base_link', 'link1', 'link2', 'end_effector'}
    box = [float(x) for x in links['base_link'].find('visual/geometry/box').get('size').split()]
    assert box == pytest.approx([v.length, v.width, v.height])
    for i, name in enumerate(('link1', 'link2')):
        cyl = links[name].find('visual/geometry/cylinder')
        assert float(cyl.get('length')) == pytest.approx(a.link_lengths[i])
        assert float(cyl.get('radius')) == pytest.approx(a.link_radii[i])
        assert float(links[name].find('inertial/mass').get('value')) == pytest.approx(a.link_masses[i])
    assert float(links['base_link'].find('inertial/mass').get('value')) == pytest.approx(v.mass)
    joints = {el.get('name'): el for el in root.findall('joint')}
    origin = lambda j: [float(x) for x in joints[j].find('origin').get('xyz').split()]  # noqa: E731
    assert origin('joint1') == pytest.approx([a.base[0], a.base[1], 0.0])
    assert origin('joint2') == pytest.approx([a.link_lengths[0], 0.0, 0.0])
    assert origin('end_effector_joint') == pytest.approx([a.link_lengths[1], 0.0, 0.0])
    for j in ('joint1', 'joint2'):
        assert joints[j].get('type') == 'revolute'
        assert joints[j].find('axis').get('xyz').split() == ['0', '0', '1']
        assert float(joints[j].find('limit').get('effort')) == pytest.approx(params.motors.max_torque)
    assert joints['end_effector_joint'].get('type') == 'fixed'


# --- the node's kinematics and checks, without ROS ---------------------------------------------------------------

def _matrix(t, r):
    """4x4 homogeneous transform of translation t and quaternion r = (x, y, z, w) (written here, not the node's)."""
    x, y, z, w = r
    R = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                  [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                  [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
    H = np.eye(4)
    H[:3, :3], H[:3, 3] = R, t
    return H


def _yaw_quat(psi):
    return (0.0, 0.0, math.sin(psi / 2), math.cos(psi / 2))


def test_node_kinematics_match_the_model(model):
    robot = parse_urdf(URDF.read_text(), 'robot_description_file')
    assert robot.root == 'base_link'
    assert [j.name for j in robot.moving] == ['joint1', 'joint2']
    assert [(j.parent, j.child) for j in robot.fixed] == [('link2', 'end_effector')]
    rng = np.random.default_rng(7)
    for q in [*QS, *rng.uniform(-4, 4, (20, 5))]:
        H = _matrix((q[0], q[1], 0.0), _yaw_quat(q[2]))
        values = {'joint1': q[3], 'joint2': q[4]}
        for j in robot.joints:  # parent before child: base_link -> link1 -> link2 -> end_effector
            H = H @ _matrix(*j.transform(values.get(j.name, 0.0)))
        np.testing.assert_allclose(H[:2, 3], model.end_effector(np.asarray(q)), atol=1e-12)


@pytest.mark.parametrize('text, reason', [
    ('<robot', 'XML error'),
    ('<model/>', 'not <robot>'),
    ('<robot name="r"/>', 'no <link>'),
    ('<robot><link name="a"/><joint name="j" type="revolute"><parent link="a"/><child link="b"/></joint></robot>',
     "child link 'b'"),
    ('<robot><link name="a"/><link name="b"/><joint name="j" type="floating"><parent link="a"/>'
     '<child link="b"/></joint></robot>', "type 'floating' is not supported"),
    ('<robot><link name="a"/><link name="b"/></robot>', 'no single tree'),
    ('<robot><link name="a"/><link name="b"/><joint name="j" type="revolute"><parent link="a"/><child link="b"/>'
     '<origin xyz="0 nan 0"/></joint></robot>', 'origin xyz: expected 3 finite numbers'),
    ('<robot><link name="a"/><link name="b"/><joint name="j" type="revolute"><parent link="a"/><child link="b"/>'
     '<axis xyz="0 0 0"/></joint></robot>', 'the axis is zero'),
])
def test_bad_urdf_refused_naming_the_parameter(text, reason):
    with pytest.raises(ParamError) as exc:
        build_config({'robot_description': text})
    assert exc.value.key == 'robot_description'
    assert reason in exc.value.reason


def test_description_sources():
    default = default_urdf_path()
    assert Path(default) == URDF
    assert read_description(StatePublisherParams()) == (URDF.read_text(), 'robot_description_file')
    with pytest.raises(ParamError, match='robot_description_file: no such file: /nonexistent.urdf'):
        build_config({'robot_description_file': '/nonexistent.urdf'})
    with pytest.raises(ParamError, match='robot_description: give either'):
        build_config({'robot_description': URDF.read_text(), 'robot_description_file': '/other.urdf'})
    with pytest.raises(ParamError, match="base_frame: 'hull' is not the root link"):
        build_config({'base_frame': 'hull'})
    with pytest.raises(ParamError, match="world_frame: 'link1' is a link of the URDF"):
        build_config({'world_frame': 'link1'})
    cfg = build_config({'robot_description': URDF.read_text()})
    assert cfg.urdf == URDF.read_text() and cfg.robot.root == 'base_link'


def test_help_without_ros(spawn):
    proc = spawn(entry_point_argv(ENTRY, '--help', prog='state_publisher'), name='help')
    assert proc.wait(timeout=60) == 0
    out = proc.output()[0]
    assert out.startswith('usage: state_publisher') and 'robot_description_file' in out and '/tf_static' in out


# --- tf2_msgs in the venv ----------------------------------------------------------------------------------------

# The type hash of tf2_msgs/msg/TFMessage in ROS 2 Jazzy: the same on the wire as the real package's.
TFMESSAGE_HASH = 'RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087'


@needs_tf2_msgs
def test_tf2_msgs_installed_in_the_prefix():
    """The ament index entries, the type support and the type hash of the tf2_msgs that tools/build_interfaces.sh
    built (skipped for a tf2_msgs from a ROS 2 install)."""
    import json
    import sys

    import tf2_msgs
    from tf2_msgs.msg import TFMessage
    prefix = Path(sys.prefix)
    if not Path(tf2_msgs.__file__).is_relative_to(prefix / 'lib'):
        pytest.skip(f'tf2_msgs comes from {tf2_msgs.__file__}, not from this venv\'s build')
    index = prefix / 'share' / 'ament_index' / 'resource_index'
    assert (index / 'packages' / 'tf2_msgs').is_file()
    assert set((index / 'rosidl_interfaces' / 'tf2_msgs').read_text().split()) == {'msg/TFMessage.idl',
                                                                                   'msg/TFMessage.msg'}
    assert (prefix / 'share' / 'tf2_msgs' / 'msg' / 'TFMessage.msg').read_text().split() == \
        ['geometry_msgs/TransformStamped[]', 'transforms']
    hashes = json.loads((prefix / 'share' / 'tf2_msgs' / 'msg' / 'TFMessage.json').read_text())['type_hashes']
    assert hashes[0] == {'type_name': 'tf2_msgs/msg/TFMessage', 'hash_string': TFMESSAGE_HASH}
    TFMessage.__class__.__import_type_support__()
    assert TFMessage._TYPE_SUPPORT is not None
    from geometry_msgs.msg import TransformStamped
    from rclpy.serialization import deserialize_message, serialize_message
    msg = TFMessage(transforms=[TransformStamped(child_frame_id='a'), TransformStamped(child_frame_id='b')])
    back = deserialize_message(serialize_message(msg), TFMessage)
    assert [t.child_frame_id for t in back.transforms] == ['a', 'b']


# --- the node as a process ---------------------------------------------------------------------------------------

@pytest.mark.ros
@needs_tf2_msgs
def test_bad_file_ends_the_node_naming_the_parameter(spawn):
    proc = spawn(entry_point_argv(ENTRY, '--ros-args', '-p', 'robot_description_file:=/nonexistent.urdf',
                                  prog='state_publisher'), name='state_publisher')
    assert proc.wait(timeout=60) == 2
    assert 'state_publisher: bad parameter robot_description_file: no such file: /nonexistent.urdf' in \
        proc.output()[1]


def _stamp(msg_header):
    return int(msg_header.stamp.sec) * SEC + int(msg_header.stamp.nanosec)


@pytest.mark.ros
@needs_tf2_msgs
def test_state_publisher_process(spawn, model):
    from _robustness import Probe, joint_state, time_msg
    from nav_msgs.msg import Odometry
    from sensor_msgs.msg import JointState
    from std_msgs.msg import String
    from tf2_msgs.msg import TFMessage

    # In the launcher's namespace, with the inputs remapped (here to the simulator's ground truth).
    proc = spawn(entry_point_argv(ENTRY, '--ros-args', '-r', f'__ns:={NS}', '-r', 'odom:=ground_truth/odom',
                                  '-r', 'joint_states:=ground_truth/joint_states', prog='state_publisher'),
                 name='state_publisher')
    probe = Probe('state_probe', NS)
    try:
        static = probe.record(TFMessage, '/tf_static', depth=10, latched=True)
        tf = probe.record(TFMessage, '/tf', depth=1000)
        pub_odom = probe.publisher(Odometry, 'ground_truth/odom')
        pub_js = probe.publisher(JointState, 'ground_truth/joint_states')

        assert probe.spin_until(lambda: static, 60.0), 'no /tf_static from the state_publisher'
        (ee,) = static[-1][1].transforms
        assert (ee.header.frame_id, ee.child_frame_id) == ('link2', 'end_effector')
        tr, ro = ee.transform.translation, ee.transform.rotation
        assert [tr.x, tr.y, tr.z] == pytest.approx([0.2, 0.0, 0.0], abs=1e-12)
        assert [ro.x, ro.y, ro.z, ro.w] == pytest.approx([0.0, 0.0, 0.0, 1.0], abs=1e-12)
        probe.wait_matched([pub_odom, pub_js])

        def transforms_at(stamp):
            """{(parent, child): TransformStamped} on /tf stamped ``stamp``."""
            return {(t.header.frame_id, t.child_frame_id): t
                    for _, m in tf for t in m.transforms if _stamp(t.header) == stamp}

        def odom(stamp, q):
            m = Odometry()
            m.header.stamp, m.header.frame_id, m.child_frame_id = time_msg(stamp), 'world', 'base_link'
            m.pose.pose.position.x, m.pose.pose.position.y = float(q[0]), float(q[1])
            o = m.pose.pose.orientation
            o.x, o.y, o.z, o.w = _yaw_quat(q[2])
            return m

        chain = [('world', 'base_link'), ('base_link', 'link1'), ('link1', 'link2')]
        # A JointState the node must ignore (positions do not match the names; a NaN): published before a good
        # one on the same topic, so it would have arrived first.
        bad_stamp = 5 * SEC
        pub_js.publish(joint_state(bad_stamp, ['joint1', 'joint2'], [0.1]))
        pub_js.publish(joint_state(bad_stamp + 1, ['joint1', 'joint2'], [0.1, math.nan]))
        for k, q in enumerate(QS):
            stamp = (k + 10) * SEC + 123
            # Names in another order than the URDF's, and a joint it does not have.
            js = joint_state(stamp, ['thruster_1', 'joint2', 'joint1'], [9.0, q[4], q[3]])
            got = {}

            def arrived():
                got.update(transforms_at(stamp))
                return all(key in got for key in chain)
            # Reliable and matched: the first publication arrives; re-sent at a deadline only in case the
            # reader's side of the match came late.
            for _ in range(5):
                pub_odom.publish(odom(stamp, q))
                pub_js.publish(js)
                if probe.spin_until(arrived, 5.0):
                    break
            assert arrived(), f'q = {q}: /tf at stamp {stamp} has only {sorted(got)}'
            H = np.eye(4)
            for key in chain:
                t = got[key].transform
                H = H @ _matrix((t.translation.x, t.translation.y, t.translation.z),
                                (t.rotation.x, t.rotation.y, t.rotation.z, t.rotation.w))
            H = H @ _matrix((tr.x, tr.y, tr.z), (ro.x, ro.y, ro.z, ro.w))  # link2 -> end_effector, /tf_static
            np.testing.assert_allclose(H[:2, 3], model.end_effector(np.asarray(q, float)), atol=1e-9, rtol=0)
            assert abs(H[2, 3]) < 1e-9
        assert not transforms_at(bad_stamp) and not transforms_at(bad_stamp + 1), 'a bad JointState was used'

        # robot_description for a subscriber that comes late (transient local): the shipped URDF's text.
        description = probe.record(String, 'robot_description', depth=1, latched=True)
        assert probe.spin_until(lambda: description, 30.0), 'no robot_description for a late subscriber'
        assert description[-1][1].data == URDF.read_text()
    finally:
        probe.close()
    assert proc.stop() == 0
    assert wait_for(lambda: '2 messages ignored' in proc.output()[1], 5.0), proc.output()[1][-2000:]


def test_foxglove_layout_names_the_runs_topics():
    """docs/foxglove_layout.json (the 3-D view from robot_description + /tf, the error plots) names topics of the
    contract under the launcher's namespace, so it cannot go stale silently."""
    import json
    from pathlib import Path

    from auvms_sim.common.topics import CONTRACT, full_name
    layout = json.loads((Path(__file__).resolve().parent.parent / 'docs' / 'foxglove_layout.json').read_text())
    names = {full_name(t.name, '/auvms') for t in CONTRACT}
    cfg = layout['configById']
    assert cfg['3D!auvms']['layers']['urdf']['topic'] in names
    assert cfg['3D!auvms']['followTf'] == 'world'
    for key in ('Plot!error', 'Plot!estimate'):
        for p in cfg[key]['paths']:
            assert p['value'].split('.')[0] in names, p['value']
