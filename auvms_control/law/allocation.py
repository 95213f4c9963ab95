"""Thruster allocation (the "actuator" side of the paper's Fig. 2): body wrench [X, Y, N] -> four thruster forces.

    tau_v = B f,   B = thruster_matrix(...) (3x4, body frame)

The unconstrained solution is the weighted pseudo-inverse (minimum sum of w_i f_i^2),

    f = W^-1 B^T (B W^-1 B^T)^-1 tau_v.

Saturation is handled by redistribution: thrusters that exceed +-f_max are fixed at the limit and the rest of the
wrench is re-solved over the free thrusters (weighted least squares), until nothing exceeds the limit or no
thruster is left free. If the wrench is not reachable at all the result is the saturated least-squares best
effort; the wrench actually produced, B f, is returned so that the estimator sees the force that was applied.
Never NaN: pseudo-inverses come from an SVD (rank-deficient subsets are fine); non-finite requests give zeros.
"""
from __future__ import annotations

import numpy as np


class ThrusterAllocation:
    """Weighted pseudo-inverse allocation with saturation for a thruster matrix B (3 x n)."""

    def __init__(self, B: np.ndarray, max_force: float, weights=None):
        self.B = np.asarray(B, float)
        self.n = self.B.shape[1]
        self.max_force = float(max_force)
        w = np.ones(self.n) if weights is None else np.asarray(weights, float)
        if w.shape != (self.n,) or not (w > 0).all():
            raise ValueError(f'allocation weights: expected {self.n} positive values, got {w.tolist()}')
        self.w_inv = 1.0 / w
        self._pinvs = {}  # free-thruster subset -> its pseudo-inverse (at most 2^n, computed once each)
        self.pinv = self._weighted_pinv(np.ones(self.n, bool))

    def _weighted_pinv(self, free: np.ndarray) -> np.ndarray:
        """(n x 3) map wrench -> forces using only the thrusters in ``free`` (others get zero)."""
        key = free.tobytes()
        out = self._pinvs.get(key)
        if out is None:
            out = np.zeros((self.n, 3))
            if free.any():
                s = np.sqrt(self.w_inv[free])
                # f = S (B S)^+ tau, S = W^-1/2: minimizes sum w f^2 subject to B f = tau (least squares if not).
                out[free] = s[:, None] * np.linalg.pinv(self.B[:, free] * s[None, :])
            self._pinvs[key] = out
        return out

    def allocate(self, wrench) -> tuple[np.ndarray, bool]:
        """(thruster forces within +-max_force, saturated?) for the body wrench [X N, Y N, N N m]."""
        tau = np.asarray(wrench, float)
        if tau.shape != (3,) or not np.isfinite(tau).all():
            return np.zeros(self.n), True
        lim = self.max_force
        f = self.pinv @ tau
        if np.abs(f).max() <= lim:
            return f, False
        fixed = np.zeros(self.n, bool)
        f_fixed = np.zeros(self.n)
        for _ in range(self.n):
            over = (np.abs(f) > lim) & ~fixed
            if not over.any():
                break
            fixed |= over
            f_fixed[over] = np.clip(f[over], -lim, lim)
            free = ~fixed
            f = f_fixed + self._weighted_pinv(free) @ (tau - self.B @ f_fixed)
        return np.minimum(np.maximum(f, -lim), lim), True
