"""The AUVMS model: a planar vehicle (x, y, psi) carrying a 2R arm, with its hydrodynamics.

    M(q) q_ddot + n(q, q_dot) = tau + d(q)                                    (paper eq. 1)

q = [x, y, psi, theta1, theta2]; q_dot holds the world-frame rates [x_dot, y_dot, psi_dot, theta1_dot,
theta2_dot]. The vehicle's body velocity is nu = T(psi)^T q_dot_v with T = blockdiag(R(psi), 1).

* M = M_RB(q) + M_A(q): rigid body by Pinocchio (CRBA), plus added mass of hull and links.
* n = C_RB(q, q_dot) q_dot (Pinocchio RNEA with q_ddot = 0) + added-mass Coriolis/centripetal terms
  + damping D(nu_r) nu_r + joint friction. Gravity and buoyancy act out of the plane: no restoring forces
  appear in the horizontal-plane model (G = 0), by construction rather than by a zeroed term.
* Hydrodynamics are on the velocity relative to a constant, irrotational current V_c (world frame).
  Hull (Fossen 2011, ch. 6-7): M_A nu_r_dot + C_A(nu_r) nu_r + D(nu_r) nu_r, with
  M_A = diag(m11, m22, m33) = diag(-X_udot, -Y_vdot, -N_rdot), D(nu_r) = D_l + D_q |nu_r|.
  Links (strip theory): transverse added mass m' = rho pi r^2 per unit length and transverse quadratic drag
  1/2 rho C_d (2 r) |v_perp| v_perp along each cylinder. The added-mass terms of the links follow from
  Lagrange's equations on the fluid kinetic energy T_L = 1/2 sum_i int m'_i v_perp(s)^2 ds, which is exact for
  strip theory and keeps the model energy-consistent (a test checks it against numerical differentiation).

The same class serves the simulator (true parameters) and the controller (``ModelParams.scaled(0.8)``).
"""
from __future__ import annotations

import numpy as np
import pinocchio as pin

from auvms_sim.common.params import ModelParams

NQ = 5
JOINT_NAMES = ('joint1', 'joint2')
# Gauss-Legendre nodes on [0, 1] for the drag integral along a link: positive weights keep it dissipative.
_GL_X, _GL_W = np.polynomial.legendre.leggauss(8)
_GL_S = 0.5 * (_GL_X + 1.0)
_GL_W = 0.5 * _GL_W


def rot2(psi: float) -> np.ndarray:
    c, s = np.cos(psi), np.sin(psi)
    return np.array([[c, -s], [s, c]])


def _box_inertia(m, lx, ly, lz):
    return np.diag([m * (ly**2 + lz**2), m * (lx**2 + lz**2), m * (lx**2 + ly**2)]) / 12.0


def _rod_inertia(m, length, r):
    """Solid cylinder along its x axis, about its centre of mass."""
    i_axial = 0.5 * m * r**2
    i_trans = m * (3 * r**2 + length**2) / 12.0
    return np.diag([i_axial, i_trans, i_trans])


def build_pinocchio_model(p: ModelParams) -> pin.Model:
    """Pinocchio chain PX - PY - RZ (vehicle) - RZ (joint 1) - RZ (joint 2), frame ``end_effector``."""
    v, a = p.vehicle, p.arm
    model = pin.Model()
    model.name = 'auvms'
    eye = pin.SE3.Identity()
    jx = model.addJoint(0, pin.JointModelPX(), eye, 'x')
    jy = model.addJoint(jx, pin.JointModelPY(), eye, 'y')
    jpsi = model.addJoint(jy, pin.JointModelRZ(), eye, 'yaw')
    model.appendBodyToJoint(jpsi, pin.Inertia(v.mass, np.zeros(3), _box_inertia(v.mass, v.length, v.width,
                                                                                 v.height)), eye)
    model.addFrame(pin.Frame('base_link', jpsi, eye, pin.FrameType.OP_FRAME))
    parent = jpsi
    offset = pin.SE3(np.eye(3), np.array([a.base[0], a.base[1], 0.0]))
    for i, name in enumerate(JOINT_NAMES):
        m, length, r = a.link_masses[i], a.link_lengths[i], a.link_radii[i]
        j = model.addJoint(parent, pin.JointModelRZ(), offset, name)
        model.appendBodyToJoint(j, pin.Inertia(m, np.array([length / 2, 0, 0]), _rod_inertia(m, length, r)), eye)
        model.addFrame(pin.Frame(f'link{i + 1}', j, eye, pin.FrameType.OP_FRAME))
        parent, offset = j, pin.SE3(np.eye(3), np.array([length, 0.0, 0.0]))
    model.addFrame(pin.Frame('end_effector', parent, offset, pin.FrameType.OP_FRAME))
    model.gravity = pin.Motion.Zero()  # horizontal plane: weight and buoyancy are out of plane
    return model


class AUVMSModel:
    """Dynamics and kinematics of the AUVMS for one parameter set (truth, or the controller's estimate)."""

    def __init__(self, params: ModelParams):
        self.params = params
        self.pin_model = build_pinocchio_model(params)
        self.pin_data = self.pin_model.createData()
        self.ee_frame = self.pin_model.getFrameId('end_effector')
        v, a, e = params.vehicle, params.arm, params.environment
        hydro = e.hydrodynamics
        self.use_added_mass = hydro and e.added_mass
        self.use_damping = hydro and e.damping
        self.use_friction = e.friction
        rho = e.fluid_density
        # Hull: M_A, D_l, D_q (body frame, Fossen).
        self.M_A = np.diag(v.added_mass)
        self.D_l = np.array(v.linear_damping, float)
        self.D_q = np.array(v.quadratic_damping, float)
        # Links: transverse added mass and drag per unit length.
        self.link_L = np.array(a.link_lengths, float)
        r = np.array(a.link_radii, float)
        self.link_ma = rho * np.pi * r**2                     # m' [kg/m]
        self.link_kd = 0.5 * rho * a.drag_coefficient * 2 * r  # drag per unit length / v^2 [kg/m^2]
        self.base = np.array(a.base, float)
        self.coulomb = np.array(a.coulomb_friction, float)
        self.viscous = np.array(a.viscous_friction, float)
        self.eps = a.friction_smoothing
        self.current = np.array(e.current, float)
        self.disturbance = np.array(e.disturbance, float)
        # phi_i = e_i . q: absolute angle of link i.
        self._e = np.array([[0, 0, 1, 1, 0], [0, 0, 1, 1, 1]], float)
        self._link2 = self.pin_model.getJointId(JOINT_NAMES[1])
        self._link2_nominal = pin.Inertia(self.pin_model.inertias[self._link2])
        self.payload = 0.0

    def set_payload(self, mass: float) -> None:
        """A point mass (kg) held at the end effector, carried by link 2's rigid body (0: none). Exact: the
        body's mass, first and second moments become those of link 2 + the point mass at its tip. It has no
        fluid terms (held in the hand, it displaces nothing the model knows of)."""
        mass = float(mass)
        if not (np.isfinite(mass) and mass >= 0.0):
            raise ValueError(f'payload: expected a mass >= 0 kg, got {mass!r}')
        point = pin.Inertia(mass, np.array([self.link_L[1], 0.0, 0.0]), np.zeros((3, 3)))
        self.pin_model.inertias[self._link2] = self._link2_nominal + point if mass > 0.0 else self._link2_nominal
        self.payload = mass

    # --- kinematics -----------------------------------------------------------------------------------------
    def relative_rates(self, qd: np.ndarray) -> np.ndarray:
        """q_dot_r = q_dot - [V_c, 0, 0, 0]: generalized velocity relative to the water."""
        qr = np.array(qd, float)
        qr[:2] -= self.current
        return qr

    def body_velocity(self, q, qd) -> np.ndarray:
        """nu = [u, v, r] in the body frame from world-frame rates."""
        R = rot2(q[2])
        return np.array([*(R.T @ qd[:2]), qd[2]])

    def end_effector(self, q) -> np.ndarray:
        """mu = [x_t, y_t] in the world frame (forward kinematics)."""
        pin.framesForwardKinematics(self.pin_model, self.pin_data, q)
        return self.pin_data.oMf[self.ee_frame].translation[:2].copy()

    def task_kinematics(self, q, qd):
        """(mu, J, J_dot q_dot): end-effector position, its 2x5 Jacobian and the drift acceleration."""
        m, d = self.pin_model, self.pin_data
        pin.forwardKinematics(m, d, q, qd, np.zeros(NQ))
        pin.computeJointJacobians(m, d, q)
        pin.updateFramePlacements(m, d)
        mu = d.oMf[self.ee_frame].translation[:2].copy()
        J = pin.getFrameJacobian(m, d, self.ee_frame, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)[:2].copy()
        jdqd = pin.getFrameClassicalAcceleration(m, d, self.ee_frame,
                                                 pin.ReferenceFrame.LOCAL_WORLD_ALIGNED).linear[:2].copy()
        return mu, J, jdqd

    def frame_positions(self, q) -> dict:
        """World (x, y) of base_link, the arm base, the joint-2 origin and the end effector (for plots/markers)."""
        pin.framesForwardKinematics(self.pin_model, self.pin_data, q)
        d, m = self.pin_data, self.pin_model
        return {name: d.oMf[m.getFrameId(name)].translation[:2].copy()
                for name in ('base_link', 'link1', 'link2', 'end_effector')}

    # --- rigid body -----------------------------------------------------------------------------------------
    def rigid_mass_matrix(self, q) -> np.ndarray:
        M = pin.crba(self.pin_model, self.pin_data, q)
        return np.triu(M) + np.triu(M, 1).T  # crba fills the upper triangle

    def rigid_bias(self, q, qd) -> np.ndarray:
        """C_RB(q, q_dot) q_dot (no gravity in the plane)."""
        return pin.rnea(self.pin_model, self.pin_data, q, qd, np.zeros(NQ)).copy()

    def kinetic_energy(self, q, qd) -> float:
        """Rigid-body kinetic energy 1/2 q_dot^T M_RB q_dot."""
        return float(0.5 * qd @ self.rigid_mass_matrix(q) @ qd)

    def linear_momentum(self, q, qd) -> np.ndarray:
        """World-frame linear momentum of vehicle + arm (rows x, y of M_RB q_dot: x, y are world translations)."""
        return self.rigid_mass_matrix(q)[:2] @ qd

    def center_of_mass(self, q) -> np.ndarray:
        return pin.centerOfMass(self.pin_model, self.pin_data, q)[:2].copy()

    # --- hydrodynamics --------------------------------------------------------------------------------------
    def _link_vectors(self, q):
        """a_i = J_o,i^T n_i (transverse velocity of link i's origin per unit q_dot) and A_i = da_i/dq (5x5)."""
        psi, t1, t2 = q[2], q[3], q[4]
        bx, by = self.base
        L1 = self.link_L[0]
        p1, p2 = psi + t1, psi + t1 + t2
        s1, c1, s2, c2 = np.sin(p1), np.cos(p1), np.sin(p2), np.cos(p2)
        # n_i . (S R b) = u_i . R b, with u_i the link direction.
        k1 = bx * np.cos(t1) + by * np.sin(t1)
        k1p = -bx * np.sin(t1) + by * np.cos(t1)
        k2 = bx * np.cos(t1 + t2) + by * np.sin(t1 + t2)
        k2p = -bx * np.sin(t1 + t2) + by * np.cos(t1 + t2)
        ct2, st2 = np.cos(t2), np.sin(t2)
        a = np.array([[-s1, c1, k1, 0.0, 0.0],
                      [-s2, c2, k2 + L1 * ct2, L1 * ct2, 0.0]])
        A = np.zeros((2, NQ, NQ))  # A[i][:, k] = d a_i / d q_k
        A[0][:, 2] = [-c1, -s1, 0, 0, 0]
        A[0][:, 3] = [-c1, -s1, k1p, 0, 0]
        A[1][:, 2] = [-c2, -s2, 0, 0, 0]
        A[1][:, 3] = [-c2, -s2, k2p, 0, 0]
        A[1][:, 4] = [-c2, -s2, k2p - L1 * st2, -L1 * st2, 0]
        return a, A

    def added_mass_matrix(self, q) -> np.ndarray:
        """M_A(q) in generalized coordinates: hull T M_A T^T plus strip-theory link added mass."""
        MA = np.zeros((NQ, NQ))
        if not self.use_added_mass:
            return MA
        T = np.eye(3)
        T[:2, :2] = rot2(q[2])
        MA[:3, :3] = T @ self.M_A @ T.T
        a, _ = self._link_vectors(q)
        for i in range(2):
            L, m, ai, ei = self.link_L[i], self.link_ma[i], a[i], self._e[i]
            ae = np.outer(ai, ei)
            MA += m * (L * np.outer(ai, ai) + 0.5 * L**2 * (ae + ae.T) + L**3 / 3.0 * np.outer(ei, ei))
        return MA

    def fluid_kinetic_energy(self, q, qd) -> float:
        """T_A = 1/2 q_dot_r^T M_A(q) q_dot_r: kinetic energy of the water set in motion (for tests)."""
        qr = self.relative_rates(qd)
        return float(0.5 * qr @ self.added_mass_matrix(q) @ qr)

    def added_mass_bias(self, q, qd) -> np.ndarray:
        """Added-mass Coriolis-centripetal force (the q_ddot = 0 part of Lagrange's equations on T_A).

        Hull, body frame (Fossen): M_A nu_r_dot|_(q_ddot=0) + C_A(nu_r) nu_r with
        C_A(nu_r) = [[0, 0, -m22 v_r], [0, 0, m11 u_r], [m22 v_r, -m11 u_r, 0]]; mapped by T(psi).
        """
        out = np.zeros(NQ)
        if not self.use_added_mass:
            return out
        qr = self.relative_rates(qd)
        R = rot2(q[2])
        u_r, v_r = R.T @ qr[:2]
        r = qd[2]
        m11, m22, _ = np.diag(self.M_A)
        C_A = np.array([[0.0, 0.0, -m22 * v_r], [0.0, 0.0, m11 * u_r], [m22 * v_r, -m11 * u_r, 0.0]])
        nu_r = np.array([u_r, v_r, r])
        # d/dt (R^T) q_dot_r = r [v_r, -u_r]: the body-frame change of nu_r at q_ddot = 0.
        nu_r_dot0 = np.array([r * v_r, -r * u_r, 0.0])
        tau_body = self.M_A @ nu_r_dot0 + C_A @ nu_r
        out[:2] = R @ tau_body[:2]
        out[2] = tau_body[2]
        # Links: d/dt(dT_L/dq_dot_r) - dT_L/dq at q_ddot = 0, with T_L = 1/2 m'(L a^2 + L^2 a b + L^3/3 b^2),
        # alpha = a . q_dot_r (origin transverse speed), beta = e . q_dot_r (link angular rate).
        a, A = self._link_vectors(q)
        for i in range(2):
            L, m, ai, ei = self.link_L[i], self.link_ma[i], a[i], self._e[i]
            alpha, beta = ai @ qr, ei @ qr
            a_dot = A[i] @ qd
            alpha_dot0 = a_dot @ qr
            p_a = m * (L * alpha + 0.5 * L**2 * beta)
            out += m * alpha_dot0 * (L * ai + 0.5 * L**2 * ei) + p_a * a_dot - p_a * (A[i].T @ qr)
        return out

    def damping(self, q, qd) -> np.ndarray:
        """Dissipative hydrodynamic force D(nu_r) nu_r of hull and links (as the generalized reaction)."""
        out = np.zeros(NQ)
        if not self.use_damping:
            return out
        qr = self.relative_rates(qd)
        R = rot2(q[2])
        nu_r = np.array([*(R.T @ qr[:2]), qr[2]])
        tau_body = (self.D_l + self.D_q * np.abs(nu_r)) * nu_r
        out[:2] = R @ tau_body[:2]
        out[2] = tau_body[2]
        a, _ = self._link_vectors(q)
        for i in range(2):
            L, k, ai, ei = self.link_L[i], self.link_kd[i], a[i], self._e[i]
            s = _GL_S * L
            w = ai @ qr + s * (ei @ qr)           # transverse relative speed at each node
            f = k * np.abs(w) * w * _GL_W * L    # drag at each node (times the quadrature weight)
            out += ai * f.sum() + ei * (s @ f)
        return out

    def friction(self, qd) -> np.ndarray:
        """Joint friction: Coulomb (smooth sign) + viscous, opposing the joint rates."""
        out = np.zeros(NQ)
        if self.use_friction:
            w = qd[3:]
            out[3:] = self.coulomb * np.tanh(w / self.eps) + self.viscous * w
        return out

    # --- the equation of motion ---------------------------------------------------------------------------
    def mass_matrix(self, q) -> np.ndarray:
        """M(q) = M_RB(q) + M_A(q), symmetric positive definite."""
        M = self.rigid_mass_matrix(q)
        if self.use_added_mass:
            M = M + self.added_mass_matrix(q)
        return M

    def bias(self, q, qd) -> np.ndarray:
        """n(q, q_dot): everything but M q_ddot on the left of eq. (1)."""
        return (self.rigid_bias(q, qd) + self.added_mass_bias(q, qd) + self.damping(q, qd)
                + self.friction(qd))

    def generalized_disturbance(self, q) -> np.ndarray:
        """d(q): the constant disturbance, surge/sway given in the body frame, rotated to the world."""
        d = self.disturbance.copy()
        d[:2] = rot2(q[2]) @ d[:2]
        return d

    def generalized_input(self, q, body_wrench, joint_torques) -> np.ndarray:
        """tau from the body wrench [X, Y, N] and the joint torques."""
        tau = np.empty(NQ)
        tau[:2] = rot2(q[2]) @ np.asarray(body_wrench[:2], float)
        tau[2] = body_wrench[2]
        tau[3:] = joint_torques
        return tau

    def forward_dynamics(self, q, qd, tau) -> np.ndarray:
        """q_ddot = M^-1 (tau + d - n)."""
        rhs = np.asarray(tau, float) + self.generalized_disturbance(q) - self.bias(q, qd)
        return np.linalg.solve(self.mass_matrix(q), rhs)
