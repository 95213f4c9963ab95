"""The controller's task-space model: what the model-based block of the paper's Fig. 2 needs at (q, q_dot).

From the controller's own AUVMSModel (M, n, and the end-effector kinematics mu, J, J_dot q_dot):

    M_mu = (J M^-1 J^T)^-1,   N_mu = M_mu (J M^-1 n - J_dot q_dot),   J_bar = M^-1 J^T M_mu,
    dM_mu/dt = [M_mu(q + h q_dot) - M_mu(q - h q_dot)] / 2h   (directional derivative along the measured rates).

Two implementations of the same formulas: ``reference`` (NumPy over the model's Pinocchio methods) and
``fast`` (one compiled call over ``auvms_sim.model.fastdyn``, the kernel the plant integrates with). The fast path
exists for speed alone (the control update is the hot spot of the closed loop); test_controller checks that
both give the same numbers.
"""
from __future__ import annotations

import numpy as np

from auvms_sim.model import fastdyn
from auvms_sim.model.linalg import cholesky_solve
from auvms_sim.model.planar import NQ, AUVMSModel

njit = fastdyn.njit
MDOT_STEP = 1e-4  # s: q +- h q_dot


class ModelTerms:
    """M(q), n(q, q_dot), mu, J, J_dot q_dot of one ``AUVMSModel``, by backend (fresh arrays each call)."""

    def __init__(self, model: AUVMSModel, backend: str = 'fast'):
        self.model = model
        self.fast = backend == 'fast'
        self.P = fastdyn.pack(model)

    def mass_bias(self, q, qd):
        if self.fast:
            M, n = np.empty((NQ, NQ)), np.empty(NQ)
            fastdyn.mass_and_bias(q, qd, self.P, M, n)
            return M, n
        return self.model.mass_matrix(q), self.model.bias(q, qd)

    def kinematics(self, q, qd):
        if self.fast:
            mu, J, jdqd = np.empty(2), np.empty((2, NQ)), np.empty(2)
            fastdyn.task_kinematics(q, qd, self.P, mu, J, jdqd)
            return mu, J, jdqd
        return self.model.task_kinematics(q, qd)


class TaskModel:
    """``evaluate(q, qd)`` -> dict(M, n, mu, J, jdqd, mu_dot, M_mu, N_mu, J_bar, Mdot)."""

    def __init__(self, model: AUVMSModel, backend: str = 'fast'):
        self.terms = ModelTerms(model, backend)

    def evaluate(self, q, qd, with_mdot: bool = True) -> dict:
        q = np.ascontiguousarray(q, float)
        qd = np.ascontiguousarray(qd, float)
        if self.terms.fast:
            o = dict(M=np.empty((NQ, NQ)), n=np.empty(NQ), mu=np.empty(2), J=np.empty((2, NQ)), jdqd=np.empty(2),
                     M_mu=np.empty((2, 2)), N_mu=np.empty(2), J_bar=np.empty((NQ, 2)), Mdot=np.zeros((2, 2)))
            _task_terms(q, qd, self.terms.P, MDOT_STEP if with_mdot else 0.0, o['M'], o['n'], o['mu'], o['J'],
                        o['jdqd'], o['M_mu'], o['N_mu'], o['J_bar'], o['Mdot'])
        else:
            o = self._reference(q, qd, with_mdot)
        o['mu_dot'] = o['J'] @ qd
        return o

    def _inertia(self, q):
        M, _ = self.terms.mass_bias(q, np.zeros(NQ))
        J = self.terms.kinematics(q, np.zeros(NQ))[1]
        return np.linalg.inv(J @ np.linalg.solve(M, J.T))

    def _reference(self, q, qd, with_mdot):
        M, n = self.terms.mass_bias(q, qd)
        mu, J, jdqd = self.terms.kinematics(q, qd)
        X = np.linalg.solve(M, J.T)              # M^-1 J^T
        M_mu = np.linalg.inv(J @ X)
        M_mu = 0.5 * (M_mu + M_mu.T)
        h = MDOT_STEP
        Mdot = (self._inertia(q + h * qd) - self._inertia(q - h * qd)) / (2 * h) if with_mdot else np.zeros((2, 2))
        return dict(M=M, n=n, mu=mu, J=J, jdqd=jdqd, M_mu=M_mu, N_mu=M_mu @ (X.T @ n - jdqd), J_bar=X @ M_mu,
                    Mdot=Mdot)


# --- the compiled path (loops written out: numba's np.linalg and np.dot would need SciPy's LAPACK/BLAS) -------

@njit
def _inertia_terms(q, qd, P, M, n, mu, J, jdqd, X, M_mu):
    """M, n, mu, J, J_dot q_dot at (q, q_dot); X = M^-1 J^T; M_mu = (J X)^-1 (symmetrized)."""
    fastdyn.mass_and_bias(q, qd, P, M, n)
    fastdyn.task_kinematics(q, qd, P, mu, J, jdqd)
    for c in range(2):
        Mc = M.copy()
        b = J[c].copy()
        cholesky_solve(Mc, b)
        for i in range(NQ):
            X[i, c] = b[i]
    a = b_ = d = 0.0
    for i in range(NQ):
        a += J[0, i] * X[i, 0]
        b_ += 0.5 * (J[0, i] * X[i, 1] + J[1, i] * X[i, 0])
        d += J[1, i] * X[i, 1]
    det = a * d - b_ * b_
    if not det > 0.0:
        raise ValueError('task-space inertia is singular (the arm is at a singular posture)')
    M_mu[0, 0], M_mu[0, 1], M_mu[1, 0], M_mu[1, 1] = d / det, -b_ / det, -b_ / det, a / det


@njit
def _task_terms(q, qd, P, h, M, n, mu, J, jdqd, M_mu, N_mu, J_bar, Mdot):
    X = np.empty((NQ, 2))
    _inertia_terms(q, qd, P, M, n, mu, J, jdqd, X, M_mu)
    r0 = -jdqd[0]
    r1 = -jdqd[1]
    for i in range(NQ):
        r0 += X[i, 0] * n[i]
        r1 += X[i, 1] * n[i]
    N_mu[0] = M_mu[0, 0] * r0 + M_mu[0, 1] * r1
    N_mu[1] = M_mu[1, 0] * r0 + M_mu[1, 1] * r1
    for i in range(NQ):
        for c in range(2):
            J_bar[i, c] = X[i, 0] * M_mu[0, c] + X[i, 1] * M_mu[1, c]
    if h > 0.0:
        zero = np.zeros(NQ)
        Mw, nw, muw, Jw, jw, Xw = np.empty((NQ, NQ)), np.empty(NQ), np.empty(2), np.empty((2, NQ)), np.empty(2), \
            np.empty((NQ, 2))
        Mp, Mm = np.empty((2, 2)), np.empty((2, 2))
        _inertia_terms(q + h * qd, zero, P, Mw, nw, muw, Jw, jw, Xw, Mp)
        _inertia_terms(q - h * qd, zero, P, Mw, nw, muw, Jw, jw, Xw, Mm)
        for r in range(2):
            for c in range(2):
                Mdot[r, c] = (Mp[r, c] - Mm[r, c]) / (2.0 * h)
