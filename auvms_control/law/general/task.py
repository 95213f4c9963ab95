"""The controller's model of any vehicle-manipulator and its task-space terms (the general ``task_model``).

The model is an ``auvms_sim.model.dynamics.RobotModel`` built from the same URDF + YAML as the plant with
``controller_model(desc, factor)``: every inertial and hydrodynamic parameter times ``factor`` (the paper's 80 %),
as ``auvms_sim.common.params.ModelParams.scaled`` does for the planar robot:

* link masses and rotational inertias (Pinocchio's ``model.inertias``; centres of mass kept) and the joints'
  armature;
* the hulls' 6x6 added mass, linear and quadratic damping;
* the fluid density (so the cylinders' strip added mass, their cross-flow drag and every buoyancy force) and
  the cylinders' drag coefficient (so cross-flow drag is factor^2, exactly as the planar ``scaled`` does);
* geometry (joint placements, thrusters, centres of buoyancy, volumes) is kept: the controller knows where its
  arm and thrusters are. Joint friction, the current and the constant disturbance are unknown to it (zeroed).

Task: mu = the end-effector frame's world position, its first ``m`` components: m = 2 (x, y) on a planar root,
3 on a free flyer or a fixed base. With the LOCAL_WORLD_ALIGNED linear Jacobian J (m x nv: the free flyer's v is
its body twist) and J_dot v the classical drift acceleration (``dynamics.end_effector_kinematics``):

    M_mu = (J M^-1 J^T)^-1,   N_mu = M_mu (J M^-1 n - J_dot v),   J_bar = M^-1 J^T M_mu,
    dM_mu/dt = [M_mu(q (+) h v) - M_mu(q (+) -h v)] / 2h                (q (+) xi = pinocchio.integrate)

n = C v + D v + g + tau_f of the model (no inputs, no disturbance). These are the planar ``task_model``'s
formulas operation for operation, so on the planar robot the two agree to rounding (test_general_law).

Backends: ``reference`` is Pinocchio + NumPy (``dynamics``, ``pinocchio.integrate``), the definition. ``fast`` is
one compiled call (``_task_terms``): M and n from the kernel (``auvms_sim.model.kernel``), mu, J, J_dot v, J_v
and q (+) xi from ``auvms_sim.model.kinematics``, and the algebra above written out (a Cholesky factor of M, a
pivoted m x m inverse). test_kinematics_kernel checks the two backends against each other.

``python -m auvms_control.law.general.task``: µs per ``GeneralLaw.update`` on both robots, the fast backend with
its kinematics compiled and from Pinocchio (before ``kinematics.py``), and the planar compiled law.
"""
from __future__ import annotations

import dataclasses
import time

import numpy as np
import pinocchio as pin

from auvms_sim.model import dynamics as D
from auvms_sim.model import kernel as Kn
from auvms_sim.model import kinematics as Kin
from auvms_sim.model.description import RobotDescription
from auvms_sim.model.linalg import cholesky_factor, factor_solve

MDOT_STEP = 1e-4  # s: q (+) +-h v, as the planar task model
N_MASK = Kn.T_RIGID | Kn.T_ADDED | Kn.T_DAMP | Kn.T_RESTORE | Kn.T_FRICTION  # n(q, v): no input, no disturbance
LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


def task_dim(root: str) -> int:
    """m: 2 on the planar root (x, y), 3 otherwise."""
    return 2 if root == 'planar' else 3


def scaled_description(desc: RobotDescription, factor: float) -> RobotDescription:
    """The description part of the controller's model (the link inertias are scaled in ``controller_model``)."""
    f = float(factor)
    bodies = tuple(dataclasses.replace(
        b, added_mass=f * np.asarray(b.added_mass), linear_damping=f * np.asarray(b.linear_damping),
        quadratic_damping=f * np.asarray(b.quadratic_damping),
        cylinder=None if b.cylinder is None else dataclasses.replace(
            b.cylinder, drag_coefficient=f * b.cylinder.drag_coefficient)) for b in desc.bodies)
    joints = tuple(dataclasses.replace(j, armature=f * j.armature, coulomb_friction=0.0, viscous_friction=0.0)
                   for j in desc.joints)
    env = dataclasses.replace(desc.environment, fluid_density=f * desc.environment.fluid_density,
                              current=np.zeros(3), vehicle_wrench=np.zeros(6),
                              joint_torques=np.zeros(len(desc.joints)), friction=False)
    return dataclasses.replace(desc, bodies=bodies, joints=joints, environment=env)


def controller_model(desc: RobotDescription, factor: float = 0.8) -> D.RobotModel:
    """The controller's RobotModel: ``desc`` with every inertial and hydrodynamic parameter times ``factor``."""
    model = D.RobotModel(scaled_description(desc, factor))
    pm = model.pin
    for j in range(1, pm.njoints):
        I = pm.inertias[j]
        pm.inertias[j] = pin.Inertia(factor * float(I.mass), I.lever.copy(), factor * I.inertia.copy())
    return model


class TaskModel:
    """``evaluate(q, v)`` -> dict(M, n, mu, J, jdqd, mu_dot, M_mu, N_mu, J_bar, Mdot, Jv) of one RobotModel.

    ``compiled`` (True on the fast backend): evaluate, kinematics, end_effector and integrate in numba. Set it to
    False for the fast backend as it was before ``auvms_sim.model.kinematics`` (kernel M and n, the kinematics
    from Pinocchio), which the timing in ``main`` compares against.
    """

    def __init__(self, model: D.RobotModel, backend: str = 'fast'):
        if backend not in ('fast', 'reference'):
            raise ValueError(f"backend must be 'fast' or 'reference', got {backend!r}")
        self.model = model
        self.data = model.createData()
        self.fast = self.compiled = backend == 'fast'
        self.m = task_dim(model.root)
        self.nv = model.nv
        self.root_nv = model.root_nv
        if self.fast:
            self.K = Kn.pack(model)
            self.F = Kin.pack_frames(model, self.K)
            self.added = bool(model.use_added_mass)
            self.mask = N_MASK if self.added else N_MASK & ~Kn.T_ADDED
            self._no_thrust = np.zeros(model.B.shape[1])
            self._no_torque = np.zeros(len(model.joint_v))

    # --- the model's terms -------------------------------------------------------------------------------------
    def mass_matrix(self, q) -> np.ndarray:
        if self.fast:
            M = np.empty((self.nv, self.nv))
            Kn.mass_matrix(q, self.K, self.added, M)
            return M
        return D.mass_matrix(self.model, self.data, q)

    def mass_bias(self, q, v):
        if self.fast:
            n = np.empty(self.nv)
            Kn.bias_terms(q, v, self.K, self.mask, self._no_thrust, self._no_torque, n)
            return self.mass_matrix(q), n
        return D.mass_matrix(self.model, self.data, q), D.bias(self.model, self.data, q, v)

    def kinematics(self, q, v):
        """(mu, J, J_dot v, J_v): the task (first m components) and the vehicle Jacobian (6 x nv; None if fixed)."""
        k = self.m
        if self.compiled:
            q, v = np.ascontiguousarray(q, float), np.ascontiguousarray(v, float)
            mu, J, jdv, Jv = np.empty(k), np.empty((k, self.nv)), np.empty(k), np.empty((6, self.nv))
            Kin.kinematics(q, v, self.K, self.F, k, mu, J, jdv, Jv)
            return mu, J, jdv, (Jv if self.model.root != 'fixed' else None)
        m, d = self.model, self.data
        mu, J, jdv = D.end_effector_kinematics(m, d, q, v)
        Jv = D.vehicle_jacobian(m, d) if m.root != 'fixed' else None
        return mu[:k].copy(), J[:k].copy(), jdv[:k].copy(), Jv

    def end_effector(self, q) -> np.ndarray:
        if self.compiled:
            mu = np.empty(self.m)
            Kin.end_effector(np.ascontiguousarray(q, float), self.K, self.F, self.m, mu)
            return mu
        return D.end_effector(self.model, self.data, q)[:self.m].copy()

    def integrate(self, q, xi) -> np.ndarray:
        if self.compiled:
            out = np.empty(self.model.nq)
            Kin.integrate(np.ascontiguousarray(q, float), np.ascontiguousarray(xi, float), self.K, out)
            return out
        return pin.integrate(self.model.pin, q, xi)

    def _inertia(self, q) -> np.ndarray:
        """M_mu(q) (the planar task model's ``_inertia``: M at rest, the Jacobian, no symmetrization)."""
        M = self.mass_matrix(q)
        J = pin.computeFrameJacobian(self.model.pin, self.data.pin, q, self.model.ee_frame, LWA)[:self.m]
        return np.linalg.inv(J @ np.linalg.solve(M, J.T))

    def evaluate(self, q, v, with_mdot: bool = True) -> dict:
        q = np.ascontiguousarray(q, float)
        v = np.ascontiguousarray(v, float)
        if self.compiled:
            nv, m = self.nv, self.m
            o = dict(M=np.empty((nv, nv)), n=np.empty(nv), mu=np.empty(m), J=np.empty((m, nv)), jdqd=np.empty(m),
                     M_mu=np.empty((m, m)), N_mu=np.empty(m), J_bar=np.empty((nv, m)), Mdot=np.zeros((m, m)),
                     Jv=np.empty((6, nv)), mu_dot=np.empty(m))
            _task_terms(q, v, self.K, self.F, m, self.mask, self.added, MDOT_STEP if with_mdot else 0.0,
                        self._no_thrust, self._no_torque, o['M'], o['n'], o['mu'], o['J'], o['jdqd'], o['M_mu'],
                        o['N_mu'], o['J_bar'], o['Mdot'], o['Jv'], o['mu_dot'])
            if self.model.root == 'fixed':
                o['Jv'] = None
            return o
        M, n = self.mass_bias(q, v)
        mu, J, jdqd, Jv = self.kinematics(q, v)
        X = np.linalg.solve(M, J.T)              # M^-1 J^T
        M_mu = np.linalg.inv(J @ X)
        M_mu = 0.5 * (M_mu + M_mu.T)
        if with_mdot:
            h = MDOT_STEP
            Mdot = (self._inertia(self.integrate(q, h * v)) - self._inertia(self.integrate(q, -h * v))) / (2 * h)
        else:
            Mdot = np.zeros((self.m, self.m))
        return dict(M=M, n=n, mu=mu, J=J, jdqd=jdqd, M_mu=M_mu, N_mu=M_mu @ (X.T @ n - jdqd), J_bar=X @ M_mu,
                    Mdot=Mdot, Jv=Jv, mu_dot=J @ v)


# --- the compiled path (loops written out: numba's np.linalg needs SciPy's LAPACK, which is not a dependency) ----

@Kn.njit
def _inverse(A, out):
    """out = A^-1 (m x m) by Gauss-Jordan with partial pivoting; ValueError if singular (as LinAlgError)."""
    m = A.shape[0]
    W = A.copy()
    for i in range(m):
        for j in range(m):
            out[i, j] = 1.0 if i == j else 0.0
    for c in range(m):
        r = c
        for i in range(c + 1, m):
            if abs(W[i, c]) > abs(W[r, c]):
                r = i
        piv = W[r, c]
        if not abs(piv) > 0.0:   # also NaN
            raise ValueError('task-space inertia is singular (the arm is at a singular posture)')
        if r != c:
            for j in range(m):
                W[c, j], W[r, j] = W[r, j], W[c, j]
                out[c, j], out[r, j] = out[r, j], out[c, j]
        for j in range(m):
            W[c, j] /= piv
            out[c, j] /= piv
        for i in range(m):
            if i != c:
                f = W[i, c]
                if f != 0.0:
                    for j in range(m):
                        W[i, j] -= f * W[c, j]
                        out[i, j] -= f * out[c, j]


@Kn.njit
def _inertia_of(M, J, L, X, M_mu):
    """X = M^-1 J^T (one Cholesky factor L of M, m solves), M_mu = (J X)^-1, not symmetrized."""
    m, nv = J.shape
    L[:, :] = M
    cholesky_factor(L)
    col = np.empty(nv)
    for c in range(m):
        col[:] = J[c]
        factor_solve(L, col)
        X[:, c] = col
    A = np.empty((m, m))
    for r in range(m):
        for c in range(m):
            s = 0.0
            for i in range(nv):
                s += J[r, i] * X[i, c]
            A[r, c] = s
    _inverse(A, M_mu)


@Kn.njit
def _task_terms(q, v, K, F, m, mask, added, h, thrust, tau_j, M, n, mu, J, jdqd, M_mu, N_mu, J_bar, Mdot, Jv,
                mu_dot):
    """TaskModel.evaluate in one call (h = 0: no dM_mu/dt); the module docstring's formulas."""
    nv, nq, nb = v.shape[0], q.shape[0], K.bi.shape[0]
    Kn.bias_terms(q, v, K, mask, thrust, tau_j, n)
    Kn.mass_matrix(q, K, added, M)
    R, p, oR = np.empty((nb, 3, 3)), np.empty((nb, 3)), np.empty((nb, 3, 3))
    op, V, A = np.empty((nb, 3)), np.empty((nb, 6)), np.empty((nb, 6))
    Kin._kinematics(q, v, K, F, m, 2, mu, J, jdqd, Jv, R, p, oR, op, V, A)
    X, L = np.empty((nv, m)), np.empty((nv, nv))
    W = np.empty((m, m))
    _inertia_of(M, J, L, X, W)
    for r in range(m):
        for c in range(m):
            M_mu[r, c] = 0.5 * (W[r, c] + W[c, r])
    y = np.empty(m)             # X^T n - J_dot v
    for c in range(m):
        s = 0.0
        for i in range(nv):
            s += X[i, c] * n[i]
        y[c] = s - jdqd[c]
    for r in range(m):
        s = 0.0
        for c in range(m):
            s += M_mu[r, c] * y[c]
        N_mu[r] = s
        s = 0.0
        for i in range(nv):
            s += J[r, i] * v[i]
        mu_dot[r] = s
    for i in range(nv):
        for c in range(m):
            s = 0.0
            for k in range(m):
                s += X[i, k] * M_mu[k, c]
            J_bar[i, c] = s
    if h > 0.0:
        # dM_mu/dt = [M_mu(q (+) h v) - M_mu(q (+) -h v)] / 2h, M at rest and J only (level 1)
        xi, qs = np.empty(nv), np.empty(nq)
        Ms, Js, zero = np.empty((nv, nv)), np.empty((m, nv)), np.zeros(nv)
        mus, dum, Jvs = np.empty(m), np.empty(m), np.empty((6, nv))
        Wp, Wm = np.empty((m, m)), np.empty((m, m))
        for sgn in (1.0, -1.0):
            for i in range(nv):
                xi[i] = sgn * h * v[i]
            Kin.integrate(q, xi, K, qs)
            Kn.mass_matrix(qs, K, added, Ms)
            Kin._kinematics(qs, zero, K, F, m, 1, mus, Js, dum, Jvs, R, p, oR, op, V, A)
            _inertia_of(Ms, Js, L, X, Wp if sgn > 0 else Wm)
        for r in range(m):
            for c in range(m):
                Mdot[r, c] = (Wp[r, c] - Wm[r, c]) / (2.0 * h)


# --- timing ----------------------------------------------------------------------------------------------------

def _timed(calls, repeats: int) -> list:
    """Best-of-``repeats`` µs per call of each (setup, run) in ``calls`` (run: one pass over the same states,
    returning its number of calls), interleaved so that the machine's load falls on all of them alike."""
    best = [float('inf')] * len(calls)
    for _ in range(repeats):
        for i, (setup, run) in enumerate(calls):
            setup()
            t0 = time.perf_counter()
            n = run()
            best[i] = min(best[i], (time.perf_counter() - t0) / n * 1e6)
    return best


def time_update(law, q0, n: int = 200, repeats: int = 20, seed: int = 0, planar=None) -> dict:
    """µs per ``law.update`` (and per ``law.task.evaluate``) over n states around q0 (q0 (+) N(0, 0.05), v ~
    N(0, 0.1), mu_d 1 cm off), each pass from ``reset(q0)`` so that every pass does the same work: the fast
    backend with the kinematics compiled ('after') and from Pinocchio ('before'); ``planar``, a
    ``TaskSpaceController`` on the same states, gives 'planar_compiled'."""
    model, task = law.model, law.task
    rng = np.random.default_rng(seed)
    qs = [pin.integrate(model.pin, q0, rng.normal(0.0, 0.05, model.nv)) for _ in range(n)]
    vs = [rng.normal(0.0, 0.1, model.nv) for _ in range(n)]
    mu0 = task.end_effector(q0)
    mus = [mu0 + rng.normal(0.0, 0.01, law.m) for _ in range(n)]
    z = np.zeros(law.m)

    def updates(ctrl):
        def run():
            for k, (q, v, mu_d) in enumerate(zip(qs, vs, mus)):
                ctrl.update(0.005 * k, q, v, mu_d, z, z)
            return n
        return run

    def evaluations():
        for q, v in zip(qs, vs):
            task.evaluate(q, v)
        return n

    def setup(ctrl, compiled):
        def run():
            task.compiled = compiled
            ctrl.reset(q0, 1)
        return run

    calls = [(setup(law, True), updates(law)), (setup(law, False), updates(law)),
             (setup(law, True), evaluations), (setup(law, False), evaluations)]
    if planar is not None:
        calls.append((setup(planar, True), updates(planar)))
    for s, f in calls:                    # compile / load the caches
        s()
        f()
    t = _timed(calls, repeats)
    task.compiled = True
    law.reset(q0, 1)
    out = dict(update_after=t[0], update_before=t[1], evaluate_after=t[2], evaluate_before=t[3])
    if planar is not None:
        out['planar_compiled'] = t[4]
    return out


def main(argv=None) -> int:
    """``python -m auvms_control.law.general.task [--states N] [--repeats R]``: the table of docs/robot_model.md
    ("Speed"): µs per GeneralLaw.update on both robots, fast backend before/after, and the planar compiled law."""
    import argparse
    import os

    import yaml

    from auvms_control.law.controller import TaskSpaceController, controller_params
    from auvms_control.law.general.law import GeneralLaw, law_params, planar_law
    from auvms_sim.common.params import config_dir, plant_params
    from auvms_sim.model.description import load_description

    ap = argparse.ArgumentParser(prog='python -m auvms_control.law.general.task')
    ap.add_argument('--states', type=int, default=200)
    ap.add_argument('--repeats', type=int, default=20)
    a = ap.parse_args(argv)
    cfg = config_dir()
    pp, cp = plant_params(), controller_params()
    q0 = np.array(pp.initial.q, float)
    planar = planar_law(cp, pp, os.path.join(cfg, 'auvms_planar.urdf'), 'fast')
    compiled = TaskSpaceController(cp, pp, backend='fast')
    compiled.reset(q0, pp.simulation.seed)
    rows = [('planar (nv 5)', cp.variant, time_update(planar, q0, a.states, a.repeats, planar=compiled))]
    with open(os.path.join(cfg, 'scenarios', 'bluerov2_circle.yaml'), encoding='utf-8') as fh:
        scn = yaml.safe_load(fh)
    lp = law_params(scn['controller'])
    desc = load_description(os.path.join(cfg, 'bluerov2_heavy_arm.yaml'))
    init = scn['initial']
    model = D.RobotModel(desc)
    q0 = model.neutral()
    q0[:3] = init['position']
    q0[3:7] = pin.Quaternion(pin.rpy.rpyToMatrix(*init['rpy'])).coeffs()
    q0[7:] = init['joints']
    rov = GeneralLaw(lp, desc, 'fast', q0=q0, seed=1)
    rows.append(('BlueROV2 + arm (nv 10)', lp.variant, time_update(rov, q0, a.states, a.repeats)))
    print(f'µs per call, best of {a.repeats} passes over {a.states} states')
    print('| robot | variant | update, before | update, after | before / after | evaluate, before | '
          'evaluate, after | planar compiled law |')
    print('|---|---|---|---|---|---|---|---|')
    for name, variant, r in rows:
        pc = f"{r['planar_compiled']:.0f}" if 'planar_compiled' in r else '–'
        print(f"| {name} | `{variant}` | {r['update_before']:.0f} | {r['update_after']:.0f} | "
              f"{r['update_before'] / r['update_after']:.2f} | {r['evaluate_before']:.0f} | "
              f"{r['evaluate_after']:.1f} | {pc} |")
    return 0


if __name__ == '__main__':
    from auvms_control.law.general.task import main as _main   # the package's copy, not __main__'s
    raise SystemExit(_main())
