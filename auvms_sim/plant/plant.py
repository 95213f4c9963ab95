"""The AUVMS plant: model + actuators + sensors, advanced by a fixed-step RK4 integrator. No rclpy.

    M(q) q_ddot + n(q, q_dot) = tau(q, f, tau_j) + d(q),   tau = [R(psi) (B f)_xy, (B f)_N, tau_j]

* State (truth, ``Plant.state``): t, q, q_dot (world-frame rates), thrust f (4 actual thruster forces, N),
  joint_torque tau_j (2 actual motor torques, N m).
* One ``step`` advances params.simulation.dt (1 kHz by default) with the commands held (ZOH). The mechanical
  state [q, q_dot] is integrated by classical RK4 with one mass-matrix + bias evaluation per stage
  (``AUVMSModel.forward_dynamics``). The actuators are first-order lags on the saturated command; over a ZOH
  step their solution is known in closed form, so they are discretized exactly and their profile is sampled at
  the RK4 stage times (see ``actuators``). The work of the inputs, W = int tau . q_dot dt, is accumulated
  inside the same RK4 (``Plant.input_work``), so energy balances can be checked to integration accuracy.
* Commands: a thruster command must be 4 finite numbers, a joint-torque command 2. Anything else (NaN, Inf,
  wrong length, not numbers) is refused: replaced by zeros (the actuators then relax towards zero with their
  own lag), counted in ``rejected_commands``, and described in ``last_rejection``. It never reaches the state.
* Measurements (``Measurement``) come from ``sensors.Sensors``: lag + seeded noise. The truth is
  ``Plant.state`` (and ``Plant.truth()`` in the same format as a measurement).
* Deterministic: the same parameters and seed give the same trajectory and measurements bit for bit.
  The truth does not depend on the seed (noise never feeds back).
* Two implementations of one step (``params.simulation.backend``): ``reference`` integrates with
  ``AUVMSModel`` (Pinocchio CRBA/RNEA + NumPy hydrodynamics, ~0.7 ms a step) and ``fast`` runs the same
  operations in the compiled kernel ``fastdyn.plant_steps`` (a few µs a step, the default). test_fastdyn checks
  that the two agree; the reference is the definition.
* A non-finite state after a step is a model bug: ``PlantDivergence`` names the components and the state
  is left at the last good step.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from auvms_sim.model import fastdyn
from auvms_sim.model.actuators import motors_from_params, thruster_matrix, thrusters_from_params
from auvms_sim.model.planar import NQ, AUVMSModel
from auvms_sim.common.params import PlantParams, plant_params
from auvms_sim.plant.sensors import Measurement, Sensors, measurement_from_vector, truth_vector

__all__ = ['Plant', 'PlantState', 'Measurement', 'PlantDivergence', 'STATE_NAMES', 'bench_plant']

STATE_NAMES = ('x', 'y', 'psi', 'theta1', 'theta2')


class PlantDivergence(FloatingPointError):
    """The integrated state became non-finite: a model (or parameter) bug, never a bad command."""


@dataclass
class PlantState:
    """Ground truth at time t. Arrays are fresh each step: a returned state is never changed afterwards."""
    t: float
    q: np.ndarray             # [x m, y m, psi rad, theta1 rad, theta2 rad]
    qd: np.ndarray            # world-frame rates
    thrust: np.ndarray        # 4 actual thruster forces, N
    joint_torque: np.ndarray  # 2 actual motor torques, N m


class Plant:
    """The simulated AUVMS. See the module docstring for the conventions."""

    def __init__(self, params: PlantParams):
        self.params = params
        self.model = AUVMSModel(params.model)
        self.dt = params.simulation.dt
        self.B = thruster_matrix(params.thrusters)
        self.thrusters = thrusters_from_params(params.thrusters, self.dt)
        self.motors = motors_from_params(params.motors, self.dt)
        self.sensors = Sensors(params.sensors, self.dt, params.simulation.seed)
        self.rejected_commands = 0       # cumulative over the plant's life (not cleared by reset)
        self.last_rejection: str | None = None
        self._zero4 = np.zeros(4)
        self._zero2 = np.zeros(2)
        self._z = np.empty(10)
        self.backend = params.simulation.backend
        if self.backend == 'fast':
            self._P = fastdyn.pack(self.model)
            self._thr_decay = np.array(self.thrusters.decay, float)
            self._mot_decay = np.array(self.motors.decay, float)
            self._work = np.zeros(1)
        self.reset()
        if self.backend == 'fast':
            # Load the compiled kernel now (numba's cache: 0.2-0.6 s once per process), not inside the first
            # step, where a simulator would stall its first control period.
            self._steps_fast(self._zero4, self._zero2, 0, warm_up=True)

    # --- public API -------------------------------------------------------------------------------------------
    @property
    def t(self) -> float:
        return self.state.t

    def reset(self, q=None, qd=None, seed: int | None = None) -> Measurement:
        """Back to params.initial (or the given q, qd) at t = 0, actuators at rest, noise re-seeded.

        ``seed`` overrides params.simulation.seed (and is kept for later resets).
        """
        q = self._initial('q', self.params.initial.q if q is None else q)
        qd = self._initial('qd', self.params.initial.qdot if qd is None else qd)
        self._k = 0
        self.thrusters.reset()
        self.motors.reset()
        self.input_work = 0.0
        self.state = PlantState(0.0, q, qd, self.thrusters.value.copy(), self.motors.value.copy())
        z = self.sensors.reset(truth_vector(q, qd, self._z), seed)
        self.measurement = measurement_from_vector(0.0, z)
        return self.measurement

    def step(self, thruster_cmd, joint_torque_cmd) -> tuple[Measurement, PlantState]:
        """Advance one dt with the commands held; returns (measurement, true state) at the new time."""
        return self.advance(thruster_cmd, joint_torque_cmd, 1)

    def advance(self, thruster_cmd, joint_torque_cmd, n_steps: int) -> tuple[Measurement, PlantState]:
        """``n_steps`` steps with the same commands (checked and counted once); identical to n ``step`` calls."""
        if isinstance(n_steps, bool) or not isinstance(n_steps, (int, np.integer)) or n_steps < 0:
            raise ValueError(f'n_steps must be an integer >= 0, got {n_steps!r}')
        f_cmd = self._command(thruster_cmd, 4, 'thruster command', self._zero4)
        j_cmd = self._command(joint_torque_cmd, 2, 'joint torque command', self._zero2)
        if self.backend == 'fast':
            self._steps_fast(f_cmd, j_cmd, int(n_steps))  # saturates the commands in the kernel
        else:
            f_cmd, j_cmd = self.thrusters.saturate(f_cmd), self.motors.saturate(j_cmd)
            for _ in range(int(n_steps)):
                self._step(f_cmd, j_cmd)
        return self.measurement, self.state

    def set_conditions(self, disturbance=None, current=None, thruster_efficiency=None, payload=None) -> None:
        """Change the water and the vehicle in the middle of a run (the benchmark's scenarios); the state is
        kept and only what is given changes. Never called by default, so a run without it is unchanged.

        disturbance: the generalized disturbance (5, as ``environment.disturbance``: body frame on the hull);
        current: (2, world, m/s); thruster_efficiency: (4,) factor on the force each thruster actually exerts
        (0.5: a thruster degraded to half force; its lag and saturation act on its command as before; the
        state's ``thrust`` stays the motor's output, the force on the hull is efficiency x that);
        payload: kg, a point mass held at the end effector (0 removes it). The compiled kernel keeps each
        link's centre of mass mid-link, so the payload is represented on link 2 by its dynamic equivalent
        about joint 2: mass 2 m_p at mid-link with centroidal inertia + m_p L2^2 / 2 (first and second moments
        about joint 2 exact; the translational mass over by m_p, ~1 % of the vehicle's). Fast backend only.
        """
        if disturbance is not None:
            d = np.array(disturbance, float).reshape(5)
            self.model.disturbance[:] = d
            if self.backend == 'fast':
                self._P[fastdyn.P_D0:fastdyn.P_D4 + 1] = d
        if current is not None:
            c = np.array(current, float).reshape(2)
            self.model.current[:] = c
            if self.backend == 'fast':
                self._P[fastdyn.P_VCX], self._P[fastdyn.P_VCY] = c
        if thruster_efficiency is not None:
            if not hasattr(self, '_B_nominal'):
                self._B_nominal = self.B.copy()
            self.B = self._B_nominal * np.array(thruster_efficiency, float).reshape(1, -1)
        if payload is not None:
            if self.backend != 'fast':
                raise NotImplementedError('a payload needs the fast backend')
            if not hasattr(self, '_P_nominal'):
                self._P_nominal = self._P.copy()
            P0, mp, L2 = self._P_nominal, float(payload), self._P_nominal[fastdyn.P_L2]
            self._P[fastdyn.P_M2] = P0[fastdyn.P_M2] + 2.0 * mp
            self._P[fastdyn.P_I2] = P0[fastdyn.P_I2] + 0.5 * mp * L2 * L2

    def truth(self) -> Measurement:
        """The true state in the measurement's format (no lag, no noise): for ground-truth topics and tests."""
        s = self.state
        return measurement_from_vector(s.t, truth_vector(s.q, s.qd))

    def energy(self, q=None, qd=None) -> float:
        """Mechanical energy of vehicle + arm + entrained water, T_RB + T_A (no potential in the plane)."""
        s = self.state
        q = s.q if q is None else q
        qd = s.qd if qd is None else qd
        return self.model.kinetic_energy(q, qd) + self.model.fluid_kinetic_energy(q, qd)

    # --- internals --------------------------------------------------------------------------------------------
    @staticmethod
    def _initial(name, value) -> np.ndarray:
        try:
            arr = np.array(value, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f'initial {name}: expected {NQ} numbers, got {value!r}') from None
        if arr.shape != (NQ,) or not np.isfinite(arr).all():
            raise ValueError(f'initial {name}: expected {NQ} finite numbers, got {value!r}')
        return arr

    def _command(self, cmd, n: int, what: str, zeros: np.ndarray) -> np.ndarray:
        return check_command(self, cmd, n, what, zeros)

    def _rhs(self, q, qd, f, tj):
        """(q_ddot, input power tau . q_dot) for thrust f and joint torque tj."""
        tau = self.model.generalized_input(q, self.B @ f, tj)
        return self.model.forward_dynamics(q, qd, tau), float(tau @ qd)

    def _step(self, f_cmd: np.ndarray, j_cmd: np.ndarray) -> None:
        f0, fm, f1 = self.thrusters.profile(f_cmd)
        j0, jm, j1 = self.motors.profile(j_cmd)
        s = self.state
        h = self.dt
        h2 = 0.5 * h
        q0, v0 = s.q, s.qd
        a1, p1 = self._rhs(q0, v0, f0, j0)
        q1 = q0 + h2 * v0
        v1 = v0 + h2 * a1
        a2, p2 = self._rhs(q1, v1, fm, jm)
        q2 = q0 + h2 * v1
        v2 = v0 + h2 * a2
        a3, p3 = self._rhs(q2, v2, fm, jm)
        q3 = q0 + h * v2
        v3 = v0 + h * a3
        a4, p4 = self._rhs(q3, v3, f1, j1)
        h6 = h / 6.0
        q = q0 + h6 * (v0 + 2.0 * (v1 + v2) + v3)
        qd = v0 + h6 * (a1 + 2.0 * (a2 + a3) + a4)
        work = self.input_work + h6 * (p1 + 2.0 * (p2 + p3) + p4)
        if not (np.isfinite(q).all() and np.isfinite(qd).all() and np.isfinite(work)):
            self._diverged(q, qd)
        self._k += 1
        t = self._k * h  # from the step count: no drift of t over long runs
        self.thrusters.commit(f1)
        self.motors.commit(j1)
        self.input_work = work
        self.state = PlantState(t, q, qd, f1, j1)
        z = self.sensors.update(truth_vector(q, qd, self._z))
        self.measurement = measurement_from_vector(t, z)

    def _steps_fast(self, f_cmd: np.ndarray, j_cmd: np.ndarray, n: int, warm_up: bool = False) -> None:
        """``n`` steps in the compiled kernel: the same operations as ``_step`` (see fastdyn.plant_steps), with
        the commands not yet saturated. ``warm_up``: call the kernel even for 0 steps (it changes nothing)."""
        if n == 0 and not warm_up:
            return
        s = self.state
        y = np.concatenate([s.q, s.qd])
        thr, mot = self.thrusters.value.copy(), self.motors.value.copy()
        self._work[0] = self.input_work
        zf = self.sensors.filtered.copy()
        noise = self.sensors.rng.standard_normal((n, 10))  # the same stream as n draws of 10
        z = np.empty(10)
        done = fastdyn.plant_steps(y, thr, mot, f_cmd, j_cmd, self.thrusters.limit, self.motors.limit,
                                   self._thr_decay, self._mot_decay, self.dt, n,
                                   self._P, self.B, zf, self.sensors.lag, self.sensors.std, noise, self._work, z)
        if done:
            self._k += done
            self.thrusters.commit(thr)
            self.motors.commit(mot)
            self.input_work = float(self._work[0])
            self.state = PlantState(self._k * self.dt, y[:5].copy(), y[5:].copy(), thr, mot)
            self.sensors.filtered = zf
            self.measurement = measurement_from_vector(self.state.t, z)
        if done < n:
            # Redo the failing step in the reference to name the non-finite components.
            self._step(self.thrusters.saturate(f_cmd), self.motors.saturate(j_cmd))
            raise PlantDivergence(f'fast kernel diverged at t = {self.state.t:.6f} s but the reference did not')

    def _diverged(self, q, qd):
        bad = [f'q[{i}] ({STATE_NAMES[i]}) = {q[i]}' for i in range(NQ) if not np.isfinite(q[i])]
        bad += [f'qd[{i}] ({STATE_NAMES[i]}_dot) = {qd[i]}' for i in range(NQ) if not np.isfinite(qd[i])]
        s = self.state
        raise PlantDivergence(
            f'plant state became non-finite in the step from t = {s.t:.6f} s: {", ".join(bad) or "input work"}; '
            f'this is a model or parameter bug (state kept at t = {s.t:.6f} s: q = {s.q.tolist()}, '
            f'qd = {s.qd.tolist()}, thrust = {s.thrust.tolist()}, joint_torque = {s.joint_torque.tolist()})')


def check_command(plant, cmd, n: int, what: str, zeros: np.ndarray) -> np.ndarray:
    """The command as n floats, or ``zeros`` if it is not n finite numbers: then counted in
    ``plant.rejected_commands`` and described in ``plant.last_rejection`` (every plant refuses alike)."""
    try:
        arr = np.asarray(cmd, dtype=float)
    except (TypeError, ValueError):
        reason = f'{what}: not numbers: {cmd!r}'
    else:
        if arr.shape != (n,):
            reason = f'{what}: expected {n} values, got shape {arr.shape}'
        elif not np.isfinite(arr).all():
            reason = f'{what}: non-finite value in {arr.tolist()}'
        else:
            return arr
    plant.rejected_commands += 1
    plant.last_rejection = f'{reason} (replaced by zeros)'
    return zeros


def bench_plant(params: PlantParams | None = None, n_steps: int = 2000, repeats: int = 3) -> float:
    """Microseconds of wall time per plant step (best of ``repeats``), the paper scenario by default.

    Commands vary a little each step so nothing is trivially constant; no assertion (speed is not a test).
    """
    params = plant_params() if params is None else params
    plant = Plant(params)
    rng = np.random.default_rng(0)
    f_cmds = rng.uniform(-30, 30, (n_steps, 4))
    j_cmds = rng.uniform(-5, 5, (n_steps, 2))
    best = float('inf')
    for _ in range(repeats):
        plant.reset()
        t0 = time.perf_counter()
        for k in range(n_steps):
            plant.step(f_cmds[k], j_cmds[k])
        best = min(best, time.perf_counter() - t0)
    return best / n_steps * 1e6


if __name__ == '__main__':
    print(f'plant step: {bench_plant():.1f} us (paper scenario, dt = {plant_params().simulation.dt} s)')
