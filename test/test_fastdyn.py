"""The compiled kernel (fastdyn) against the Pinocchio reference model, term by term."""
import numpy as np
import pytest

from auvms_sim import fastdyn as F
from auvms_sim.actuators import thruster_matrix
from auvms_sim.model import AUVMSModel
from auvms_sim.params import ModelParams, from_dict, plant_params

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

    # One RK4 step of the kernel against RK4 written out on the reference model (actuators direct).
    u_thr = np.linalg.pinv(B) @ wrench
    x = np.concatenate([q, qd, u_thr, torques])
    dt = 1e-3

    def f(y):
        tau_y = model.generalized_input(y[:5], B @ u_thr, torques)
        return np.concatenate([y[5:10], model.forward_dynamics(y[:5], y[5:10], tau_y)])

    y = x[:10]
    k1 = f(y)
    k2 = f(y + 0.5 * dt * k1)
    k3 = f(y + 0.5 * dt * k2)
    k4 = f(y + dt * k3)
    y_ref = y + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    F.rk4_steps(x, u_thr, torques, dt, 1, P, B, 0.0, 0.0)
    assert np.abs(x[:10] - y_ref).max() < 1e-13


def test_cholesky_solve():
    rng = np.random.default_rng(0)
    A = rng.normal(size=(5, 5))
    M = A @ A.T + 5 * np.eye(5)
    b = rng.normal(size=5)
    x = b.copy()
    F.cholesky_solve(M.copy(), x)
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
