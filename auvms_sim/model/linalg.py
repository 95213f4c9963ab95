"""The small dense linear algebra of the compiled kernels (numba): a Cholesky factor and its solves, written out
because numba's np.linalg needs SciPy's LAPACK, and a 5x5 or 10x10 mass matrix is a dozen lines. One copy for the
general kernel and the task-space terms."""
from __future__ import annotations

import numpy as np

try:
    import numba
    njit = numba.njit(cache=True, fastmath=False, nogil=True)
except ImportError:  # plain Python (slow) without numba
    def njit(f):
        return f


@njit
def cholesky_factor(L):
    """L <- its lower Cholesky factor, in place (the upper triangle is left as it was); ValueError if the matrix
    is not positive definite (a mass matrix that is not: a model bug)."""
    nn = L.shape[0]
    for j in range(nn):
        d = L[j, j]
        for k in range(j):
            d -= L[j, k] * L[j, k]
        if not d > 0.0:
            raise ValueError('mass matrix is not positive definite')
        d = np.sqrt(d)
        L[j, j] = d
        for i in range(j + 1, nn):
            s = L[i, j]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            L[i, j] = s / d


@njit
def factor_solve(L, b):
    """b <- x with L L^T x = b, for the factor L of cholesky_factor."""
    nn = L.shape[0]
    for i in range(nn):            # L y = b
        v = b[i]
        for k in range(i):
            v -= L[i, k] * b[k]
        b[i] = v / L[i, i]
    for i in range(nn - 1, -1, -1):  # L^T x = y
        v = b[i]
        for k in range(i + 1, nn):
            v -= L[k, i] * b[k]
        b[i] = v / L[i, i]


@njit
def cholesky_solve(M, b):
    """Solve M x = b in place (b <- x) for the symmetric positive definite M (overwritten by its factor)."""
    cholesky_factor(M)
    factor_solve(M, b)
