"""Physics of the AUVMS model (auvms_sim.model.planar) and refusal of bad parameters (auvms_sim.common.params).

Every test asserts a figure; the figure reached on the reference machine is in the comment next to it.
"""
import copy
import dataclasses
import math

import numpy as np
import pinocchio as pin
import pytest

from auvms_sim.model.planar import AUVMSModel
from auvms_sim.common.params import ModelParams, ParamError, load_yaml, plant_params, resolve_config

RNG_SEED = 20150707


def paper_model(current=(0.2, 0.1), **env) -> AUVMSModel:
    """The true model of the paper scenario (config/auvms.yaml), environment fields overridden."""
    p = plant_params().model
    e = dataclasses.replace(p.environment, current=list(current), **env)
    return AUVMSModel(dataclasses.replace(p, environment=e))


def random_states(rng, n):
    for _ in range(n):
        q = np.concatenate([rng.uniform(-5, 5, 2), rng.uniform(-np.pi, np.pi, 3)])
        qd = rng.normal(0.0, [0.8, 0.8, 0.6, 1.5, 2.0])
        yield q, qd


# --- an independent fluid kinetic energy -----------------------------------------------------------------------
class StripTheoryEnergy:
    """T_A = 1/2 nu_r^T M_A nu_r (hull, Fossen) + 1/2 sum_i m'_i int_0^L_i w_i(s)^2 ds (links, strip theory).

    Built only from the parameters and Pinocchio's frame velocities, not from the model's added-mass code:
    w_i(s) is the transverse velocity relative to the water of the point at distance s along link i,
    w_i(s) = (v_Oi - V_c) . n_i + omega_i s, and Simpson's rule integrates the quadratic w^2 exactly.
    """

    def __init__(self, model: AUVMSModel):
        p = model.params
        self.pm = model.pin_model
        self.data = self.pm.createData()
        self.frames = [self.pm.getFrameId('link1'), self.pm.getFrameId('link2')]
        self.hull = np.array(p.vehicle.added_mass, float)
        rho = p.environment.fluid_density
        self.m_prime = [rho * math.pi * r**2 for r in p.arm.link_radii]
        self.L = list(p.arm.link_lengths)
        self.Vc = np.array(p.environment.current, float)

    def __call__(self, q, qd) -> float:
        c, s = math.cos(q[2]), math.sin(q[2])
        vr = qd[:2] - self.Vc
        nu_r = np.array([c * vr[0] + s * vr[1], -s * vr[0] + c * vr[1], qd[2]])
        T = 0.5 * float(nu_r @ (self.hull * nu_r))
        pin.forwardKinematics(self.pm, self.data, q, qd)
        pin.updateFramePlacements(self.pm, self.data)
        for fid, mp, L in zip(self.frames, self.m_prime, self.L):
            n = self.data.oMf[fid].rotation[:2, 1]  # link normal (the link runs along the frame's x axis)
            v = pin.getFrameVelocity(self.pm, self.data, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
            w0 = float((v.linear[:2] - self.Vc) @ n)
            om = float(v.angular[2])
            w = np.array([w0, w0 + om * L / 2, w0 + om * L])
            T += 0.5 * mp * L / 6.0 * float(w[0]**2 + 4 * w[1]**2 + w[2]**2)
        return T


def lagrange_force(T, q, qd, h=1e-5):
    """d/dt(dT/dqd) - dT/dq at q_ddot = 0, by finite differences of the scalar T(q, qd).

    T is quadratic in qd, so the central difference in qd with a unit step is exact; the q derivatives are
    central differences (error O(h^2)). The time derivative at q_ddot = 0 is the derivative along q + eps qd.
    """
    n = len(q)
    eye = np.eye(n)

    def grad_qd(qq):
        return np.array([(T(qq, qd + eye[k]) - T(qq, qd - eye[k])) / 2.0 for k in range(n)])

    ddt = (grad_qd(q + h * qd) - grad_qd(q - h * qd)) / (2 * h)
    dq = np.array([(T(q + h * eye[k], qd) - T(q - h * eye[k], qd)) / (2 * h) for k in range(n)])
    return ddt - dq


# --- mass matrix ---------------------------------------------------------------------------------------------
def test_mass_matrix_symmetric_positive_definite():
    model = paper_model()
    rng = np.random.default_rng(RNG_SEED)
    min_eig, max_asym, max_asym_ma = np.inf, 0.0, 0.0
    for q, _ in random_states(rng, 250):
        M = model.mass_matrix(q)
        MA = model.added_mass_matrix(q)
        assert np.all(np.isfinite(M))
        max_asym = max(max_asym, np.abs(M - M.T).max())
        max_asym_ma = max(max_asym_ma, np.abs(MA - MA.T).max())
        min_eig = min(min_eig, np.linalg.eigvalsh(M).min())
        # The added mass only adds inertia: M_A is positive semi-definite.
        assert np.linalg.eigvalsh(MA).min() > -1e-12
    assert max_asym < 1e-12, max_asym       # reached: 7e-15
    assert max_asym_ma < 1e-12, max_asym_ma
    # Strictly positive with margin: the smallest eigenvalue is set by the arm's inertia (reached: 0.0164).
    assert min_eig > 1e-2, min_eig


def test_added_mass_matrix_is_the_strip_theory_energy():
    """fluid_kinetic_energy (from M_A(q)) equals the independently integrated T_A for any q, qd, V_c."""
    model = paper_model()
    T_ind = StripTheoryEnergy(model)
    rng = np.random.default_rng(RNG_SEED + 1)
    worst = 0.0
    for q, qd in random_states(rng, 200):
        Ta, Tb = model.fluid_kinetic_energy(q, qd), T_ind(q, qd)
        worst = max(worst, abs(Ta - Tb) / Tb)
    assert worst < 1e-12, worst  # reached: 7e-16 (exact up to round-off)


def test_added_mass_bias_is_lagrange_on_fluid_energy():
    """added_mass_bias = d/dt(dT_A/dqd) - dT_A/dq (q_ddot = 0), T_A independent and differentiated numerically.

    With and without current (T_A is in the velocity relative to the water). This proves C_A(nu_r) of the hull
    and the strip-theory link terms together.
    """
    for current in ((0.2, 0.1), (0.0, 0.0)):
        model = paper_model(current=current)
        T_ind = StripTheoryEnergy(model)
        rng = np.random.default_rng(RNG_SEED + 2)
        worst = 0.0
        for q, qd in random_states(rng, 60):
            F_model = model.added_mass_bias(q, qd)
            F_num = lagrange_force(T_ind, q, qd)
            worst = max(worst, np.linalg.norm(F_model - F_num) / np.linalg.norm(F_num))
        assert worst < 1e-6, (current, worst)  # reached: 1e-9 (finite-difference error)


def test_rigid_bias_is_lagrange_on_rigid_energy():
    """Same check for Pinocchio's C_RB q_dot against T_RB = 1/2 qd^T M_RB qd (the rigid body has no x, y in T)."""
    model = paper_model(hydrodynamics=False)
    rng = np.random.default_rng(RNG_SEED + 3)
    worst = 0.0
    for q, qd in random_states(rng, 40):
        F_num = lagrange_force(model.kinetic_energy, q, qd)
        worst = max(worst, np.linalg.norm(model.rigid_bias(q, qd) - F_num) / np.linalg.norm(F_num))
    assert worst < 1e-6, worst  # reached: 1e-8


# --- dissipation ---------------------------------------------------------------------------------------------
def test_drag_power_is_dissipative():
    """q_dot_r . D(nu_r) nu_r >= 0 (hull + links, with current), > 0 when moving; friction power >= 0."""
    model = paper_model()
    rng = np.random.default_rng(RNG_SEED + 4)
    min_drag, min_fric = np.inf, np.inf
    for q, qd in random_states(rng, 2000):
        qr = model.relative_rates(qd)
        min_drag = min(min_drag, float(qr @ model.damping(q, qd)) / float(qr @ qr))
        min_fric = min(min_fric, float(qd @ model.friction(qd)))
    # Strictly positive (reached: min 0.048 W per (unit |qd_r|)^2; the links have quadratic drag only).
    assert min_drag > 0.0, min_drag
    assert min_fric >= 0.0, min_fric
    # No drag when moving with the water.
    q = np.array([1.0, -2.0, 0.7, 0.4, -0.9])
    qd = np.array([0.2, 0.1, 0.0, 0.0, 0.0])
    assert np.abs(model.damping(q, qd)).max() < 1e-15


# --- kinematics ----------------------------------------------------------------------------------------------
def test_task_kinematics_against_finite_differences():
    model = paper_model()
    rng = np.random.default_rng(RNG_SEED + 5)
    h = 1e-6
    worst_J, worst_jd = 0.0, 0.0
    for q, qd in random_states(rng, 30):
        mu, J, jdqd = model.task_kinematics(q, qd)
        assert np.allclose(mu, model.end_effector(q), atol=1e-15)
        J_num = np.column_stack([(model.end_effector(q + h * e) - model.end_effector(q - h * e)) / (2 * h)
                                 for e in np.eye(5)])
        worst_J = max(worst_J, np.abs(J - J_num).max())
        # J_dot q_dot = d/dt (J q_dot) at q_ddot = 0.
        Jp = model.task_kinematics(q + h * qd, qd)[1]
        Jm = model.task_kinematics(q - h * qd, qd)[1]
        jd_num = (Jp - Jm) @ qd / (2 * h)
        worst_jd = max(worst_jd, np.abs(jdqd - jd_num).max() / max(np.abs(jd_num).max(), 1e-9))
    assert worst_J < 1e-8, worst_J
    assert worst_jd < 1e-6, worst_jd


# --- bad parameters ------------------------------------------------------------------------------------------
def _paper_dict():
    return copy.deepcopy(load_yaml(None))


def _set(d, dotted, value):
    *path, last = dotted.split('.')
    for k in path:
        d = d[k]
    d[last] = value


def _del(d, dotted):
    *path, last = dotted.split('.')
    for k in path:
        d = d[k]
    del d[last]


@pytest.mark.parametrize('key, value, reported_key, reason', [
    ('model.vehicle.mass', -125.0, 'model.vehicle.mass', 'must be > 0'),
    ('model.arm.link_masses', [5.0, 0.0], 'model.arm.link_masses[1]', 'must be > 0'),
    ('model.arm.drag_coefficient', float('nan'), 'model.arm.drag_coefficient', 'must be finite'),
    ('thrusters.x', [0.0, float('inf'), 0.3, -0.3], 'thrusters.x[1]', 'must be finite'),
    ('model.arm.link_lengths', [0.3], 'model.arm.link_lengths', 'expected 2 values, got 1'),
    ('model.environment.disturbance', [10.0, 5.0, 0.5], 'model.environment.disturbance', 'expected 5 values'),
    ('model.vehicle.added_mass', [6.0, -50.0, 2.7], 'model.vehicle.added_mass[1]', 'must be >= 0'),
    ('thrusters.time_constant', -0.1, 'thrusters.time_constant', 'must be >= 0'),
    ('simulation.dt', 0.0, 'simulation.dt', 'must be > 0'),
    ('model.vehicle.mass', 'heavy', 'model.vehicle.mass', 'expected a number'),
    ('model.environment.damping', 'yes', 'model.environment.damping', 'expected true or false'),
    ('simulation.seed', 1.5, 'simulation.seed', 'expected an integer'),
    ('model.vehicle.masss', 125.0, 'model.vehicle.masss', 'unknown key'),
])
def test_bad_parameter_refused_with_key_and_reason(key, value, reported_key, reason):
    data = _paper_dict()
    _set(data, key, value)
    with pytest.raises(ParamError) as exc:
        plant_params(data)
    assert exc.value.key == reported_key
    assert reason in exc.value.reason
    assert reported_key in str(exc.value)


@pytest.mark.parametrize('key, reason', [
    ('model.arm.link_radii', 'missing key'),
    ('sensors', 'missing section'),
    ('model.environment.current', 'missing key'),
])
def test_missing_key_refused_when_loading(key, reason):
    data = _paper_dict()
    _del(data, key)
    with pytest.raises(ParamError) as exc:
        plant_params(data)  # files are loaded with require_all=True
    assert (exc.value.key, exc.value.reason) == (key, reason)
    # Tests building variants may leave keys to the defaults.
    plant_params(data, require_all=False)


def test_bad_value_in_a_scenario_file_names_the_key(tmp_path):
    path = tmp_path / 'bad.yaml'
    path.write_text(f'extends: {resolve_config("auvms.yaml")}\n'
                    'model:\n  vehicle:\n    mass: -1.0\n')
    with pytest.raises(ParamError) as exc:
        plant_params(str(path))
    assert exc.value.key == 'model.vehicle.mass' and 'must be > 0' in exc.value.reason


def test_shipped_scenarios_load_and_scaled_model_is_80_percent():
    paper, ideal = plant_params('auvms'), plant_params('ideal')
    assert paper.model.environment.current == [0.2, 0.1]
    assert ideal.model.environment.current == [0.0, 0.0] and ideal.thrusters.time_constant == 0.0
    est = paper.model.scaled(0.8)
    assert isinstance(est, ModelParams)
    m_true, m_est = AUVMSModel(paper.model), AUVMSModel(est)
    q = np.array(paper.initial.q)
    # Every inertial term scales by 0.8 (masses, inertias, added mass), so M does too.
    assert np.allclose(m_est.mass_matrix(q), 0.8 * m_true.mass_matrix(q), rtol=1e-12)
