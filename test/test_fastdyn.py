"""The compiled kernel (fastdyn) against the Pinocchio reference model, term by term."""
import numpy as np
import pytest

from auvms_sim.model import fastdyn as F
from auvms_sim.model.linalg import cholesky_solve
from auvms_sim.model.actuators import thruster_matrix
from auvms_sim.model.planar import AUVMSModel
from auvms_sim.common.params import ModelParams, from_dict, plant_params

FLAGS = [
    {},
    {'hydrodynamics': False},
    {'added_mass': False},
    {'damping': False},
    {'friction': False, 'current': [0.0, 0.0]},
]


@pytest.mark.parametrize('env', FLAGS)
def test_mass_matrix_and_bias_match_pinocchio(env):
    base = plant_params().model
    params = from_dict(ModelParams, {'environment': {**vars(base.environment), **env}})
    model = AUVMSModel(params)
    P = F.pack(model)
    rng = np.random.default_rng(7)
    M, n = np.empty((5, 5)), np.empty(5)
    worst_m = worst_n = 0.0
    for _ in range(300):
        q, qd = rng.normal(size=5) * 2.0, rng.normal(size=5)
        F.mass_and_bias(q, qd, P, M, n)
        M_ref, n_ref = model.mass_matrix(q), model.bias(q, qd)
        worst_m = max(worst_m, np.abs(M - M_ref).max() / np.abs(M_ref).max())
        worst_n = max(worst_n, np.abs(n - n_ref).max() / max(1.0, np.abs(n_ref).max()))
    assert worst_m < 1e-13
    assert worst_n < 1e-13


def test_forward_dynamics_and_rk4_match_reference():
    pp = plant_params()
    model = AUVMSModel(pp.model)
    P, B = F.pack(model), thruster_matrix(pp.thrusters)
    rng = np.random.default_rng(3)
    q, qd = rng.normal(size=5), rng.normal(size=5)
    wrench, torques = np.array([20.0, -10.0, 3.0]), np.array([1.5, -0.5])
    tau, qdd = np.empty(5), np.empty(5)
    F.generalized_force(q, wrench, torques, P, tau)
    F.forward_dynamics(q, qd, tau, P, qdd)
    ref = model.forward_dynamics(q, qd, model.generalized_input(q, wrench, torques))
    assert np.abs(qdd - ref).max() < 1e-12 * max(1.0, np.abs(ref).max())



@pytest.mark.parametrize('scenario', ['auvms', 'ideal'])
def test_fast_plant_matches_reference_plant(scenario):
    """Both backends of Plant, 2 s of varying commands with lag, noise, current, friction: the same run."""
    import dataclasses

    from auvms_sim.plant.plant import Plant
    pp = plant_params(scenario)
    ref = Plant(dataclasses.replace(pp, simulation=dataclasses.replace(pp.simulation, backend='reference')))
    fast = Plant(dataclasses.replace(pp, simulation=dataclasses.replace(pp.simulation, backend='fast')))
    rng = np.random.default_rng(5)
    for k in range(40):
        f, tq = rng.uniform(-70, 70, 4), rng.uniform(-25, 25, 2)  # beyond the limits: saturation too
        m_ref, s_ref = ref.advance(f, tq, 50)
        if k % 2:
            m_fast, s_fast = fast.advance(f, tq, 50)
        else:  # step() and advance() must agree as well
            for _ in range(50):
                m_fast, s_fast = fast.step(f, tq)
    assert s_fast.t == s_ref.t
    scale = 1.0 + np.abs(s_ref.qd).max()
    assert np.abs(s_fast.q - s_ref.q).max() < 1e-9 * scale
    assert np.abs(s_fast.qd - s_ref.qd).max() < 1e-9 * scale
    assert np.abs(s_fast.thrust - s_ref.thrust).max() < 1e-9
    assert np.abs(m_fast.q - m_ref.q).max() < 1e-9 * scale    # same noise stream, same lag
    assert np.abs(m_fast.nu - m_ref.nu).max() < 1e-9 * scale
    assert abs(fast.input_work - ref.input_work) < 1e-9 * max(1.0, abs(ref.input_work))
    assert np.abs(s_ref.q[:2]).max() > 0.05  # it did move


def test_cholesky_solve():
    rng = np.random.default_rng(0)
    A = rng.normal(size=(5, 5))
    M = A @ A.T + 5 * np.eye(5)
    b = rng.normal(size=5)
    x = b.copy()
    cholesky_solve(M.copy(), x)
    assert np.abs(M @ x - b).max() < 1e-12


def test_task_kinematics_match_pinocchio():
    model = AUVMSModel(plant_params().model)
    P = F.pack(model)
    rng = np.random.default_rng(11)
    mu, J, jd = np.empty(2), np.empty((2, 5)), np.empty(2)
    for _ in range(100):
        q, qd = rng.normal(size=5) * 2.0, rng.normal(size=5)
        F.task_kinematics(q, qd, P, mu, J, jd)
        mu_r, J_r, jd_r = model.task_kinematics(q, qd)
        assert np.abs(mu - mu_r).max() < 1e-12
        assert np.abs(J - J_r).max() < 1e-12
        assert np.abs(jd - jd_r).max() < 1e-11
