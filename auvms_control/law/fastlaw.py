"""The control law of ``controller.TaskSpaceController._compute_reference`` as one compiled call (numba).

Why it leaves Python: one update is ~60 operations on 2- and 5-vectors and 2x2 matrices. In NumPy each costs
~0.5 µs of call overhead for a few nanoseconds of arithmetic, so the law cannot go below ~35 µs per update
there (the whole update was ~75 µs); compiled it takes ~7 µs (the update ~22 µs with the checks around it). The NumPy method stays the reference
(the ``reference`` backend), and test_controller checks that the two give the same outputs over closed-loop
runs of every variant, estimator form, saturation and the null space.

Written out in loops over the small arrays (numba's ``@`` would need SciPy's BLAS). The operations are those of
the reference, in the same order; see controller.py for what each block means.
"""
from __future__ import annotations

import math

import numpy as np

from auvms_sim.model import fastdyn
from auvms_control.law.task_model import MDOT_STEP, _task_terms

njit = fastdyn.njit
NQ = 5

# Gain stack (``gains[k]``, 2x2 each).
G_TWO_GAMMA, G_GAMMA2, G_KC, G_KP, G_KI, G_KD, G_KO, G_LAMBDA, G_KS = range(9)
NGAINS = 9
# Law kinds (controller.KIND_*): the paper's model-based law, task-space PID, sliding mode.
KIND_MODEL, KIND_PID, KIND_SMC = range(3)
# Null-space stack (``ns[k]``, 5 each).
N_K0, N_D0, N_I0 = range(3)
# Estimator forms (estimator.FORMS order).
FORM_CORRECTED, FORM_NO_MDOT, FORM_PRINTED = range(3)


@njit
def _mv2(A, x0, x1):
    """A (2x2) @ [x0, x1] as two floats."""
    return A[0, 0] * x0 + A[0, 1] * x1, A[1, 0] * x0 + A[1, 1] * x1


@njit
def _clamp(x, lim):
    return min(max(x, -lim), lim)


@njit
def _wrap(a):
    return (a + math.pi) % (2.0 * math.pi) - math.pi


@njit
def allocate(wrench, B, pinvs, lim, f):
    """controller.allocation.ThrusterAllocation.allocate: f (4) <- forces, returns saturated?.

    pinvs[mask]: the weighted pseudo-inverse (n x 3) over the free thrusters of ``mask`` (bit i: thruster i free).
    """
    n = f.shape[0]
    for r in range(3):
        if not np.isfinite(wrench[r]):
            for i in range(n):
                f[i] = 0.0
            return True
    full = (1 << n) - 1
    worst = 0.0
    for i in range(n):
        f[i] = pinvs[full, i, 0] * wrench[0] + pinvs[full, i, 1] * wrench[1] + pinvs[full, i, 2] * wrench[2]
        worst = max(worst, abs(f[i]))
    if worst <= lim:
        return False
    fixed = np.zeros(n, np.bool_)
    f_fixed = np.zeros(n)
    rest = np.empty(3)
    for _ in range(n):
        over = False
        for i in range(n):
            if abs(f[i]) > lim and not fixed[i]:
                over = True
                fixed[i] = True
                f_fixed[i] = _clamp(f[i], lim)
        if not over:
            break
        mask = 0
        for i in range(n):
            if not fixed[i]:
                mask |= 1 << i
        for r in range(3):
            v = wrench[r]
            for i in range(n):
                v -= B[r, i] * f_fixed[i]
            rest[r] = v
        for i in range(n):
            f[i] = f_fixed[i] + pinvs[mask, i, 0] * rest[0] + pinvs[mask, i, 1] * rest[1] + pinvs[mask, i, 2] * rest[2]
    for i in range(n):
        f[i] = _clamp(f[i], lim)
    return True


@njit
def law(q, qd, mu_d, mud_d, mudd_d, dt,
        heading, integral, ns_integral, last_saturated, eta, eta_set, eta_dot, initial,
        P, gains, ns, posture, kind, has_est, uses_ns, form, smc_eta, smc_phi,
        integral_limit, ns_integral_limit, estimate_limit, max_force, max_torque, B, pinvs,
        f, tj, wrench, applied, tau_ct, tau_ct_applied, tau_hat, e, mu, new_integral, new_ns_integral,
        new_eta, new_eta_dot):
    """One update (see the module docstring): inputs, the controller's state, its constants (``constants`` of
    the controller, fixed at start), then the outputs and the new state (written, the inputs are not). Returns
    saturated? Raises ValueError at a singular task-space inertia, as the reference does."""
    M = np.empty((NQ, NQ))
    n = np.empty(NQ)
    J = np.empty((2, NQ))
    jdqd = np.empty(2)
    M_mu = np.empty((2, 2))
    N_mu = np.empty(2)
    J_bar = np.empty((NQ, 2))
    Mdot = np.zeros((2, 2))
    _task_terms(q, qd, P, MDOT_STEP, M, n, mu, J, jdqd, M_mu, N_mu, J_bar, Mdot)
    mu_dot0 = 0.0
    mu_dot1 = 0.0
    for i in range(NQ):
        mu_dot0 += J[0, i] * qd[i]
        mu_dot1 += J[1, i] * qd[i]

    # state comparator, integral with anti-windup
    e[0] = mu_d[0] - mu[0]
    e[1] = mu_d[1] - mu[1]
    ed0 = mud_d[0] - mu_dot0
    ed1 = mud_d[1] - mu_dot1
    for i in range(2):
        step = dt * e[i]
        if last_saturated and step * integral[i] > 0:
            step = 0.0
        new_integral[i] = _clamp(integral[i] + step, integral_limit)

    # estimator: advance eta, then the estimate (norm clamped)
    if has_est:
        for i in range(2):
            new_eta[i] = eta[i] + dt * eta_dot[i] if eta_set and dt > 0 else eta[i]
        pm0, pm1 = _mv2(M_mu, mu_dot0, mu_dot1)
        p0, p1 = _mv2(gains[G_KO], pm0, pm1)
        if not eta_set:
            new_eta[0] = initial[0] - p0
            new_eta[1] = initial[1] - p1
        tau_hat[0] = new_eta[0] + p0
        tau_hat[1] = new_eta[1] + p1
        norm = math.sqrt(tau_hat[0] * tau_hat[0] + tau_hat[1] * tau_hat[1])
        if norm > estimate_limit:
            for i in range(2):
                tau_hat[i] = tau_hat[i] * (estimate_limit / norm)
            new_eta[0] = tau_hat[0] - p0
            new_eta[1] = tau_hat[1] - p1
    else:
        tau_hat[0] = 0.0
        tau_hat[1] = 0.0

    a0, a1 = _mv2(gains[G_TWO_GAMMA], e[0], e[1])
    b0, b1 = _mv2(gains[G_GAMMA2], new_integral[0], new_integral[1])
    chi0 = ed0 + a0 + b0
    chi1 = ed1 + a1 + b1
    if kind == KIND_PID:
        a0, a1 = _mv2(gains[G_KP], e[0], e[1])
        b0, b1 = _mv2(gains[G_KI], new_integral[0], new_integral[1])
        c0, c1 = _mv2(gains[G_KD], ed0, ed1)
        tau_ct[0] = a0 + b0 + c0
        tau_ct[1] = a1 + b1 + c1
    elif kind == KIND_SMC:
        # s = e_dot + Lambda e; tau_ct = M_mu (mu_ddot_d + Lambda e_dot + K s + eta sat(s / phi)) + N_mu
        a0, a1 = _mv2(gains[G_LAMBDA], e[0], e[1])
        s0 = ed0 + a0
        s1 = ed1 + a1
        a0, a1 = _mv2(gains[G_LAMBDA], ed0, ed1)
        k0, k1 = _mv2(gains[G_KS], s0, s1)
        v0 = mudd_d[0] + a0 + k0 + smc_eta * min(max(s0 / smc_phi, -1.0), 1.0)
        v1 = mudd_d[1] + a1 + k1 + smc_eta * min(max(s1 / smc_phi, -1.0), 1.0)
        m0, m1 = _mv2(M_mu, v0, v1)
        tau_ct[0] = m0 + N_mu[0]
        tau_ct[1] = m1 + N_mu[1]
    else:
        a0, a1 = _mv2(gains[G_TWO_GAMMA], ed0, ed1)
        b0, b1 = _mv2(gains[G_GAMMA2], e[0], e[1])
        r0 = mudd_d[0] + a0 + b0
        r1 = mudd_d[1] + a1 + b1
        k0, k1 = _mv2(gains[G_KC], chi0, chi1)
        m0, m1 = _mv2(M_mu, r0 + k0, r1 + k1)
        tau_ct[0] = m0 - tau_hat[0] + N_mu[0]
        tau_ct[1] = m1 - tau_hat[1] + N_mu[1]

    tau = np.empty(NQ)
    for i in range(NQ):
        tau[i] = J[0, i] * tau_ct[0] + J[1, i] * tau_ct[1]
    if uses_ns:
        # q_ref = [mu_d - r(heading, posture), heading, posture]
        q_ref = np.zeros(NQ)
        q_ref[2] = heading
        q_ref[3] = posture[0]
        q_ref[4] = posture[1]
        r = np.empty(2)
        fastdyn.task_kinematics(q_ref, np.zeros(NQ), P, r, np.empty((2, NQ)), np.empty(2))
        q_ref[0] = mu_d[0] - r[0]
        q_ref[1] = mu_d[1] - r[1]
        dq = np.empty(NQ)
        for i in range(NQ):
            dq[i] = q_ref[i] - q[i]
        dq[2] = _wrap(dq[2])
        a_0 = np.empty(NQ)
        for i in range(NQ):
            step = dt * dq[i]
            if last_saturated and step * ns_integral[i] > 0:
                step = 0.0
            new_ns_integral[i] = _clamp(ns_integral[i] + step, ns_integral_limit)
            a_0[i] = ns[N_K0, i] * dq[i] - ns[N_D0, i] * qd[i] + ns[N_I0, i] * new_ns_integral[i]
        for i in range(2):
            a_0[i] += mudd_d[i] + ns[N_D0, i] * mud_d[i]
        tau_0 = np.empty(NQ)
        for i in range(NQ):
            v = 0.0
            for j in range(NQ):
                v += M[i, j] * a_0[j]
            tau_0[i] = v + n[i]
        # tau += tau_0 - J^T (J_bar^T tau_0)
        jb0 = 0.0
        jb1 = 0.0
        for i in range(NQ):
            jb0 += J_bar[i, 0] * tau_0[i]
            jb1 += J_bar[i, 1] * tau_0[i]
        for i in range(NQ):
            tau[i] = tau[i] + tau_0[i] - (J[0, i] * jb0 + J[1, i] * jb1)

    # actuator side
    c, s = math.cos(q[2]), math.sin(q[2])
    wrench[0] = c * tau[0] + s * tau[1]
    wrench[1] = -s * tau[0] + c * tau[1]
    wrench[2] = tau[2]
    sat = allocate(wrench, B, pinvs, max_force, f)
    for i in range(2):
        tj[i] = _clamp(tau[3 + i], max_torque)
        if abs(tau[3 + i]) > max_torque:
            sat = True
    for r in range(3):
        v = 0.0
        for i in range(f.shape[0]):
            v += B[r, i] * f[i]
        applied[r] = v
    X, Y = applied[0], applied[1]
    tau_applied = np.empty(NQ)
    tau_applied[0] = c * X - s * Y
    tau_applied[1] = s * X + c * Y
    tau_applied[2] = applied[2]
    tau_applied[3] = tj[0]
    tau_applied[4] = tj[1]
    for k in range(2):
        v = 0.0
        for i in range(NQ):
            v += J_bar[i, k] * tau_applied[i]
        tau_ct_applied[k] = v

    # estimator rate from the force applied in this period
    if has_est:
        md0, md1 = _mv2(Mdot, mu_dot0, mu_dot1)
        ko = gains[G_KO]
        if form == FORM_PRINTED:
            w0 = tau_ct_applied[0] - N_mu[0]
            w1 = tau_ct_applied[1] - N_mu[1]
            sign = 1.0
        elif form == FORM_NO_MDOT:
            w0 = tau_ct_applied[0] - N_mu[0] + tau_hat[0]
            w1 = tau_ct_applied[1] - N_mu[1] + tau_hat[1]
            sign = -1.0
        else:
            w0 = tau_ct_applied[0] - N_mu[0] + md0 + tau_hat[0]
            w1 = tau_ct_applied[1] - N_mu[1] + md1 + tau_hat[1]
            sign = -1.0
        k0, k1 = _mv2(ko, w0, w1)
        new_eta_dot[0] = -k0 + sign * chi0
        new_eta_dot[1] = -k1 + sign * chi1
    return sat
