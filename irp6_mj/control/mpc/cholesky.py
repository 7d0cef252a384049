"""Compiled dense linear algebra for the MPC's kernels (:mod:`~irp6_mj.control.mpc.kernels`)
and the hybrid's coupling rollout (:mod:`~irp6_mj.control.coupling`): the Cholesky factor of a symmetric positive definite matrix, solves with it, and inverses of
stacked SPD blocks, as loops numba compiles (``cache=True``; ``NUMBA_DISABLE_JIT=1`` runs
them as Python). ``tests/test_mpc_cholesky.py`` checks each by hand and against numpy.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True)
def cholesky(A: np.ndarray, L: np.ndarray) -> bool:
    """Lower Cholesky factor of the symmetric ``A`` into ``L`` (A = L L'); False if ``A``
    is not positive definite (a pivot <= 0)."""
    N = A.shape[0]
    for j in range(N):
        d = A[j, j]
        for k in range(j):
            d -= L[j, k] * L[j, k]
        if not d > 0.0:
            return False
        d = math.sqrt(d)
        L[j, j] = d
        i = j + 1
        while i + 3 < N:  # four rows at a time, each entry summed in k order as below
            a0, a1, a2, a3 = A[i, j], A[i + 1, j], A[i + 2, j], A[i + 3, j]
            for k in range(j):
                ljk = L[j, k]
                a0 -= L[i, k] * ljk
                a1 -= L[i + 1, k] * ljk
                a2 -= L[i + 2, k] * ljk
                a3 -= L[i + 3, k] * ljk
            L[i, j], L[i + 1, j], L[i + 2, j], L[i + 3, j] = a0 / d, a1 / d, a2 / d, a3 / d
            i += 4
        for r in range(i, N):
            acc = A[r, j]
            for k in range(j):
                acc -= L[r, k] * L[j, k]
            L[r, j] = acc / d
        for i in range(j):
            L[i, j] = 0.0
    return True


@njit(cache=True)
def cholesky_solve(L: np.ndarray, b: np.ndarray, x: np.ndarray) -> None:
    """x = (L L')^-1 b, by forward then backward substitution (``x`` may be ``b``)."""
    N = L.shape[0]
    for i in range(N):
        acc = b[i]
        for k in range(i):
            acc -= L[i, k] * x[k]
        x[i] = acc / L[i, i]
    for i in range(N - 1, -1, -1):
        acc = x[i]
        for k in range(i + 1, N):
            acc -= L[k, i] * x[k]
        x[i] = acc / L[i, i]


@njit(cache=True)
def spd_inverse(M: np.ndarray, out: np.ndarray) -> bool:
    """The inverse of each symmetric positive definite block of ``M`` (S, n, n) into
    ``out``, through its Cholesky factor; False if a block is not positive definite."""
    S, n = M.shape[0], M.shape[1]
    L = np.empty((n, n))
    e = np.empty(n)
    x = np.empty(n)
    for s in range(S):
        if not cholesky(M[s], L):
            return False
        for j in range(n):
            e[:] = 0.0
            e[j] = 1.0
            cholesky_solve(L, e, x)
            for i in range(n):
                out[s, i, j] = x[i]
    return True
