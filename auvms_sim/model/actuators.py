"""Actuators: the thruster geometry, first-order thrust and joint-motor dynamics, saturation.

Each actuator is a first-order lag on its saturated command,

    f_dot = (sat(u) - f) / T,    sat(u) = clip(u, -f_max, f_max),

with T = 0 meaning direct actuation (f = sat(u) at once). The plant holds the command over one step (ZOH), so
the lag has the exact solution f(t0 + s) = sat(u) + (f(t0) - sat(u)) exp(-s / T). The plant does not integrate
the actuator state numerically: it evaluates this exact profile at the RK4 stage times s = 0, dt/2, dt. The
actuator state is therefore exact for any T (even T << dt, where an explicit integrator would go unstable), and
the mechanics see the true force profile to RK4 accuracy. Since |f(t0)| <= f_max and sat(u) is within the
limits, the actual force never leaves [-f_max, f_max].
"""
from __future__ import annotations

import math

import numpy as np

from auvms_sim.common.params import MotorParams, ThrusterParams


def thruster_matrix(p: ThrusterParams) -> np.ndarray:
    """B (3x4): body wrench [X, Y, N] = B f for thruster forces f.

    Thruster i at (x_i, y_i) in the body frame pushes along (cos a_i, sin a_i); its yaw moment is
    x_i F_y - y_i F_x = F (x_i sin a_i - y_i cos a_i).
    """
    x, y, a = (np.asarray(v, float) for v in (p.x, p.y, p.angle))
    return np.vstack([np.cos(a), np.sin(a), x * np.sin(a) - y * np.cos(a)])


class FirstOrderActuators:
    """n identical first-order actuators with symmetric saturation, exactly discretized over a ZOH step.

    ``value`` is the actual output (N or N m). ``profile(target)`` gives the output at the start, middle and
    end of the coming step without changing the state; the plant calls ``commit(end)`` once the step succeeded.
    """

    def __init__(self, n: int, limit: float, time_constant: float, dt: float):
        self.n = n
        self.limit = float(limit)
        self.time_constant = float(time_constant)
        self.dt = float(dt)
        if self.time_constant > 0:
            # exp(-s/T) at s = 0, dt/2, dt: weight of the present output in the future output.
            self.decay = (1.0, math.exp(-0.5 * dt / self.time_constant), math.exp(-dt / self.time_constant))
        else:
            self.decay = (0.0, 0.0, 0.0)  # direct: the output is the saturated command for the whole step
        self.value = np.zeros(n)

    def reset(self, value=None) -> None:
        self.value = np.zeros(self.n) if value is None else self.saturate(value)

    def saturate(self, command) -> np.ndarray:
        return np.clip(np.asarray(command, float), -self.limit, self.limit)

    def profile(self, target: np.ndarray):
        """(start, middle, end) outputs over one step towards the saturated command ``target``."""
        f0 = self.value
        e0, eh, e1 = self.decay
        return target + (f0 - target) * e0, target + (f0 - target) * eh, target + (f0 - target) * e1

    def commit(self, end: np.ndarray) -> None:
        self.value = end


def thrusters_from_params(p: ThrusterParams, dt: float) -> FirstOrderActuators:
    """The four thrusters: +-max_force, time_constant."""
    return FirstOrderActuators(len(p.x), p.max_force, p.time_constant, dt)


def motors_from_params(p: MotorParams, dt: float) -> FirstOrderActuators:
    """The two joint motors: +-max_torque, time_constant."""
    return FirstOrderActuators(2, p.max_torque, p.time_constant, dt)
