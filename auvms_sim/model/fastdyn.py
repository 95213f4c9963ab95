"""Compiled kernel of the AUVMS equation of motion (numba), for the 1 kHz hot loop.

Why it leaves Python: one RK4 step needs four evaluations of M(q) and n(q, q_dot); through Pinocchio and NumPy
that costs ~0.6 ms of interpreter overhead per step (the closed loop would run near real time), while the
planar chain has a closed form that numba compiles to a few microseconds. ``auvms_sim.model.planar.AUVMSModel`` (built on
Pinocchio's CRBA/RNEA) stays the reference: test_fastdyn checks this kernel against it term by term.

The closed form, for the planar chain vehicle - link 1 - link 2 (Jacobians of the centres of mass c_i):
    M_RB = m_v J_p^T J_p + I_v e_psi e_psi^T + sum_i (m_i J_ci^T J_ci + I_i e_i e_i^T)
    C_RB q_dot = sum_i m_i J_ci^T (J_ci_dot q_dot)       (the angular Jacobians e_i are constant in the plane)
The hydrodynamic terms are those of model.py, written out per scalar.

All parameters travel in one float64 vector (see ``pack``) so the kernels stay plain numba functions.
"""
from __future__ import annotations

import numpy as np

try:
    import numba
    njit = numba.njit(cache=True, fastmath=False, nogil=True)
    HAVE_NUMBA = True
except ImportError:  # the kernel still runs (slowly) as plain Python
    def njit(f):
        return f
    HAVE_NUMBA = False

from auvms_sim.model.linalg import cholesky_solve
from auvms_sim.model.planar import AUVMSModel, _GL_S, _GL_W

# Layout of the packed parameter vector.
(P_MV, P_IV, P_BX, P_BY, P_M1, P_M2, P_L1, P_L2, P_I1, P_I2,
 P_MA11, P_MA22, P_MA33, P_DL0, P_DL1, P_DL2, P_DQ0, P_DQ1, P_DQ2,
 P_LMA1, P_LMA2, P_LKD1, P_LKD2, P_FC1, P_FC2, P_FV1, P_FV2, P_EPS,
 P_VCX, P_VCY, P_D0, P_D1, P_D2, P_D3, P_D4, P_ADDED, P_DAMP, P_FRIC) = range(38)
NP = 38
NGL = len(_GL_S)
GL_S = np.ascontiguousarray(_GL_S)
GL_W = np.ascontiguousarray(_GL_W)


def pack(model: AUVMSModel) -> np.ndarray:
    """The model's parameters as the kernel's float vector."""
    p = model.params
    v, a = p.vehicle, p.arm
    P = np.zeros(NP)
    P[P_MV] = v.mass
    P[P_IV] = v.yaw_inertia
    P[P_BX], P[P_BY] = model.base
    P[P_M1], P[P_M2] = a.link_masses
    P[P_L1], P[P_L2] = a.link_lengths
    for i, k in enumerate((P_I1, P_I2)):
        m, L, r = a.link_masses[i], a.link_lengths[i], a.link_radii[i]
        P[k] = m * (3 * r**2 + L**2) / 12.0
    P[P_MA11:P_MA33 + 1] = np.diag(model.M_A)
    P[P_DL0:P_DL2 + 1] = model.D_l
    P[P_DQ0:P_DQ2 + 1] = model.D_q
    P[P_LMA1], P[P_LMA2] = model.link_ma
    P[P_LKD1], P[P_LKD2] = model.link_kd
    P[P_FC1], P[P_FC2] = model.coulomb
    P[P_FV1], P[P_FV2] = model.viscous
    P[P_EPS] = model.eps
    P[P_VCX], P[P_VCY] = model.current
    P[P_D0:P_D4 + 1] = model.disturbance
    P[P_ADDED] = float(model.use_added_mass)
    P[P_DAMP] = float(model.use_damping)
    P[P_FRIC] = float(model.use_friction)
    return P


WS_ROWS = 12  # rows of 5 of the scratch space of _mass_and_bias


@njit
def mass_and_bias(q, qd, P, M, n):
    """Fill M (5x5) with M(q) and n (5) with n(q, q_dot) (everything but M q_ddot in eq. 1)."""
    _mass_and_bias(q, qd, P, M, n, np.empty((WS_ROWS, 5)))


@njit
def _mass_and_bias(q, qd, P, M, n, W):
    """mass_and_bias with its scratch arrays in W (WS_ROWS x 5): the hot loop allocates nothing per step."""
    psi, t1, t2 = q[2], q[3], q[4]
    bx, by = P[P_BX], P[P_BY]
    L1, L2 = P[P_L1], P[P_L2]
    m1, m2 = P[P_M1], P[P_M2]
    c, s = np.cos(psi), np.sin(psi)
    p1 = psi + t1
    p2 = p1 + t2
    c1, s1, c2, s2 = np.cos(p1), np.sin(p1), np.cos(p2), np.sin(p2)
    rbx, rby = c * bx - s * by, s * bx + c * by          # R b (arm base offset in the world)
    w0, w1, w2 = qd[2], qd[2] + qd[3], qd[2] + qd[3] + qd[4]  # angular rates of vehicle, link 1, link 2

    for i in range(5):
        n[i] = 0.0
        for j in range(5):
            M[i, j] = 0.0
    # --- rigid body ---------------------------------------------------------------------------------------
    # J_c = [[1, 0, jx_psi, jx_1, jx_2], [0, 1, jy_psi, jy_1, jy_2]]; S v = (-v_y, v_x).
    # link 1 CoM: c1 = p + R b + L1/2 u1
    h1 = 0.5 * L1
    J1 = W[0:2]
    J1[0, 0], J1[0, 1], J1[1, 0], J1[1, 1] = 1.0, 0.0, 0.0, 1.0
    J1[0, 2] = -rby - h1 * s1
    J1[1, 2] = rbx + h1 * c1
    J1[0, 3] = -h1 * s1
    J1[1, 3] = h1 * c1
    J1[0, 4] = 0.0
    J1[1, 4] = 0.0
    a1x = -w0 * w0 * rbx - h1 * w1 * w1 * c1            # J_c1_dot q_dot
    a1y = -w0 * w0 * rby - h1 * w1 * w1 * s1
    h2 = 0.5 * L2
    J2 = W[2:4]
    J2[0, 0], J2[0, 1], J2[1, 0], J2[1, 1] = 1.0, 0.0, 0.0, 1.0
    J2[0, 2] = -rby - L1 * s1 - h2 * s2
    J2[1, 2] = rbx + L1 * c1 + h2 * c2
    J2[0, 3] = -L1 * s1 - h2 * s2
    J2[1, 3] = L1 * c1 + h2 * c2
    J2[0, 4] = -h2 * s2
    J2[1, 4] = h2 * c2
    a2x = -w0 * w0 * rbx - L1 * w1 * w1 * c1 - h2 * w2 * w2 * c2
    a2y = -w0 * w0 * rby - L1 * w1 * w1 * s1 - h2 * w2 * w2 * s2
    M[0, 0] += P[P_MV]
    M[1, 1] += P[P_MV]
    M[2, 2] += P[P_IV]
    for i in range(5):
        n[i] += m1 * (J1[0, i] * a1x + J1[1, i] * a1y) + m2 * (J2[0, i] * a2x + J2[1, i] * a2y)
        for j in range(5):
            M[i, j] += m1 * (J1[0, i] * J1[0, j] + J1[1, i] * J1[1, j]) \
                + m2 * (J2[0, i] * J2[0, j] + J2[1, i] * J2[1, j])
    # link rotational inertia: e_1 = [0,0,1,1,0], e_2 = [0,0,1,1,1]
    for i in range(2, 5):
        for j in range(2, 5):
            if i <= 3 and j <= 3:
                M[i, j] += P[P_I1]
            M[i, j] += P[P_I2]

    # --- hydrodynamics, on rates relative to the current ------------------------------------------------------
    qr = W[4]
    for i in range(5):
        qr[i] = qd[i]
    qr[0] -= P[P_VCX]
    qr[1] -= P[P_VCY]
    u_r = c * qr[0] + s * qr[1]
    v_r = -s * qr[0] + c * qr[1]
    r = qd[2]
    # link vectors a_i (transverse velocity of the link origin per q_dot) and their derivatives
    k1 = bx * np.cos(t1) + by * np.sin(t1)
    k1p = -bx * np.sin(t1) + by * np.cos(t1)
    k2 = bx * np.cos(t1 + t2) + by * np.sin(t1 + t2)
    k2p = -bx * np.sin(t1 + t2) + by * np.cos(t1 + t2)
    ct2, st2 = np.cos(t2), np.sin(t2)
    A = W[5:7]
    A[:] = 0.0
    A[0, 0], A[0, 1], A[0, 2] = -s1, c1, k1
    A[1, 0], A[1, 1], A[1, 2], A[1, 3] = -s2, c2, k2 + L1 * ct2, L1 * ct2
    # a_dot_i = (d a_i / d q) q_dot
    Ad = W[7:9]
    Ad[:] = 0.0
    Ad[0, 0] = -c1 * (qd[2] + qd[3])
    Ad[0, 1] = -s1 * (qd[2] + qd[3])
    Ad[0, 2] = k1p * qd[3]
    Ad[1, 0] = -c2 * w2
    Ad[1, 1] = -s2 * w2
    Ad[1, 2] = k2p * (qd[3] + qd[4]) - L1 * st2 * qd[4]
    Ad[1, 3] = -L1 * st2 * qd[4]
    E = W[9:11]
    E[:] = 0.0
    E[0, 2], E[0, 3] = 1.0, 1.0
    E[1, 2], E[1, 3], E[1, 4] = 1.0, 1.0, 1.0
    LL = (L1, L2)

    if P[P_ADDED] > 0.0:
        m11, m22, m33 = P[P_MA11], P[P_MA22], P[P_MA33]
        # hull: T M_A T^T
        M[0, 0] += m11 * c * c + m22 * s * s
        M[0, 1] += (m11 - m22) * c * s
        M[1, 0] += (m11 - m22) * c * s
        M[1, 1] += m11 * s * s + m22 * c * c
        M[2, 2] += m33
        # hull: M_A nu_r_dot|0 + C_A(nu_r) nu_r, body frame, then R
        tx = m11 * r * v_r - m22 * v_r * r
        ty = -m22 * r * u_r + m11 * u_r * r
        tn = m22 * v_r * u_r - m11 * u_r * v_r
        n[0] += c * tx - s * ty
        n[1] += s * tx + c * ty
        n[2] += tn
        for i in range(2):
            L = LL[i]
            m = P[P_LMA1 + i]
            alpha = 0.0
            beta = 0.0
            adot0 = 0.0
            for k in range(5):
                alpha += A[i, k] * qr[k]
                beta += E[i, k] * qr[k]
                adot0 += Ad[i, k] * qr[k]
            p_a = m * (L * alpha + 0.5 * L * L * beta)
            # (dA/dq)^T q_dot_r, column by column (only psi, theta1, theta2 columns are nonzero)
            g = W[11]
            g[:] = 0.0
            if i == 0:
                dpsi = -c1 * qr[0] - s1 * qr[1]
                g[2] = dpsi
                g[3] = dpsi + k1p * qr[2]
            else:
                dpsi = -c2 * qr[0] - s2 * qr[1]
                g[2] = dpsi
                g[3] = dpsi + k2p * qr[2]
                g[4] = dpsi + (k2p - L1 * st2) * qr[2] - L1 * st2 * qr[3]
            for k in range(5):
                n[k] += m * adot0 * (L * A[i, k] + 0.5 * L * L * E[i, k]) + p_a * Ad[i, k] - p_a * g[k]
                for j in range(5):
                    M[k, j] += m * (L * A[i, k] * A[i, j]
                                    + 0.5 * L * L * (A[i, k] * E[i, j] + E[i, k] * A[i, j])
                                    + L * L * L / 3.0 * E[i, k] * E[i, j])

    if P[P_DAMP] > 0.0:
        du = (P[P_DL0] + P[P_DQ0] * abs(u_r)) * u_r
        dv = (P[P_DL1] + P[P_DQ1] * abs(v_r)) * v_r
        dr = (P[P_DL2] + P[P_DQ2] * abs(qr[2])) * qr[2]
        n[0] += c * du - s * dv
        n[1] += s * du + c * dv
        n[2] += dr
        for i in range(2):
            L = LL[i]
            kd = P[P_LKD1 + i]
            alpha = 0.0
            beta = 0.0
            for k in range(5):
                alpha += A[i, k] * qr[k]
                beta += E[i, k] * qr[k]
            f0 = 0.0
            f1 = 0.0
            for j in range(NGL):
                sj = GL_S[j] * L
                w = alpha + sj * beta
                f = kd * abs(w) * w * GL_W[j] * L
                f0 += f
                f1 += sj * f
            for k in range(5):
                n[k] += A[i, k] * f0 + E[i, k] * f1

    if P[P_FRIC] > 0.0:
        n[3] += P[P_FC1] * np.tanh(qd[3] / P[P_EPS]) + P[P_FV1] * qd[3]
        n[4] += P[P_FC2] * np.tanh(qd[4] / P[P_EPS]) + P[P_FV2] * qd[4]


@njit
def generalized_force(q, body_wrench, joint_torques, P, tau):
    """tau = [R(psi) [X, Y], N, tau_1, tau_2] + d(q) (the disturbance, surge/sway in the body frame)."""
    c, s = np.cos(q[2]), np.sin(q[2])
    X = body_wrench[0] + P[P_D0]
    Y = body_wrench[1] + P[P_D1]
    tau[0] = c * X - s * Y
    tau[1] = s * X + c * Y
    tau[2] = body_wrench[2] + P[P_D2]
    tau[3] = joint_torques[0] + P[P_D3]
    tau[4] = joint_torques[1] + P[P_D4]


@njit
def forward_dynamics(q, qd, tau, P, qdd):
    """q_ddot = M^-1 (tau - n); tau already holds the disturbance (see generalized_force)."""
    _forward_dynamics(q, qd, tau, P, qdd, np.empty((5, 5)), np.empty(5), np.empty((WS_ROWS, 5)))


@njit
def _forward_dynamics(q, qd, tau, P, qdd, M, n, W):
    """forward_dynamics with its scratch arrays given (M, n, W are overwritten)."""
    _mass_and_bias(q, qd, P, M, n, W)
    for i in range(5):
        qdd[i] = tau[i] - n[i]
    cholesky_solve(M, qdd)


@njit
def task_kinematics(q, qd, P, mu, J, jdqd):
    """End effector mu = p + R b + L1 u1 + L2 u2, its Jacobian J (2x5) and J_dot q_dot."""
    psi = q[2]
    p1 = psi + q[3]
    p2 = p1 + q[4]
    c, s = np.cos(psi), np.sin(psi)
    c1, s1, c2, s2 = np.cos(p1), np.sin(p1), np.cos(p2), np.sin(p2)
    bx, by, L1, L2 = P[P_BX], P[P_BY], P[P_L1], P[P_L2]
    rbx, rby = c * bx - s * by, s * bx + c * by
    mu[0] = q[0] + rbx + L1 * c1 + L2 * c2
    mu[1] = q[1] + rby + L1 * s1 + L2 * s2
    J[0, 0], J[0, 1], J[1, 0], J[1, 1] = 1.0, 0.0, 0.0, 1.0
    J[0, 2] = -rby - L1 * s1 - L2 * s2
    J[1, 2] = rbx + L1 * c1 + L2 * c2
    J[0, 3] = -L1 * s1 - L2 * s2
    J[1, 3] = L1 * c1 + L2 * c2
    J[0, 4] = -L2 * s2
    J[1, 4] = L2 * c2
    w0, w1, w2 = qd[2], qd[2] + qd[3], qd[2] + qd[3] + qd[4]
    jdqd[0] = -w0 * w0 * rbx - L1 * w1 * w1 * c1 - L2 * w2 * w2 * c2
    jdqd[1] = -w0 * w0 * rby - L1 * w1 * w1 * s1 - L2 * w2 * w2 * s2


@njit
def _accel_power(q, qd, f, tj, P, B, qdd, tau, M, n, W):
    """q_ddot for thrust f and joint torque tj, and the input power tau . q_dot (disturbance excluded).
    tau, M, n, W: scratch."""
    X = Y = N = 0.0
    for i in range(4):
        X += B[0, i] * f[i]
        Y += B[1, i] * f[i]
        N += B[2, i] * f[i]
    c, s = np.cos(q[2]), np.sin(q[2])
    tau[0] = c * X - s * Y
    tau[1] = s * X + c * Y
    tau[2] = N
    tau[3] = tj[0]
    tau[4] = tj[1]
    power = 0.0
    for i in range(5):
        power += tau[i] * qd[i]
    dX, dY = P[P_D0], P[P_D1]
    tau[0] += c * dX - s * dY
    tau[1] += s * dX + c * dY
    tau[2] += P[P_D2]
    tau[3] += P[P_D3]
    tau[4] += P[P_D4]
    _forward_dynamics(q, qd, tau, P, qdd, M, n, W)
    return power


@njit
def plant_steps(y, thr, mot, f_cmd, j_cmd, f_lim, j_lim, thr_decay, mot_decay, dt, n_steps, P, B,
                zf, lag, std, noise, work, z_out):
    """The plant's hot loop: n_steps of RK4 on y = [q, q_dot] with exactly discretized actuators and sensors.

    Mirrors ``Plant._step`` operation for operation (commands saturated at +-f_lim, +-j_lim as
    FirstOrderActuators.saturate does, actuator profile at the RK4 stage times, input work accumulated in the
    same RK4, sensor lag + the pre-drawn noise rows ``noise[k]``). Updates y, thr, mot,
    zf, work[0] and z_out (the last measurement vector) in place. Returns the number of steps done: fewer than
    n_steps only if a step went non-finite, in which case the state is left at the last good step.
    """
    f0 = np.empty(4)
    fm = np.empty(4)
    f1 = np.empty(4)
    j0 = np.empty(2)
    jm = np.empty(2)
    j1 = np.empty(2)
    a1 = np.empty(5)
    a2 = np.empty(5)
    a3 = np.empty(5)
    a4 = np.empty(5)
    qs = np.empty(5)
    vs = np.empty(5)
    v1 = np.empty(5)
    v2 = np.empty(5)
    v3 = np.empty(5)
    qn = np.empty(5)
    vn = np.empty(5)
    tau = np.empty(5)   # scratch of _accel_power
    M = np.empty((5, 5))
    nb = np.empty(5)
    W = np.empty((WS_ROWS, 5))
    fc = np.empty(4)
    jc = np.empty(2)
    for i in range(4):
        fc[i] = min(max(f_cmd[i], -f_lim), f_lim)
    for i in range(2):
        jc[i] = min(max(j_cmd[i], -j_lim), j_lim)
    h = dt
    h2 = 0.5 * h
    h6 = h / 6.0
    for k in range(n_steps):
        for i in range(4):
            d = thr[i] - fc[i]
            f0[i] = fc[i] + d * thr_decay[0]
            fm[i] = fc[i] + d * thr_decay[1]
            f1[i] = fc[i] + d * thr_decay[2]
        for i in range(2):
            d = mot[i] - jc[i]
            j0[i] = jc[i] + d * mot_decay[0]
            jm[i] = jc[i] + d * mot_decay[1]
            j1[i] = jc[i] + d * mot_decay[2]
        q0 = y[0:5]
        v0 = y[5:10]
        p1 = _accel_power(q0, v0, f0, j0, P, B, a1, tau, M, nb, W)
        for i in range(5):
            qs[i] = q0[i] + h2 * v0[i]
            v1[i] = v0[i] + h2 * a1[i]
        p2 = _accel_power(qs, v1, fm, jm, P, B, a2, tau, M, nb, W)
        for i in range(5):
            qs[i] = q0[i] + h2 * v1[i]
            v2[i] = v0[i] + h2 * a2[i]
        p3 = _accel_power(qs, v2, fm, jm, P, B, a3, tau, M, nb, W)
        for i in range(5):
            qs[i] = q0[i] + h * v2[i]
            v3[i] = v0[i] + h * a3[i]
        p4 = _accel_power(qs, v3, f1, j1, P, B, a4, tau, M, nb, W)
        finite = True
        for i in range(5):
            qn[i] = q0[i] + h6 * (v0[i] + 2.0 * (v1[i] + v2[i]) + v3[i])
            vn[i] = v0[i] + h6 * (a1[i] + 2.0 * (a2[i] + a3[i]) + a4[i])
            if not (np.isfinite(qn[i]) and np.isfinite(vn[i])):
                finite = False
        wn = work[0] + h6 * (p1 + 2.0 * (p2 + p3) + p4)
        if not (finite and np.isfinite(wn)):
            return k
        for i in range(5):
            y[i] = qn[i]
            y[5 + i] = vn[i]
        for i in range(4):
            thr[i] = f1[i]
        for i in range(2):
            mot[i] = j1[i]
        work[0] = wn
        # sensors: z_true = [q, u, v, r, theta_dot], lag, noise
        c, s = np.cos(qn[2]), np.sin(qn[2])
        for i in range(5):
            zf[i] = qn[i] + (zf[i] - qn[i]) * lag
        zu = c * vn[0] + s * vn[1]
        zv = -s * vn[0] + c * vn[1]
        zf[5] = zu + (zf[5] - zu) * lag
        zf[6] = zv + (zf[6] - zv) * lag
        zf[7] = vn[2] + (zf[7] - vn[2]) * lag
        zf[8] = vn[3] + (zf[8] - vn[3]) * lag
        zf[9] = vn[4] + (zf[9] - vn[4]) * lag
        for i in range(10):
            z_out[i] = zf[i] + std[i] * noise[k, i]
    return n_steps
