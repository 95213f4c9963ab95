"""Actuators: the thruster geometry, first-order thrust and joint-motor dynamics, saturation."""
from __future__ import annotations

import numpy as np

from .params import ThrusterParams


def thruster_matrix(p: ThrusterParams) -> np.ndarray:
    """B (3x4): body wrench [X, Y, N] = B f for thruster forces f.

    Thruster i at (x_i, y_i) in the body frame pushes along (cos a_i, sin a_i); its yaw moment is
    x_i F_y - y_i F_x = F (x_i sin a_i - y_i cos a_i).
    """
    x, y, a = (np.asarray(v, float) for v in (p.x, p.y, p.angle))
    return np.vstack([np.cos(a), np.sin(a), x * np.sin(a) - y * np.cos(a)])
