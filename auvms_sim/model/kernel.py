"""Compiled kernel of the general vehicle-manipulator model (numba), built from a ``dynamics.RobotModel``.

Featherstone's recursive Newton-Euler (the bias n(q, v) and, in the same pass, the inputs) and composite-rigid-
body (M(q)) algorithms over the joint tree of the Pinocchio model, written out as arrays: one entry per 1-DOF joint
or free flyer (the planar root's composite PX-PY-RZ is expanded into its three joints with massless bodies in
between). The fluid terms are in the same pass, per body, in each joint's frame:

* added mass M_A,k = sum_b X_b^T M_A,b X_b (link -> joint frame; exact, since C_A(nu) nu = nu x* M_A nu is
  equivariant), added to the rigid inertia in CRBA, and in RNEA the force M_A (a + [omega x v_c; 0]) + nu_r x*
  (M_A nu_r);
* damping (D_l + D_q |nu_r,b|) nu_r,b in each link frame (the one nonlinear term that needs the link frame);
* cylinder cross-flow drag at the 8 Gauss-Legendre nodes;
* weight at the CG, buoyancy at the (volume-weighted) CB of each joint's bodies, the thrusters' B f and the
  constant disturbance on the vehicle, joint torques, friction.

``dynamics`` (Pinocchio + NumPy) is the definition; test_robot_kernel checks this kernel against it term by term
and step by step. Integration: the same RKMK4 (dexp^-1 to the 2nd commutator on the free flyer's se(3)), the same
exact first-order actuator profiles.
"""
from __future__ import annotations

import time
from collections import namedtuple

import numpy as np
import pinocchio as pin

from auvms_sim.model.fastdyn import cholesky_solve  # the same in-place SPD solve as the planar kernel
from auvms_sim.model.description import GL_S, GL_W
from auvms_sim.model.dynamics import RobotModel

try:
    import numba
    njit = numba.njit(cache=True, fastmath=False, nogil=True)
except ImportError:  # plain Python (slow) without numba
    def njit(f):
        return f

FREE, REVOLUTE, PRISMATIC = 0, 1, 2
# mask bits of the RNEA terms (for term-by-term checks)
T_RIGID, T_ADDED, T_DAMP, T_RESTORE, T_FRICTION, T_INPUT, T_DIST = 1, 2, 4, 8, 16, 32, 64
T_ALL = 127

Kernel = namedtuple('Kernel', 'bi bax bR0 bp0 bI bMA bW bB dk dX dl dq sk sf glob arm coul visc jdist Bj wd jv '
                              'gls glw')


def _axis_of(j):
    s = j.shortname()
    for tag, kind in (('RevoluteUnaligned', REVOLUTE), ('PrismaticUnaligned', PRISMATIC)):
        if s.startswith('JointModel' + tag):
            return kind, np.array(j.extract().axis, float)
    for tag, kind in (('JointModelR', REVOLUTE), ('JointModelP', PRISMATIC)):
        if s.startswith(tag) and s[len(tag):] in ('X', 'Y', 'Z'):
            return kind, np.eye(3)[('X', 'Y', 'Z').index(s[len(tag):])]
    raise NotImplementedError(f'joint type {s} is not supported by the kernel')


def pack(model: RobotModel) -> Kernel:
    """The model as the kernel's arrays."""
    pm = model.pin
    entries = []   # (parent entry, type, axis, R0, p0, iq, iv, pin joint or -1)
    last = {0: -1}  # pin joint -> its last kernel entry
    for j in range(1, pm.njoints):
        jm = pm.joints[j]
        M0 = pm.jointPlacements[j]
        parent = last[pm.parents[j]]
        s = jm.shortname()
        if s == 'JointModelFreeFlyer':
            entries.append([parent, FREE, np.zeros(3), M0.rotation, M0.translation, jm.idx_q, jm.idx_v, j])
        elif s == 'JointModelComposite':
            comps, places = list(jm.extract().joints), list(jm.extract().jointPlacements)
            iq, iv = jm.idx_q, jm.idx_v
            for k, (c, Pk) in enumerate(zip(comps, places)):
                kind, ax = _axis_of(c)
                P = M0 * Pk if k == 0 else Pk
                entries.append([parent, kind, ax, P.rotation, P.translation, iq + k, iv + k,
                                j if k == len(comps) - 1 else -1])
                parent = len(entries) - 1
        else:
            kind, ax = _axis_of(jm)
            entries.append([parent, kind, ax, M0.rotation, M0.translation, jm.idx_q, jm.idx_v, j])
        last[j] = len(entries) - 1
    nb = len(entries)
    bi = np.zeros((nb, 4), np.int64)
    bax, bp0 = np.zeros((nb, 3)), np.zeros((nb, 3))
    bR0 = np.zeros((nb, 3, 3))
    bI, bMA = np.zeros((nb, 6, 6)), np.zeros((nb, 6, 6))
    bW, bB = np.zeros((nb, 4)), np.zeros((nb, 4))
    for k, (par, kind, ax, R0, p0, iq, iv, j) in enumerate(entries):
        bi[k] = par, kind, iq, iv
        bax[k], bR0[k], bp0[k] = ax, R0, p0
        if j > 0:
            inertia = pm.inertias[j]
            bI[k] = inertia.matrix()
            if model.use_restoring:
                bW[k] = inertia.mass * model.g, *inertia.lever
    ent_of = {e[7]: k for k, e in enumerate(entries) if e[7] > 0}
    dk, dX, dl, dq, sk, sf = [], [], [], [], [], []
    vol = np.zeros(nb)
    vcb = np.zeros((nb, 3))
    for b in model.bodies:
        k = ent_of[b.joint]
        bMA[k] += b.X.T @ b.M_A @ b.X
        if model.use_restoring and b.volume > 0:
            vol[k] += b.volume
            vcb[k] += b.volume * (b.placement.rotation @ b.cb + b.placement.translation)
        if model.use_damping:
            if np.any(b.D_l) or np.any(b.D_q):
                dk.append(k)
                dX.append(b.X)
                dl.append(b.D_l)
                dq.append(b.D_q)
            if b.strip is not None:
                o, ax, L, kd = b.strip
                sk.append(k)
                sf.append([*o, *ax, L, kd])
    for k in range(nb):
        if vol[k] > 0:
            bB[k] = model.rho * model.g * vol[k], *(vcb[k] / vol[k])
    veh = ent_of.get(model.vehicle_joint, -1)
    glob = np.zeros(8)
    glob[0:3] = model.current
    glob[3] = model.eps
    glob[4] = veh
    Xv = model.vehicle_X
    nth = model.B.shape[1]
    Bj = Xv.T @ model.B if veh >= 0 else np.zeros((6, nth))
    wd = Xv.T @ model.vehicle_wrench if veh >= 0 else np.zeros(6)
    a = lambda x, shape: np.ascontiguousarray(np.array(x, float).reshape(shape))  # noqa: E731
    nd, ns = len(dk), len(sk)
    return Kernel(bi, bax, bR0, bp0, bI, bMA, bW, bB, np.array(dk, np.int64), a(dX, (nd, 6, 6)), a(dl, (nd, 6)),
                  a(dq, (nd, 6)), np.array(sk, np.int64), a(sf, (ns, 8)), glob, np.array(pm.armature, float),
                  model.coulomb.copy(), model.viscous.copy(), model.joint_disturbance.copy(),
                  np.ascontiguousarray(Bj), wd, model.joint_v.astype(np.int64), GL_S.copy(), GL_W.copy())


# --- small linear algebra -------------------------------------------------------------------------------------

@njit
def _quat_to_rot(x, y, z, w, R):
    R[0, 0] = 1 - 2 * (y * y + z * z)
    R[0, 1] = 2 * (x * y - z * w)
    R[0, 2] = 2 * (x * z + y * w)
    R[1, 0] = 2 * (x * y + z * w)
    R[1, 1] = 1 - 2 * (x * x + z * z)
    R[1, 2] = 2 * (y * z - x * w)
    R[2, 0] = 2 * (x * z - y * w)
    R[2, 1] = 2 * (y * z + x * w)
    R[2, 2] = 1 - 2 * (x * x + y * y)


@njit
def _axis_rot(a, th, R):
    """Rodrigues: rotation by th about the unit axis a."""
    c, s = np.cos(th), np.sin(th)
    t = 1.0 - c
    x, y, z = a[0], a[1], a[2]
    R[0, 0] = c + x * x * t
    R[0, 1] = x * y * t - z * s
    R[0, 2] = x * z * t + y * s
    R[1, 0] = y * x * t + z * s
    R[1, 1] = c + y * y * t
    R[1, 2] = y * z * t - x * s
    R[2, 0] = z * x * t - y * s
    R[2, 1] = z * y * t + x * s
    R[2, 2] = c + z * z * t


@njit
def _cross(a, b, out):
    out[0] = a[1] * b[2] - a[2] * b[1]
    out[1] = a[2] * b[0] - a[0] * b[2]
    out[2] = a[0] * b[1] - a[1] * b[0]


@njit
def _fcross(nu, h, out):
    """out = nu x* h (force cross, linear first)."""
    v0, v1, v2, w0, w1, w2 = nu[0], nu[1], nu[2], nu[3], nu[4], nu[5]
    f0, f1, f2, n0, n1, n2 = h[0], h[1], h[2], h[3], h[4], h[5]
    out[0] = w1 * f2 - w2 * f1
    out[1] = w2 * f0 - w0 * f2
    out[2] = w0 * f1 - w1 * f0
    out[3] = w1 * n2 - w2 * n1 + v1 * f2 - v2 * f1
    out[4] = w2 * n0 - w0 * n2 + v2 * f0 - v0 * f2
    out[5] = w0 * n1 - w1 * n0 + v0 * f1 - v1 * f0


@njit
def _mv6(A, x, out):
    for i in range(6):
        s = 0.0
        for j in range(6):
            s += A[i, j] * x[j]
        out[i] = s


@njit
def _motion_to_child(R, p, vp, out):
    """Child twist from the parent twist vp: [R^T (v + w x p), R^T w]."""
    l0 = vp[0] + vp[4] * p[2] - vp[5] * p[1]
    l1 = vp[1] + vp[5] * p[0] - vp[3] * p[2]
    l2 = vp[2] + vp[3] * p[1] - vp[4] * p[0]
    for i in range(3):
        out[i] = R[0, i] * l0 + R[1, i] * l1 + R[2, i] * l2
        out[3 + i] = R[0, i] * vp[3] + R[1, i] * vp[4] + R[2, i] * vp[5]


@njit
def _force_to_parent(R, p, f, out):
    """Parent force of child force f: [R f, R n + p x R f] (accumulated into out)."""
    fx = R[0, 0] * f[0] + R[0, 1] * f[1] + R[0, 2] * f[2]
    fy = R[1, 0] * f[0] + R[1, 1] * f[1] + R[1, 2] * f[2]
    fz = R[2, 0] * f[0] + R[2, 1] * f[1] + R[2, 2] * f[2]
    nx = R[0, 0] * f[3] + R[0, 1] * f[4] + R[0, 2] * f[5]
    ny = R[1, 0] * f[3] + R[1, 1] * f[4] + R[1, 2] * f[5]
    nz = R[2, 0] * f[3] + R[2, 1] * f[4] + R[2, 2] * f[5]
    out[0] += fx
    out[1] += fy
    out[2] += fz
    out[3] += nx + p[1] * fz - p[2] * fy
    out[4] += ny + p[2] * fx - p[0] * fz
    out[5] += nz + p[0] * fy - p[1] * fx


@njit
def _placements(q, K, R, p, oR):
    """Joint transforms (R[k], p[k]: child in parent) and world rotations oR[k]."""
    bi, bax, bR0, bp0 = K.bi, K.bax, K.bR0, K.bp0
    nb = bi.shape[0]
    Rj = np.empty((3, 3))
    for k in range(nb):
        par, kind, iq = bi[k, 0], bi[k, 1], bi[k, 2]
        if kind == FREE:
            _quat_to_rot(q[iq + 3], q[iq + 4], q[iq + 5], q[iq + 6], Rj)
            for i in range(3):
                p[k, i] = bp0[k, i] + bR0[k, i, 0] * q[iq] + bR0[k, i, 1] * q[iq + 1] + bR0[k, i, 2] * q[iq + 2]
        elif kind == REVOLUTE:
            _axis_rot(bax[k], q[iq], Rj)
            for i in range(3):
                p[k, i] = bp0[k, i]
        else:
            for i in range(3):
                for j in range(3):
                    Rj[i, j] = 1.0 if i == j else 0.0
            for i in range(3):
                p[k, i] = bp0[k, i] + q[iq] * (bR0[k, i, 0] * bax[k, 0] + bR0[k, i, 1] * bax[k, 1]
                                                 + bR0[k, i, 2] * bax[k, 2])
        for i in range(3):
            for j in range(3):
                R[k, i, j] = bR0[k, i, 0] * Rj[0, j] + bR0[k, i, 1] * Rj[1, j] + bR0[k, i, 2] * Rj[2, j]
        for i in range(3):
            for j in range(3):
                if par < 0:
                    oR[k, i, j] = R[k, i, j]
                else:
                    oR[k, i, j] = oR[par, i, 0] * R[k, 0, j] + oR[par, i, 1] * R[k, 1, j] + oR[par, i, 2] * R[k, 2, j]


@njit
def _rnea(q, v, K, mask, thrust, tau_j, R, p, oR, out):
    """out = n(q, v) - tau(thrust, tau_j) - d(q) for the terms in ``mask``; returns the input power tau . v.

    R, p, oR: scratch (nb x 3 x 3, nb x 3, nb x 3 x 3). Gravity and current in the world frame (z up).
    """
    bi, bax = K.bi, K.bax
    nb = bi.shape[0]
    nv = v.shape[0]
    _placements(q, K, R, p, oR)
    V = np.zeros((nb, 6))
    A = np.zeros((nb, 6))
    F = np.zeros((nb, 6))
    vc = np.empty((nb, 3))
    t6 = np.empty(6)
    u6 = np.empty(6)
    w6 = np.empty(6)
    t3 = np.empty(3)
    cur = K.glob[0:3]
    for k in range(nb):
        par, kind, iv = bi[k, 0], bi[k, 1], bi[k, 3]
        if par >= 0:
            _motion_to_child(R[k], p[k], V[par], V[k])
            _motion_to_child(R[k], p[k], A[par], A[k])
        if kind == FREE:
            for i in range(6):
                V[k, i] += v[iv + i]
            # a += v x (S qd) = v x v = 0
        else:
            qd = v[iv]
            for i in range(6):
                t6[i] = 0.0
            if kind == REVOLUTE:
                t6[3], t6[4], t6[5] = bax[k, 0] * qd, bax[k, 1] * qd, bax[k, 2] * qd
            else:
                t6[0], t6[1], t6[2] = bax[k, 0] * qd, bax[k, 1] * qd, bax[k, 2] * qd
            for i in range(6):
                V[k, i] += t6[i]
            # a += v_k x (S qd) (motion cross)
            vk = V[k]
            A[k, 0] += vk[4] * t6[2] - vk[5] * t6[1] + vk[1] * t6[5] - vk[2] * t6[4]
            A[k, 1] += vk[5] * t6[0] - vk[3] * t6[2] + vk[2] * t6[3] - vk[0] * t6[5]
            A[k, 2] += vk[3] * t6[1] - vk[4] * t6[0] + vk[0] * t6[4] - vk[1] * t6[3]
            A[k, 3] += vk[4] * t6[5] - vk[5] * t6[4]
            A[k, 4] += vk[5] * t6[3] - vk[3] * t6[5]
            A[k, 5] += vk[3] * t6[4] - vk[4] * t6[3]
        for i in range(3):  # current in the joint frame
            vc[k, i] = oR[k, 0, i] * cur[0] + oR[k, 1, i] * cur[1] + oR[k, 2, i] * cur[2]
        f = F[k]
        if mask & T_RIGID:
            _mv6(K.bI[k], A[k], t6)
            _mv6(K.bI[k], V[k], u6)
            _fcross(V[k], u6, w6)
            for i in range(6):
                f[i] += t6[i] + w6[i]
        if mask & T_ADDED:
            for i in range(6):
                u6[i] = V[k, i] - (vc[k, i] if i < 3 else 0.0)   # nu_r
            _cross(V[k, 3:], vc[k], t3)
            for i in range(6):
                t6[i] = A[k, i] + (t3[i] if i < 3 else 0.0)
            _mv6(K.bMA[k], t6, w6)
            for i in range(6):
                f[i] += w6[i]
            _mv6(K.bMA[k], u6, t6)
            _fcross(u6, t6, w6)
            for i in range(6):
                f[i] += w6[i]
        if mask & T_RESTORE:
            mg = K.bW[k, 0]
            if mg != 0.0:
                # weight -mg e_z in the joint frame, at the CG; the LHS takes minus the wrench
                for i in range(3):
                    t3[i] = -mg * oR[k, 2, i]
                c = K.bW[k, 1:4]
                f[0] -= t3[0]
                f[1] -= t3[1]
                f[2] -= t3[2]
                f[3] -= c[1] * t3[2] - c[2] * t3[1]
                f[4] -= c[2] * t3[0] - c[0] * t3[2]
                f[5] -= c[0] * t3[1] - c[1] * t3[0]
            bg = K.bB[k, 0]
            if bg != 0.0:
                for i in range(3):
                    t3[i] = bg * oR[k, 2, i]
                c = K.bB[k, 1:4]
                f[0] -= t3[0]
                f[1] -= t3[1]
                f[2] -= t3[2]
                f[3] -= c[1] * t3[2] - c[2] * t3[1]
                f[4] -= c[2] * t3[0] - c[0] * t3[2]
                f[5] -= c[0] * t3[1] - c[1] * t3[0]
    if mask & T_DAMP:
        for e in range(K.dk.shape[0]):
            k = K.dk[e]
            for i in range(6):
                t6[i] = V[k, i] - (vc[k, i] if i < 3 else 0.0)
            _mv6(K.dX[e], t6, u6)                     # nu_r in the link frame
            for i in range(6):
                u6[i] = (K.dl[e, i] + K.dq[e, i] * abs(u6[i])) * u6[i]
            for i in range(6):                        # X^T f
                s = 0.0
                for j in range(6):
                    s += K.dX[e, j, i] * u6[j]
                F[k, i] += s
        ng = K.gls.shape[0]
        for e in range(K.sk.shape[0]):
            k = K.sk[e]
            o, ax, L, kd = K.sf[e, 0:3], K.sf[e, 3:6], K.sf[e, 6], K.sf[e, 7]
            lx, ly, lz = V[k, 0] - vc[k, 0], V[k, 1] - vc[k, 1], V[k, 2] - vc[k, 2]
            wx, wy, wz = V[k, 3], V[k, 4], V[k, 5]
            for g in range(ng):
                s = K.gls[g] * L
                px, py, pz = o[0] + s * ax[0], o[1] + s * ax[1], o[2] + s * ax[2]
                vx = lx + wy * pz - wz * py
                vy = ly + wz * px - wx * pz
                vz = lz + wx * py - wy * px
                d = vx * ax[0] + vy * ax[1] + vz * ax[2]
                vx -= d * ax[0]
                vy -= d * ax[1]
                vz -= d * ax[2]
                c = kd * np.sqrt(vx * vx + vy * vy + vz * vz) * K.glw[g] * L
                fx, fy, fz = c * vx, c * vy, c * vz
                F[k, 0] += fx
                F[k, 1] += fy
                F[k, 2] += fz
                F[k, 3] += py * fz - pz * fy
                F[k, 4] += pz * fx - px * fz
                F[k, 5] += px * fy - py * fx
    veh = int(K.glob[4])
    power = 0.0
    if veh >= 0 and (mask & (T_INPUT | T_DIST)):
        for i in range(6):
            s = 0.0
            if mask & T_INPUT:
                for j in range(thrust.shape[0]):
                    s += K.Bj[i, j] * thrust[j]
                power += s * V[veh, i]
            if mask & T_DIST:
                s += K.wd[i]
            F[veh, i] -= s
    for i in range(nv):
        out[i] = 0.0
    for k in range(nb - 1, -1, -1):
        par, kind, iv = bi[k, 0], bi[k, 1], bi[k, 3]
        if kind == FREE:
            for i in range(6):
                out[iv + i] = F[k, i]
        elif kind == REVOLUTE:
            out[iv] = bax[k, 0] * F[k, 3] + bax[k, 1] * F[k, 4] + bax[k, 2] * F[k, 5]
        else:
            out[iv] = bax[k, 0] * F[k, 0] + bax[k, 1] * F[k, 1] + bax[k, 2] * F[k, 2]
        if par >= 0:
            _force_to_parent(R[k], p[k], F[k], F[par])
    if mask & T_FRICTION:
        eps = K.glob[3]
        for i in range(nv):
            if K.coul[i] != 0.0 or K.visc[i] != 0.0:
                out[i] += K.coul[i] * np.tanh(v[i] / eps) + K.visc[i] * v[i]
    if mask & T_DIST:
        for i in range(nv):
            out[i] -= K.jdist[i]
    if mask & T_INPUT:
        for j in range(K.jv.shape[0]):
            out[K.jv[j]] -= tau_j[j]
            power += tau_j[j] * v[K.jv[j]]
    return power


@njit
def _crba(q, K, added, R, p, oR, M):
    """M(q) = M_RB (+ M_A if ``added``) + armature, Featherstone's CRBA in the joint frames."""
    bi, bax = K.bi, K.bax
    nb = bi.shape[0]
    nv = M.shape[0]
    _placements(q, K, R, p, oR)
    Ic = np.empty((nb, 6, 6))
    for k in range(nb):
        for i in range(6):
            for j in range(6):
                Ic[k, i, j] = K.bI[k, i, j] + (K.bMA[k, i, j] if added else 0.0)
    for i in range(nv):
        for j in range(nv):
            M[i, j] = 0.0
        M[i, i] = K.arm[i]
    X = np.empty((6, 6))
    T = np.empty((6, 6))
    Fc = np.empty((6, 6))   # columns: Ic S of the current joint (up to 6), carried up the tree
    Ft = np.empty(6)
    for k in range(nb - 1, -1, -1):
        par, kind, iv = bi[k, 0], bi[k, 1], bi[k, 3]
        ncol = 6 if kind == FREE else 1
        # F = Ic S
        for c in range(ncol):
            for i in range(6):
                if kind == FREE:
                    Fc[i, c] = Ic[k, i, c]
                elif kind == REVOLUTE:
                    Fc[i, c] = Ic[k, i, 3] * bax[k, 0] + Ic[k, i, 4] * bax[k, 1] + Ic[k, i, 5] * bax[k, 2]
                else:
                    Fc[i, c] = Ic[k, i, 0] * bax[k, 0] + Ic[k, i, 1] * bax[k, 1] + Ic[k, i, 2] * bax[k, 2]
        j = k
        while j >= 0:
            jkind, jv = bi[j, 1], bi[j, 3]
            for c in range(ncol):
                if jkind == FREE:
                    for r in range(6):
                        M[jv + r, iv + c] += Fc[r, c]
                elif jkind == REVOLUTE:
                    M[jv, iv + c] += bax[j, 0] * Fc[3, c] + bax[j, 1] * Fc[4, c] + bax[j, 2] * Fc[5, c]
                else:
                    M[jv, iv + c] += bax[j, 0] * Fc[0, c] + bax[j, 1] * Fc[1, c] + bax[j, 2] * Fc[2, c]
            jp = bi[j, 0]
            if jp >= 0:
                for c in range(ncol):
                    for i in range(6):
                        Ft[i] = 0.0
                    col = Fc[:, c].copy()
                    _force_to_parent(R[j], p[j], col, Ft)
                    for i in range(6):
                        Fc[i, c] = Ft[i]
            j = jp
        if par >= 0:
            # Ic[par] += X^T Ic[k] X with X the parent -> child motion transform
            Rk, pk = R[k], p[k]
            for i in range(3):
                for jj in range(3):
                    X[i, jj] = Rk[jj, i]
                    X[3 + i, 3 + jj] = Rk[jj, i]
                    X[3 + i, jj] = 0.0
            # top-right: -R^T [p]x
            for i in range(3):
                X[i, 3] = Rk[2, i] * pk[1] - Rk[1, i] * pk[2]
                X[i, 4] = Rk[0, i] * pk[2] - Rk[2, i] * pk[0]
                X[i, 5] = Rk[1, i] * pk[0] - Rk[0, i] * pk[1]
            for i in range(6):
                for jj in range(6):
                    s = 0.0
                    for m in range(6):
                        s += Ic[k, i, m] * X[m, jj]
                    T[i, jj] = s
            for i in range(6):
                for jj in range(6):
                    s = 0.0
                    for m in range(6):
                        s += X[m, i] * T[m, jj]
                    Ic[par, i, jj] += s
    for i in range(nv):          # the loops above fill the upper triangle (ancestor rows): mirror it
        for j in range(i + 1, nv):
            M[j, i] = M[i, j]


@njit
def forward_dynamics(q, v, thrust, tau_j, K, added, out):
    """out = v_dot = M^-1 (tau + d - n); returns tau . v (input power, thrusters and joint torques)."""
    nb = K.bi.shape[0]
    nv = v.shape[0]
    R = np.empty((nb, 3, 3))
    p = np.empty((nb, 3))
    oR = np.empty((nb, 3, 3))
    M = np.empty((nv, nv))
    mask = T_ALL if added else T_ALL & ~T_ADDED
    pw = _rnea(q, v, K, mask, thrust, tau_j, R, p, oR, out)
    for i in range(nv):
        out[i] = -out[i]
    _crba(q, K, added, R, p, oR, M)
    cholesky_solve(M, out)
    return pw


@njit
def mass_matrix(q, K, added, M):
    nb = K.bi.shape[0]
    _crba(q, K, added, np.empty((nb, 3, 3)), np.empty((nb, 3)), np.empty((nb, 3, 3)), M)


@njit
def bias_terms(q, v, K, mask, thrust, tau_j, out):
    nb = K.bi.shape[0]
    return _rnea(q, v, K, mask, thrust, tau_j, np.empty((nb, 3, 3)), np.empty((nb, 3)), np.empty((nb, 3, 3)), out)


# --- integration ------------------------------------------------------------------------------------------------

@njit
def _integrate(q, xi, K, out):
    """out = q (+) xi: free flyer q exp6(xi) (quaternion kept unit), vector-space joints q + xi."""
    bi = K.bi
    for i in range(q.shape[0]):
        out[i] = q[i]
    for k in range(bi.shape[0]):
        kind, iq, iv = bi[k, 1], bi[k, 2], bi[k, 3]
        if kind != FREE:
            out[iq] = q[iq] + xi[iv]
            continue
        vx, vy, vz, wx, wy, wz = xi[iv], xi[iv + 1], xi[iv + 2], xi[iv + 3], xi[iv + 4], xi[iv + 5]
        th2 = wx * wx + wy * wy + wz * wz
        th = np.sqrt(th2)
        if th < 1e-4:
            a = 1.0 - th2 / 6.0
            b = 0.5 - th2 / 24.0
            c = 1.0 / 6.0 - th2 / 120.0
            hs = 0.5 - th2 / 48.0
            hc = 1.0 - th2 / 8.0
        else:
            a = np.sin(th) / th
            b = (1.0 - np.cos(th)) / th2
            c = (th - np.sin(th)) / (th2 * th)
            hs = np.sin(0.5 * th) / th
            hc = np.cos(0.5 * th)
        # V v = v + b w x v + c w x (w x v)
        cx, cy, cz = wy * vz - wz * vy, wz * vx - wx * vz, wx * vy - wy * vx
        ccx, ccy, ccz = wy * cz - wz * cy, wz * cx - wx * cz, wx * cy - wy * cx
        tx, ty, tz = vx + b * cx + c * ccx, vy + b * cy + c * ccy, vz + b * cz + c * ccz
        x0, y0, z0, w0 = q[iq + 3], q[iq + 4], q[iq + 5], q[iq + 6]
        Rm = np.empty((3, 3))
        _quat_to_rot(x0, y0, z0, w0, Rm)
        for i in range(3):
            out[iq + i] = q[iq + i] + Rm[i, 0] * tx + Rm[i, 1] * ty + Rm[i, 2] * tz
        # q0 * dq, dq = [hs w, hc]
        x1, y1, z1, w1 = hs * wx, hs * wy, hs * wz, hc
        nx = w0 * x1 + x0 * w1 + y0 * z1 - z0 * y1
        ny = w0 * y1 - x0 * z1 + y0 * w1 + z0 * x1
        nz = w0 * z1 + x0 * y1 - y0 * x1 + z0 * w1
        nw = w0 * w1 - x0 * x1 - y0 * y1 - z0 * z1
        nrm = np.sqrt(nx * nx + ny * ny + nz * nz + nw * nw)
        out[iq + 3], out[iq + 4], out[iq + 5], out[iq + 6] = nx / nrm, ny / nrm, nz / nrm, nw / nrm
        _ = a


@njit
def _dexpinv(xi, w, K, out):
    """w + 1/2 [xi, w] + 1/12 [xi, [xi, w]] on free-flyer blocks; w elsewhere."""
    for i in range(w.shape[0]):
        out[i] = w[i]
    bi = K.bi
    c = np.empty(6)
    cc = np.empty(6)
    for k in range(bi.shape[0]):
        if bi[k, 1] != FREE:
            continue
        iv = bi[k, 3]
        x = xi[iv:iv + 6]
        y = w[iv:iv + 6]
        _mcross(x, y, c)
        _mcross(x, c, cc)
        for i in range(6):
            out[iv + i] = y[i] + 0.5 * c[i] + cc[i] / 12.0


@njit
def _mcross(x, y, out):
    out[0] = x[4] * y[2] - x[5] * y[1] + x[1] * y[5] - x[2] * y[4]
    out[1] = x[5] * y[0] - x[3] * y[2] + x[2] * y[3] - x[0] * y[5]
    out[2] = x[3] * y[1] - x[4] * y[0] + x[0] * y[4] - x[1] * y[3]
    out[3] = x[4] * y[5] - x[5] * y[4]
    out[4] = x[5] * y[3] - x[3] * y[5]
    out[5] = x[3] * y[4] - x[4] * y[3]


@njit
def rk4_step(q, v, thr3, tj3, h, K, added, q_out, v_out):
    """One RKMK4 step; thr3/tj3: actuator outputs at s = 0, h/2, h (3 x N). Returns the input work."""
    nv = v.shape[0]
    nq = q.shape[0]
    a1, a2, a3, a4 = np.empty(nv), np.empty(nv), np.empty(nv), np.empty(nv)
    k2, k3, k4 = np.empty(nv), np.empty(nv), np.empty(nv)
    vs, xi = np.empty(nv), np.empty(nv)
    qs = np.empty(nq)
    p1 = forward_dynamics(q, v, thr3[0], tj3[0], K, added, a1)
    for i in range(nv):
        vs[i] = v[i] + 0.5 * h * a1[i]
        xi[i] = 0.5 * h * v[i]
    _integrate(q, xi, K, qs)
    p2 = forward_dynamics(qs, vs, thr3[1], tj3[1], K, added, a2)
    _dexpinv(xi, vs, K, k2)
    for i in range(nv):
        vs[i] = v[i] + 0.5 * h * a2[i]
        xi[i] = 0.5 * h * k2[i]
    _integrate(q, xi, K, qs)
    p3 = forward_dynamics(qs, vs, thr3[1], tj3[1], K, added, a3)
    _dexpinv(xi, vs, K, k3)
    for i in range(nv):
        vs[i] = v[i] + h * a3[i]
        xi[i] = h * k3[i]
    _integrate(q, xi, K, qs)
    p4 = forward_dynamics(qs, vs, thr3[2], tj3[2], K, added, a4)
    _dexpinv(xi, vs, K, k4)
    for i in range(nv):
        xi[i] = h / 6.0 * (v[i] + 2.0 * (k2[i] + k3[i]) + k4[i])
        v_out[i] = v[i] + h / 6.0 * (a1[i] + 2.0 * (a2[i] + a3[i]) + a4[i])
    _integrate(q, xi, K, q_out)
    return h / 6.0 * (p1 + 2.0 * (p2 + p3) + p4)


@njit
def plant_steps(q, v, thr, tj, thr_cmd, tj_cmd, thr_lo, thr_hi, thr_tc, tj_max, tj_tc, h, n, K, added):
    """n RKMK4 steps with the commands held (ZOH), first-order actuators with saturation (exact profiles).
    Updates q, v, thr, tj in place; returns the input work."""
    nth, nj = thr.shape[0], tj.shape[0]
    thr3 = np.empty((3, nth))
    tj3 = np.empty((3, nj))
    ft = np.empty(nth)
    jt = np.empty(nj)
    for i in range(nth):
        ft[i] = min(max(thr_cmd[i], thr_lo[i]), thr_hi[i])
    for i in range(nj):
        jt[i] = min(max(tj_cmd[i], -tj_max[i]), tj_max[i])
    qn = np.empty(q.shape[0])
    vn = np.empty(v.shape[0])
    work = 0.0
    for _ in range(n):
        for s in range(3):
            t = 0.5 * h * s
            for i in range(nth):
                e = np.exp(-t / thr_tc[i]) if thr_tc[i] > 0 else 0.0
                thr3[s, i] = ft[i] + (thr[i] - ft[i]) * e
            for i in range(nj):
                e = np.exp(-t / tj_tc[i]) if tj_tc[i] > 0 else 0.0
                tj3[s, i] = jt[i] + (tj[i] - jt[i]) * e
        work += rk4_step(q, v, thr3, tj3, h, K, added, qn, vn)
        q[:] = qn
        v[:] = vn
        thr[:] = thr3[2]
        tj[:] = tj3[2]
    return work


class KernelPlant:
    """The compiled plant of one RobotModel: state (q, v, thrust, joint torque), ``advance(cmds, n)``."""

    def __init__(self, model: RobotModel, dt: float = 0.001):
        self.model = model
        self.K = pack(model)
        self.dt = float(dt)
        self.added = bool(model.use_added_mass)
        self.q = model.neutral()
        self.v = np.zeros(model.nv)
        self.thrust = np.zeros(model.B.shape[1])
        self.joint_torque = np.zeros(len(model.joint_v))
        self.work = 0.0

    def reset(self, q, v):
        self.q = np.array(q, float)
        self.v = np.array(v, float)
        self.thrust[:] = 0.0
        self.joint_torque[:] = 0.0
        self.work = 0.0

    def advance(self, thrust_cmd, torque_cmd, n=1):
        m = self.model
        self.work += plant_steps(self.q, self.v, self.thrust, self.joint_torque,
                                 np.asarray(thrust_cmd, float), np.asarray(torque_cmd, float),
                                 m.thrust_min, m.thrust_max, m.thrust_tc, m.torque_max, m.torque_tc,
                                 self.dt, int(n), self.K, self.added)
        return self.q, self.v


def time_control_period(model: RobotModel, backend: str, substeps: int = 5, h: float = 0.001,
                        periods: int = 40, repeats: int = 3) -> float:
    """µs of wall time per control period (``substeps`` RKMK4 steps of h with the commands held)."""
    from auvms_sim.model import dynamics as D
    rng = np.random.default_rng(0)
    q0 = model.neutral()
    nth, nj = model.B.shape[1], len(model.joint_v)
    if backend == 'fast':
        plant = KernelPlant(model, h)
        plant.advance(np.zeros(nth), np.zeros(nj), 1)  # compile / load the cache
    best = float('inf')
    for _ in range(repeats):
        cmds = rng.uniform(-5, 5, (periods, nth)), rng.uniform(-1, 1, (periods, nj))
        if backend == 'fast':
            plant.reset(q0, np.zeros(model.nv))
            t0 = time.perf_counter()
            for k in range(periods):
                plant.advance(cmds[0][k], cmds[1][k], substeps)
        else:
            data = model.createData()
            q, v = q0.copy(), np.zeros(model.nv)
            thr, tj = np.zeros(nth), np.zeros(nj)
            t0 = time.perf_counter()
            for k in range(periods):
                for _ in range(substeps):
                    pt = D.actuator_profile(thr, cmds[0][k], model.thrust_min, model.thrust_max, model.thrust_tc, h)
                    pj = D.actuator_profile(tj, cmds[1][k], -model.torque_max, model.torque_max, model.torque_tc, h)
                    q, v = D.rk4_step(model, data, q, v, h, list(zip(pt, pj)))
                    thr, tj = pt[2], pj[2]
        best = min(best, time.perf_counter() - t0)
    return best / periods * 1e6


def _unused():  # keep pin imported for type users of this module
    return pin
