"""What the simulator node publishes of a plant, for either plant: the planar robot of the paper
(``auvms_sim.plant.plant.Plant``) or a URDF robot (``auvms_sim.plant.robot_plant.RobotPlant``). Each view
advances its plant and writes the state topics as CDR bytes (``auvms_sim.wire.cdr``), so the node does not
depend on the robot's coordinates. No rclpy.
"""
from __future__ import annotations

import numpy as np

from auvms_sim.wire import cdr
from auvms_sim.wire import conversions as cv


class _View:
    """What both views share: the plant, its time, step and refusals, and the writers of the state topics."""

    def __init__(self, plant, iface: cv.Interface):
        self.plant = plant
        self.odom = cdr.OdometryWriter(iface.world_frame, iface.base_frame)
        self.arm = cdr.JointStateWriter(iface.joint_names)
        self.pose = cdr.PoseWriter(iface.world_frame)
        self.thrust = cdr.JointStateWriter(iface.thruster_names, positions=False, velocities=False)

    @property
    def t(self) -> float:
        return self.plant.t

    @property
    def dt(self) -> float:
        return self.plant.dt

    @property
    def rejected_commands(self) -> int:
        return self.plant.rejected_commands


class PlanarView(_View):
    """The paper's planar robot: pose (x, y, psi), twist (u, v, r), two joints, four thrusters."""

    markers = True

    def __init__(self, plant, iface: cv.Interface):
        super().__init__(plant, iface)
        p = plant.params
        self.pose_var = [s * s for s in p.sensors.pose_noise]
        self.twist_var = [s * s for s in p.sensors.velocity_noise]
        self.B = plant.B
        self.limits = {'thrusters': (-p.thrusters.max_force, p.thrusters.max_force),
                       'joint_torques': (-p.motors.max_torque, p.motors.max_torque)}
        v = p.model.vehicle
        self.hull = (v.length, v.width, v.height)
        self.link_radii = list(p.model.arm.link_radii)
        self.markers_writer = cdr.MarkersWriter(iface.world_frame)

    def reset(self):
        self.measurement = self.plant.reset()

    def advance(self, thrusters, joint_torques, n):
        self.measurement, _ = self.plant.advance(thrusters, joint_torques, n)

    def measured(self, ns):
        """(odom bytes, joint_states bytes) of the measurement."""
        m, s = self.measurement, self.plant.state
        return (self.odom.encode(ns, m.q, m.nu, self.pose_var, self.twist_var),
                self.arm.encode(ns, m.q[3:5], m.qd[3:5], s.joint_torque))

    def truth_odom(self, ns):
        s = self.plant.state
        return self.odom.encode(ns, s.q, self.plant.model.body_velocity(s.q, s.qd))

    def truth_arm(self, ns):
        s = self.plant.state
        return self.arm.encode(ns, s.q[3:5], s.qd[3:5], s.joint_torque)

    def truth_thrust(self, ns):
        """The applied (lagged) thrust."""
        return self.thrust.encode(ns, self.plant.state.thrust)

    def end_effector(self, ns, measured: bool):
        """PoseStamped bytes: position mu, heading of link 2 (psi + theta1 + theta2)."""
        q = self.measurement.q if measured else self.plant.state.q
        return self.pose.encode(ns, self.plant.model.end_effector(q), float(q[2] + q[3] + q[4]))

    def markers_msg(self, ns):
        """MarkerArray bytes (conversions.markers_msg of the true state, in world_frame)."""
        q = self.plant.state.q
        return self.markers_writer.encode(ns, cv.marker_poses(q, self.plant.model.frame_positions(q), self.hull,
                                                              self.link_radii))


class RobotView(_View):
    """A URDF robot: full 6-DOF odometry (position, unit quaternion, body twist), its joints and thrusters."""

    markers = False  # (viewers draw it from robot_description and /tf: the state publisher)

    def __init__(self, plant, iface: cv.Interface):
        super().__init__(plant, iface)
        s = plant.desc.sensors
        self.pose_var = np.concatenate([np.square(s.position_noise), np.square(s.attitude_noise)])
        self.twist_var = np.square(s.velocity_noise)
        m = plant.model
        self.B = m.B
        self.limits = {'thrusters': (m.thrust_min, m.thrust_max), 'joint_torques': (-m.torque_max, m.torque_max)}
        self._q0, self._v0 = plant.q.copy(), plant.v.copy()  # the scenario's start (reset goes back to it)

    def reset(self):
        self.measurement = self.plant.reset(self._q0, self._v0)

    def advance(self, thrusters, joint_torques, n):
        self.measurement = self.plant.advance(thrusters, joint_torques, n)

    def _odom(self, ns, q, v, var=True):
        p, quat = self.plant.vehicle_pose(q)
        tw = self.plant.body_twist(q, v)
        if var:
            return self.odom.encode_pose(ns, p, quat, tw, self.pose_var, self.twist_var)
        return self.odom.encode_pose(ns, p, quat, tw)

    def measured(self, ns):
        q, v = self.measurement
        jp, jv = self.plant.arm(q, v)
        return self._odom(ns, q, v), self.arm.encode(ns, jp, jv, self.plant.joint_torque)

    def truth_odom(self, ns):
        return self._odom(ns, self.plant.q, self.plant.v, var=False)

    def truth_arm(self, ns):
        pl = self.plant
        jp, jv = pl.arm(pl.q, pl.v)
        return self.arm.encode(ns, jp, jv, pl.joint_torque)

    def truth_thrust(self, ns):
        return self.thrust.encode(ns, self.plant.thrust)

    def end_effector(self, ns, measured: bool):
        q = self.measurement[0] if measured else self.plant.q
        return self.pose.encode_pose(ns, *self.plant.end_effector_pose(q))

    def markers_msg(self, ns):
        return None


def clamp(values, lo, hi) -> tuple[np.ndarray, int]:
    """(values clipped to [lo, hi], how many were beyond): a command past an actuator's limit is clamped, counted.
    ``values`` finite (the command readers refuse others); lo, hi scalars or arrays of its shape. (Two ufuncs and
    a comparison: ~1.5 µs, np.clip with broadcast limits ~8, twice per control period.)"""
    values = np.asarray(values, float)
    out = np.minimum(np.maximum(values, lo), hi)
    return out, int(np.count_nonzero(out != values))
