"""The task-space controller of Londhe et al. (2015), eq. (10)-(11), made to work (docs/estimator.md). No rclpy.

Blocks of the paper's Fig. 2, one name each:

* model (``self.model``): the same ``AUVMSModel`` class as the plant, built from
  ``plant.model.scaled(model_scale)`` (paper: 80 % of every inertial and hydrodynamic parameter); it knows no
  friction, current, disturbance or actuator lag. Task-space model, mu = [x_t, y_t] (end effector, world):
      M_mu = (J M^-1 J^T)^-1,   N_mu = M_mu (J M^-1 n - J_dot q_dot),   J_bar = M^-1 J^T M_mu
  (``task_model``: one compiled call on the plant's kernel, or NumPy on the reference model).
* state comparator: mu_tilde = mu_d - mu, its rate, and its integral (anti-windup: clamped to
  +-integral_limit and not grown while the actuators saturate).
* feed-forward control: mu_ddot_r = mu_ddot_d + 2 Gamma mu_tilde_dot + Gamma^2 mu_tilde.
* PID control: chi = mu_tilde_dot + 2 Gamma mu_tilde + Gamma^2 int(mu_tilde) dt.
* model-based control: tau_ct = M_mu (mu_ddot_r + Kc chi) - tau_dis_hat + N_mu            (eq. 10)
* uncertainty estimator (``estimator.UncertaintyEstimator``; the derivation of the corrected
  eta_dot = -Ko (tau_ct - N_mu + dM_mu/dt mu_dot + tau_dis_hat) - chi is in that module's docstring).
  dM_mu/dt mu_dot is the directional derivative of M_mu(q) along q_dot (central difference of M_mu at
  q +- h q_dot: exact to O(h^2), and it uses the measured rates, not a noisy difference in time).
* null space (redundancy: the three free degrees of freedom): tau = J^T tau_ct + (I - J^T J_bar^T) tau_0 with
      tau_0 = M a_0 + n,   a_0 = q_ddot_ref + K0 (q_ref - q) + D0 (q_dot_ref - q_dot) + I0 int(q_ref - q) dt,
  q_ref = [mu_d - r(heading, posture), heading, posture]: the heading at ``reset``, an arm ``posture`` away from
  the stretched-arm singularity, and the vehicle position r(.) behind mu_d that this posture needs (closed-form
  forward kinematics), q_dot_ref = [mu_dot_d, 0, 0, 0], q_ddot_ref = [mu_ddot_d, 0, 0, 0]. So J q_ref ~ mu_d:
  the reference agrees with the task and the projection leaves a_0 nearly whole (a reference on the joints
  alone would mostly look like task motion and be projected away). In the model the closed loop is
  q_ddot = J_bar (mu_ddot_cmd - J_dot q_dot) + (I - J_bar J) a_0: the task is untouched
  (J_bar^T (I - J^T J_bar^T) = 0) and, near the reference, q_ddot ~ a_0, a PID that damps the vehicle (the
  integral, clamped and frozen while saturated, takes up the hull disturbance and current drag that the
  task-space estimator never sees: they are mostly outside the range of J^T).
  The n in tau_0 compensates the (modelled) hull drag of that motion, which would otherwise drag the null space.
* actuator side (``allocation.ThrusterAllocation``): generalized tau -> body wrench [X, Y, N] = [R(psi)^T
  tau_xy, tau_psi] -> thrusters by the weighted pseudo-inverse of B with saturation; joint torques clipped to
  +-motors.max_torque. The force actually applied is mapped back, tau_ct_applied = J_bar^T tau_applied, for
  the estimator (J_bar^T J^T = I and J_bar^T kills the null-space part).

Variants (``variant``), the four of the paper's comparison (README, "Figures"):
* ``pid``: plain task-space PID, tau = J^T (Kp e + Ki int e + Kd e_dot), no model, no estimator.
* ``paper_no_estimator``: eq. (10) with tau_dis_hat = 0.
* ``paper``: eq. (10)-(11) with the corrected estimator: the paper's pure law, tau = J^T tau_ct.
* ``paper_nullspace`` (default): ``paper`` + the null-space term. The default because the pure law leaves three
  of the five degrees of freedom to drift: the disturbance on the hull is mostly outside the range of J^T, so
  the vehicle is pushed and turned away until the arm reaches its workspace boundary.
``nullspace: true`` adds the same null-space term to the other three as well (ablation: the baselines with the
default's redundancy resolution; ``paper`` + nullspace = ``paper_nullspace``).

Two baselines for ``auvms benchmark`` (issue 14), both with the same null-space term and the same allocation
and actuator limits:
* ``pid_nullspace``: ``pid`` + the null-space term (= ``pid`` with ``nullspace: true``).
* ``smc``: task-space sliding mode with a boundary layer, of the kind UUV stacks ship (model-based, no
  estimator, no integral): s = mu_tilde_dot + Lambda mu_tilde,
  tau_ct = M_mu (mu_ddot_d + Lambda mu_tilde_dot + K s + eta sat(s / phi)) + N_mu, sat clipping each component
  to +-1 (phi: the boundary layer, m/s; eta: the switching gain, m/s^2), + the null-space term.

Tuning (paper scenario, ``auvms evaluate``): Gamma = 2, Kc = 3, Ko = 40 at 200 Hz. The task error is set by the
thruster lag and joint friction (stick-slip of the held posture); the estimate's error by sensor noise, which
reaches tau_ct through M_mu (2 Gamma + Kc) mu_tilde_dot: lower Gamma and Kc keep the estimate within ~6 % at the
same ~1 mm RMS that Gamma = 3, Kc = 10 gives, and Ko = 40 rather than 20 follows the friction steps faster.

Backends (``simulation.backend``, or ``backend=``): ``reference`` runs the law in NumPy (``_compute_reference``, the
definition) on the Pinocchio model; ``fast`` (the default) runs the same operations compiled in one call
(``fastlaw.law``: an update ~22 µs instead of ~75 µs, the rest being Python around it; test_controller compares
the two).

Robustness: a non-finite or wrongly shaped input, or a numerical failure, holds the last safe output (zeros
before the first one), leaves the internal state untouched and is counted in ``stats``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from auvms_sim.model.actuators import thruster_matrix
from auvms_sim.model.planar import NQ, AUVMSModel
from auvms_sim.common.params import (DEFAULT_CONTROL_RATE, ParamError, PlantParams, _b, _f, _s, _v, from_dict, load_yaml, register)

from auvms_control.law.allocation import ThrusterAllocation
from auvms_control.law import fastlaw
from auvms_control.law.estimator import FORMS, UncertaintyEstimator
from auvms_control.law.task_model import ModelTerms, TaskModel  # noqa: F401 (ModelTerms: re-exported for the tools)

PAPER_VARIANTS = ('pid', 'paper_no_estimator', 'paper', 'paper_nullspace')  # the paper's four (auvms evaluate)
VARIANTS = PAPER_VARIANTS + ('pid_nullspace', 'smc')                        # + the benchmark's baselines
ESTIMATOR_VARIANTS = ('paper', 'paper_nullspace')
PID_VARIANTS = ('pid', 'pid_nullspace')
NULLSPACE_VARIANTS = ('paper_nullspace', 'pid_nullspace', 'smc')  # the null-space term whatever ``nullspace`` says
GAIN_KEYS = ('gamma', 'kc', 'ko', 'pid_kp', 'pid_ki', 'pid_kd', 'smc_lambda', 'smc_k')
# law kinds of the compiled path (fastlaw.law's ``kind``)
KIND_MODEL, KIND_PID, KIND_SMC = range(3)
INPUT_SHAPES = [(NQ,), (NQ,), (2,), (2,), (2,)]  # q, q_dot, mu_d, mu_dot_d, mu_ddot_d


@register
@dataclass
class ControllerParams:
    """Section ``controller:`` of the scenario file. 2x2 gains: [a, b] = diag(a, b), or [a, b, c, d] row-major."""
    variant: str = _s('paper_nullspace', VARIANTS, 'control law, see the module docstring')
    rate: float = _f(DEFAULT_CONTROL_RATE, 'pos', 'Hz, control rate (the output is held in between)')
    model_scale: float = _f(0.8, 'pos', "controller's model = this x every inertial and hydrodynamic parameter")
    gamma: list = _v([2.0, 2.0], None, None, 'Gamma, 1/s (SPD)')
    kc: list = _v([3.0, 3.0], None, None, 'Kc, 1/s (SPD)')
    ko: list = _v([40.0, 40.0], None, None, 'Ko, estimator bandwidth 1/s (SPD)')
    pid_kp: list = _v([400.0, 400.0], None, None, 'pid variant: N/m (SPD)')
    pid_ki: list = _v([400.0, 400.0], None, None, 'pid variant: N/(m s) (SPD)')
    pid_kd: list = _v([100.0, 100.0], None, None, 'pid variant: N s/m (SPD)')
    smc_lambda: list = _v([2.0, 2.0], None, None, 'smc variant: Lambda of the surface s = e_dot + Lambda e, 1/s (SPD)')
    smc_k: list = _v([3.0, 3.0], None, None, 'smc variant: K on s, 1/s (SPD)')
    smc_eta: float = _f(0.5, 'nonneg', 'smc variant: switching gain, m/s^2 (times M_mu)')
    smc_phi: float = _f(0.02, 'pos', 'smc variant: boundary layer of s, m/s (sat(s / phi) for sign(s))')
    integral_limit: float = _f(0.05, 'pos', 'm s, anti-windup clamp of each component of int(mu_tilde)')
    estimator: str = _s('corrected', FORMS, "eta_dot: corrected (docs/estimator.md); printed/no_mdot only to show why")
    estimate_limit: float = _f(500.0, 'pos', 'N, |tau_dis_hat| is clamped to this')
    initial_estimate: float = _f(5.0, 'nonneg', 'N, initial tau_dis_hat uniform in +-this (seeded)')
    nullspace: bool = _b(False, 'add the null-space term to pid, paper_no_estimator, paper (ablation)')
    posture: list = _v([0.6, -1.2], 2, None, 'rad, arm posture held in the null space')
    nullspace_stiffness: list = _v([2.0, 2.0, 2.0, 2.0, 2.0], 5, 'nonneg', '1/s^2 on x, y, psi, theta1, theta2')
    nullspace_damping: list = _v([8.0, 8.0, 8.0, 8.0, 8.0], 5, 'nonneg', '1/s on x, y, psi, theta1, theta2')
    nullspace_integral: list = _v([1.0, 1.0, 1.0, 1.0, 1.0], 5, 'nonneg', '1/s^3 on x, y, psi, theta1, theta2')
    nullspace_integral_limit: float = _f(0.2, 'pos', 'm s or rad s, clamp of each component of int(q_ref - q)')
    allocation_weights: list = _v([1.0, 1.0, 1.0, 1.0], 4, 'pos', 'weights of the thrusters in the pseudo-inverse')
    max_gap: float = _f(0.1, 'pos', 's, the longest gap between updates that is integrated (stale input)')

    def check(self, prefix: str = '') -> None:
        for key in GAIN_KEYS:
            gain_matrix(getattr(self, key), prefix + key)

    def gain(self, key: str) -> np.ndarray:
        return gain_matrix(getattr(self, key), key)

    @property
    def has_estimator(self) -> bool:
        return self.variant in ESTIMATOR_VARIANTS

    @property
    def uses_nullspace(self) -> bool:
        return self.nullspace or self.variant in NULLSPACE_VARIANTS

    @property
    def kind(self) -> int:
        """KIND_PID (pid, pid_nullspace), KIND_SMC (smc) or KIND_MODEL (the paper's law, eq. 10)."""
        return KIND_PID if self.variant in PID_VARIANTS else KIND_SMC if self.variant == 'smc' else KIND_MODEL


def gain_matrix(values, key: str = 'gain') -> np.ndarray:
    """2x2 gain from [a, b] (diagonal) or [a, b, c, d] (row-major); refused unless symmetric positive definite."""
    v = np.asarray(values, float)
    if v.shape == (2,):
        K = np.diag(v)
    elif v.shape == (4,):
        K = v.reshape(2, 2)
    else:
        raise ParamError(key, f'expected 2 values (diagonal) or 4 (2x2 row-major), got {v.size}')
    if not np.isfinite(K).all():
        raise ParamError(key, 'must be finite')
    if abs(K[0, 1] - K[1, 0]) > 1e-9 * max(1.0, np.abs(K).max()):
        raise ParamError(key, f'must be symmetric, got off-diagonal {K[0, 1]} and {K[1, 0]}')
    K = 0.5 * (K + K.T)
    eig = np.linalg.eigvalsh(K)
    if eig.min() <= 0:
        raise ParamError(key, f'must be positive definite, smallest eigenvalue {eig.min():g}')
    return K


def controller_params(data: dict | str | None = None, require_all: bool = True) -> ControllerParams:
    """ControllerParams from a scenario file name/path (default auvms.yaml) or a loaded scenario dict."""
    if data is None or isinstance(data, str):
        data = load_yaml(data)
    if require_all and 'controller' not in data:
        raise ParamError('controller', 'missing section')
    return from_dict(ControllerParams, data.get('controller'), 'controller.', require_all)


@dataclass
class ControlOutput:
    """One control update. Forces in N, torques in N m; task quantities in the world frame."""
    thrusters: np.ndarray = field(default_factory=lambda: np.zeros(4))      # saturated thruster forces
    joint_torques: np.ndarray = field(default_factory=lambda: np.zeros(2))  # saturated joint torques
    body_wrench: np.ndarray = field(default_factory=lambda: np.zeros(3))    # [X, Y, N] asked, before allocation
    applied_wrench: np.ndarray = field(default_factory=lambda: np.zeros(3))  # B @ thrusters
    tau_ct: np.ndarray = field(default_factory=lambda: np.zeros(2))         # task force of the law
    tau_ct_applied: np.ndarray = field(default_factory=lambda: np.zeros(2))  # J_bar^T tau_applied
    tau_dis_hat: np.ndarray = field(default_factory=lambda: np.zeros(2))    # estimate (zeros without)
    error: np.ndarray = field(default_factory=lambda: np.zeros(2))          # mu_d - mu (measured)
    mu: np.ndarray = field(default_factory=lambda: np.zeros(2))             # measured end effector
    saturated: bool = False  # a thruster or a joint torque hit its limit
    held: bool = False       # the input was refused and the last safe output repeated


def control_norm(applied_wrench, joint_torques) -> np.ndarray:
    """|tau| of the paper's Fig. 6(a): norm of [X, Y, N, tau_1, tau_2] (applied; rows for a series)."""
    return np.linalg.norm(np.concatenate([np.atleast_2d(applied_wrench), np.atleast_2d(joint_torques)], axis=-1),
                          axis=-1)


def _clamp(x: np.ndarray, limit: float) -> np.ndarray:
    return np.minimum(np.maximum(x, -limit), limit)


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


class TaskSpaceController:
    """The controller core. ``reset`` then ``update`` at ``params.rate``; see the module docstring."""

    def __init__(self, params: ControllerParams, plant: PlantParams, backend: str | None = None):
        """backend: ``fast`` (the compiled law and task model) or ``reference`` (NumPy over Pinocchio); default
        the plant's ``simulation.backend``."""
        params.check('controller.')
        self.params = params
        self.backend = plant.simulation.backend if backend is None else backend
        self.model = AUVMSModel(plant.model.scaled(params.model_scale))
        self.task = TaskModel(self.model, self.backend)
        self.terms = self.task.terms
        self.period = 1.0 / params.rate
        self.allocation = ThrusterAllocation(thruster_matrix(plant.thrusters), plant.thrusters.max_force,
                                             params.allocation_weights)
        self.max_torque = plant.motors.max_torque
        self.Gamma = params.gain('gamma')
        self.Gamma2 = self.Gamma @ self.Gamma
        self.two_Gamma = 2.0 * self.Gamma
        self.Kc = params.gain('kc')
        self.Kp, self.Ki, self.Kd = (params.gain(k) for k in ('pid_kp', 'pid_ki', 'pid_kd'))
        self.Lambda, self.Ks = params.gain('smc_lambda'), params.gain('smc_k')
        self.estimator = UncertaintyEstimator(params.gain('ko'), params.estimator, params.estimate_limit)
        self.K0 = np.array(params.nullspace_stiffness, float)
        self.D0 = np.array(params.nullspace_damping, float)
        self.I0 = np.array(params.nullspace_integral, float)
        if self.backend == 'fast':
            self._compute = self._compute_fast
            # fastlaw.law's constants, in its order
            self._law_constants = (
                self.task.terms.P, np.array([self.two_Gamma, self.Gamma2, self.Kc, self.Kp, self.Ki, self.Kd,
                                             self.estimator.Ko, self.Lambda, self.Ks]),
                np.array([self.K0, self.D0, self.I0]), np.array(params.posture, float),
                params.kind, params.has_estimator, params.uses_nullspace, FORMS.index(params.estimator),
                params.smc_eta, params.smc_phi,
                params.integral_limit, params.nullspace_integral_limit, self.estimator.limit,
                self.allocation.max_force, self.max_torque, self.allocation.B, self.allocation.subset_pinvs())
        else:
            self._compute = self._compute_reference
        self.stats = {'updates': 0, 'held': 0, 'nonfinite_input': 0, 'bad_shape': 0, 'numerical_failure': 0,
                      'saturated': 0}
        self.last_reason = None
        self._ref_heading = None  # the heading _reference_configuration's cached offset belongs to
        self.reset(np.array(plant.initial.q, float), plant.simulation.seed)

    def reset(self, q, seed: int = 0) -> None:
        """Zero the integrators, hold the heading of ``q``, draw the random initial disturbance estimate."""
        q = np.asarray(q, float)
        self.heading = float(q[2]) if q.shape == (NQ,) and np.isfinite(q[2]) else 0.0
        rng = np.random.default_rng(seed)
        a = self.params.initial_estimate
        self.estimator.reset(rng.uniform(-a, a, 2) if self.params.has_estimator else np.zeros(2))
        self.integral = np.zeros(2)
        self.ns_integral = np.zeros(NQ)
        self.t_prev = None
        self.last = ControlOutput()
        self.last.held = True

    def continue_from(self, old: 'TaskSpaceController') -> None:
        """Carry on ``old``'s run with this controller's parameters (a parameter change at run time): time,
        heading, integrators, last output, counters and, when both have one, the estimator state."""
        for attr in ('heading', 'integral', 'ns_integral', 't_prev', 'last', 'stats', 'last_reason'):
            setattr(self, attr, getattr(old, attr))
        if self.params.has_estimator and old.params.has_estimator:
            e, o = self.estimator, old.estimator
            e.initial, e.eta, e.eta_dot, e.tau_hat = o.initial, o.eta, o.eta_dot, o.tau_hat

    # --- model ------------------------------------------------------------------------------------------------
    def task_model(self, q, qd) -> dict:
        """Everything the law needs from the model at (q, q_dot) (see ``task_model``)."""
        return self.task.evaluate(q, qd)

    # --- the law ----------------------------------------------------------------------------------------------
    def update(self, t, q, qd, mu_d, mud_d, mudd_d) -> ControlOutput:
        """One control step at time t from the measured q, q_dot and the desired mu_d, mu_dot_d, mu_ddot_d."""
        self.stats['updates'] += 1
        try:
            t = float(t)
            arrays = [np.asarray(x, float) for x in (q, qd, mu_d, mud_d, mudd_d)]
        except (TypeError, ValueError):
            return self._hold('bad_shape', 'inputs are not numbers')
        shapes = [a.shape for a in arrays]
        if shapes != INPUT_SHAPES:
            return self._hold('bad_shape', f'input shapes {shapes}, expected {INPUT_SHAPES}')
        if not math.isfinite(t) or not np.isfinite(np.concatenate(arrays)).all():
            return self._hold('nonfinite_input', 'non-finite input')
        q, qd, mu_d, mud_d, mudd_d = arrays
        est = self.estimator
        saved = (est.eta, est.eta_dot, est.tau_hat)  # restored if this update fails
        try:
            with np.errstate(over='raise', invalid='raise', divide='raise'):
                out, commit = self._compute(t, q, qd, mu_d, mud_d, mudd_d)
            values = (out.thrusters, out.joint_torques, out.body_wrench, out.tau_ct, out.tau_dis_hat)
            if not np.isfinite(np.concatenate(values)).all():
                raise FloatingPointError('non-finite output')
        except (np.linalg.LinAlgError, FloatingPointError, ValueError) as exc:
            est.eta, est.eta_dot, est.tau_hat = saved
            return self._hold('numerical_failure', f'{type(exc).__name__}: {exc}')
        commit()
        if out.saturated:
            self.stats['saturated'] += 1
        self.last = out
        return out

    def _hold(self, counter: str, reason: str) -> ControlOutput:
        self.stats[counter] += 1
        self.stats['held'] += 1
        self.last_reason = reason
        held = ControlOutput(**{k: (np.copy(v) if isinstance(v, np.ndarray) else v)
                                for k, v in vars(self.last).items()})
        held.held = True
        return held

    def _compute_reference(self, t, q, qd, mu_d, mud_d, mudd_d):
        """The law: returns the output and a function that commits the integral and the time (the estimator is
        advanced here; ``update`` restores it if the output is refused). The definition; ``_compute_fast`` runs
        the same operations compiled."""
        p = self.params
        dt = 0.0 if self.t_prev is None else min(max(t - self.t_prev, 0.0), p.max_gap)
        tm = self.task.evaluate(q, qd)
        mu, mu_dot, M_mu, J, J_bar = tm['mu'], tm['mu_dot'], tm['M_mu'], tm['J'], tm['J_bar']

        # State comparator; the integral is not grown while the last output saturated (anti-windup).
        e = mu_d - mu
        e_dot = mud_d - mu_dot
        step = dt * e
        if self.last.saturated:
            step = np.where(step * self.integral > 0, 0.0, step)
        integral = _clamp(self.integral + step, p.integral_limit)

        # Estimator: advance eta over the time the last output was held, then read the estimate.
        est = self.estimator
        est.advance(dt)
        use_est = p.has_estimator
        tau_hat = est.estimate(M_mu, mu_dot) if use_est else np.zeros(2)

        chi = e_dot + self.two_Gamma @ e + self.Gamma2 @ integral
        if p.kind == KIND_PID:
            tau_ct = self.Kp @ e + self.Ki @ integral + self.Kd @ e_dot
        elif p.kind == KIND_SMC:
            # s = e_dot + Lambda e; tau_ct = M_mu (mu_ddot_d + Lambda e_dot + K s + eta sat(s / phi)) + N_mu
            s_surf = e_dot + self.Lambda @ e
            v = mudd_d + self.Lambda @ e_dot + self.Ks @ s_surf + p.smc_eta * np.clip(s_surf / p.smc_phi, -1.0, 1.0)
            tau_ct = M_mu @ v + tm['N_mu']
        else:
            mudd_r = mudd_d + self.two_Gamma @ e_dot + self.Gamma2 @ e
            tau_ct = M_mu @ (mudd_r + self.Kc @ chi) - tau_hat + tm['N_mu']

        tau = J.T @ tau_ct
        ns_integral = None  # (no null-space term: nothing to keep)
        if p.uses_nullspace:
            # Reference configuration: heading and posture held, the vehicle where that posture puts the end
            # effector on mu_d (so J q_ref ~ mu_d: the reference agrees with the task and the projection keeps it).
            q_ref = self._reference_configuration(mu_d)
            dq = q_ref - q
            dq[2] = _wrap(dq[2])
            ns_step = dt * dq
            if self.last.saturated:
                ns_step = np.where(ns_step * self.ns_integral > 0, 0.0, ns_step)
            lim = p.nullspace_integral_limit
            ns_integral = _clamp(self.ns_integral + ns_step, lim)
            # a_0 = q_ddot_ref + K0 dq + D0 (q_dot_ref - q_dot) + I0 int(dq); q_dot_ref and q_ddot_ref are the
            # task's rates on the vehicle position and zero elsewhere.
            a_0 = self.K0 * dq - self.D0 * qd + self.I0 * ns_integral
            a_0[:2] += mudd_d + self.D0[:2] * mud_d
            tau_0 = tm['M'] @ a_0 + tm['n']
            tau = tau + tau_0 - J.T @ (J_bar.T @ tau_0)

        # Actuator side: generalized force -> body wrench -> thrusters; joint torques clipped.
        c, s = math.cos(q[2]), math.sin(q[2])
        wrench = np.array([c * tau[0] + s * tau[1], -s * tau[0] + c * tau[1], tau[2]])
        f, sat_f = self.allocation.allocate(wrench)
        tj = _clamp(tau[3:], self.max_torque)
        sat = sat_f or bool(np.abs(tau[3:]).max() > self.max_torque)
        applied = self.allocation.B @ f
        # The generalized force actually applied (model.generalized_input: the body wrench back to the world).
        X, Y = applied[0], applied[1]
        tau_applied = np.array([c * X - s * Y, s * X + c * Y, applied[2], tj[0], tj[1]])
        tau_ct_applied = J_bar.T @ tau_applied
        if use_est:
            est.update_rate(tau_ct_applied, tm['N_mu'], tm['Mdot'] @ mu_dot, chi)

        out = ControlOutput(thrusters=f, joint_torques=tj, body_wrench=wrench, applied_wrench=applied,
                            tau_ct=tau_ct, tau_ct_applied=tau_ct_applied, tau_dis_hat=tau_hat.copy(), error=e,
                            mu=mu, saturated=sat, held=False)

        return out, self._committer(t, integral, ns_integral)

    def _committer(self, t, integral, ns_integral):
        """What an accepted update keeps: the integrals and its time (both law paths)."""
        def commit():
            self.integral = integral
            if self.params.uses_nullspace:
                self.ns_integral = ns_integral
            self.t_prev = t
        return commit

    def _reference_configuration(self, mu_d) -> np.ndarray:
        """q_ref = [mu_d - r(heading, posture), heading, posture] (a fresh array); r, the end effector seen from
        the vehicle at that heading and posture, only changes with the heading, so it is kept."""
        if self._ref_heading != self.heading:
            q0 = np.array([0.0, 0.0, self.heading, *self.params.posture])
            self._ref_offset = self.terms.kinematics(q0, np.zeros(NQ))[0]
            self._ref_q = q0
            self._ref_heading = self.heading
        q_ref = self._ref_q.copy()
        q_ref[:2] = mu_d - self._ref_offset
        return q_ref

    def _compute_fast(self, t, q, qd, mu_d, mud_d, mudd_d):
        """``_compute_reference`` in one compiled call (fastlaw.law), with the same result and commit."""
        p = self.params
        dt = 0.0 if self.t_prev is None else min(max(t - self.t_prev, 0.0), p.max_gap)
        est = self.estimator
        eta_set = est.eta is not None
        empty = np.empty
        f, tj, wrench, applied = empty(4), empty(2), empty(3), empty(3)
        tau_ct, tau_ct_applied, tau_hat, e, mu = empty(2), empty(2), empty(2), empty(2), empty(2)
        integral, ns_integral, eta, eta_dot = empty(2), empty(NQ), empty(2), empty(2)
        sat = fastlaw.law(q, qd, mu_d, mud_d, mudd_d, dt,
                          self.heading, self.integral, self.ns_integral, self.last.saturated,
                          est.eta if eta_set else est.initial, eta_set, est.eta_dot, est.initial,
                          *self._law_constants,
                          f, tj, wrench, applied, tau_ct, tau_ct_applied, tau_hat, e, mu, integral, ns_integral,
                          eta, eta_dot)
        if p.has_estimator:  # as estimate() and update_rate() leave it (update restores it if refused)
            est.eta, est.eta_dot, est.tau_hat = eta, eta_dot, tau_hat
        out = ControlOutput(thrusters=f, joint_torques=tj, body_wrench=wrench, applied_wrench=applied,
                            tau_ct=tau_ct, tau_ct_applied=tau_ct_applied, tau_dis_hat=tau_hat.copy(), error=e,
                            mu=mu, saturated=bool(sat), held=False)

        return out, self._committer(t, integral, ns_integral)
