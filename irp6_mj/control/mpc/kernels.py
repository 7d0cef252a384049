"""Compiled kernels of the varying-model engine's plan (:mod:`~irp6_mj.control.mpc.varying`).

The engine's step is a few hundred small dense operations on the QP that
:mod:`~irp6_mj.control.mpc.problem` builds (its H, f and rows are handed in); written as
loops and compiled by numba they run without the per-call cost of numpy: the first input of
a plan (:func:`first_input`), the rows' checks (:func:`feasible`, :func:`out_of_reach`) and
the working set's equality-constrained plan (:func:`equality_plan`, :func:`try_working_set`,
:func:`plan_step`, :func:`accepted_working_set`). ``tests/test_kernels.py`` checks each
against numpy at random inputs. Rows of [z; inputs; outputs] are indexed as in
:class:`~irp6_mj.control.mpc.condensed.CondensedQp`, ``z`` (nU,) ordered (l, joint). The
prediction's kernels are in :mod:`~irp6_mj.control.mpc.horizon_kernels`.

The Cholesky factor, its solves and SPD inverses are in :mod:`~irp6_mj.control.mpc.cholesky`
(re-exported here). numba compiles each kernel on first use and caches the machine code beside this file
(``cache=True``); with ``NUMBA_DISABLE_JIT=1`` (the mutation runs) they run as Python.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from irp6_mj.control.mpc.cholesky import cholesky, cholesky_solve, spd_inverse  # noqa: F401 (spd_inverse: one kernel set)

PLAN_WORKING_SET = 0
""":func:`plan_step`: the last working set's equality-constrained optimum is the QP's."""
PLAN_UNCONSTRAINED = 1
""":func:`plan_step`: the unconstrained optimum meets every row."""
PLAN_NEEDS_SOLVER = 2
""":func:`plan_step`: neither; the QP goes to the solver (z0 holds the unconstrained optimum)."""
PLAN_NOT_DEFINITE = 3
""":func:`plan_step`: H is not positive definite to round-off (no factor, no z0); the QP goes
to the solver, which decides (DAQP refuses such an H, and the MPC falls back)."""


@njit(cache=True)
def first_input(tau: np.ndarray, z: np.ndarray, u_prev: np.ndarray) -> np.ndarray:
    """The plan's first input, u(k) = u(k-1) + diag(tau_max) z_0 [N m], held within eq. 5's
    |u| <= tau_max (the solvers meet the input rows to round-off): ``z`` the plan's scaled
    increments (its first n entries are step 0's), ``tau`` tau_max, (n,)."""
    n = tau.size
    u = np.empty(n)
    for j in range(n):
        v = tau[j] * z[j]
        v += u_prev[j]
        if v < -tau[j]:
            v = -tau[j]
        if v > tau[j]:
            v = tau[j]
        u[j] = v
    return u


@njit(cache=True)
def feasible(z: np.ndarray, A1: np.ndarray, A2: np.ndarray, lower: np.ndarray, upper: np.ndarray, tol: float) -> bool:
    """Every row of [z; A1 z; A2 z] within [lower, upper] to ``tol``."""
    nU, m1 = z.size, A1.shape[0]
    for r in range(nU):
        if z[r] - upper[r] > tol or lower[r] - z[r] > tol:
            return False
    return _rows_within(A1, z, lower, upper, nU, tol) and _rows_within(A2, z, lower, upper, nU + m1, tol)


@njit(cache=True)
def _within(acc: float, lower: np.ndarray, upper: np.ndarray, r: int, tol: float) -> bool:
    return not (acc - upper[r] > tol or lower[r] - acc > tol)


@njit(cache=True)
def _rows_within(A: np.ndarray, z: np.ndarray, lower: np.ndarray, upper: np.ndarray, off: int, tol: float) -> bool:
    """Every row k of ``A z`` within [lower, upper] at ``off + k``, to ``tol``; each row
    summed from 0 in column order, four rows at a time (the same bits as one by one)."""
    nr, nU = A.shape[0], z.size
    k = 0
    while k + 3 < nr:
        a0 = a1 = a2 = a3 = 0.0
        for c in range(nU):
            zc = z[c]
            a0 += A[k, c] * zc
            a1 += A[k + 1, c] * zc
            a2 += A[k + 2, c] * zc
            a3 += A[k + 3, c] * zc
        r = off + k
        if not (_within(a0, lower, upper, r, tol) and _within(a1, lower, upper, r + 1, tol)
                and _within(a2, lower, upper, r + 2, tol) and _within(a3, lower, upper, r + 3, tol)):  # fmt: skip
            return False
        k += 4
    for r in range(k, nr):
        acc = 0.0
        for c in range(nU):
            acc += A[r, c] * z[c]
        if not _within(acc, lower, upper, off + r, tol):
            return False
    return True


@njit(cache=True)
def out_of_reach(A2: np.ndarray, lower: np.ndarray, upper: np.ndarray, nU: int, tol: float) -> bool:
    """Whether some output row ``A2 z`` (rows ``nU + m1 ..`` of [z; A1 z; A2 z], the last
    ``A2.shape[0]``) misses [lower, upper] by more than ``tol`` for every z within the
    increment bounds (rows ``0 .. nU``): its interval over that box,
    a' c -+ |a|' r with c, r the box's centre and half-widths, lies beyond a bound. Then no
    z meets every row: the QP is infeasible (a certificate; False says nothing)."""
    off = lower.size - A2.shape[0]
    for k in range(A2.shape[0]):
        mid, rad = 0.0, 0.0
        for c in range(nU):
            a = A2[k, c]
            mid += a * (0.5 * (upper[c] + lower[c]))
            rad += abs(a) * (0.5 * (upper[c] - lower[c]))
        if mid - rad - upper[off + k] > tol or lower[off + k] - (mid + rad) > tol:
            return True
    return False


@njit(cache=True)
def equality_plan(L: np.ndarray, z0: np.ndarray, A1: np.ndarray, A2: np.ndarray, lower: np.ndarray, upper: np.ndarray,
                  rows: np.ndarray, sides: np.ndarray, z: np.ndarray, lam: np.ndarray) -> bool:  # fmt: skip
    """The equality-constrained QP on ``rows`` of [z; A1 z; A2 z] held at their ``sides``'
    bounds (+1 upper, -1 lower): z = z0 - H^-1 C' mu with (C H^-1 C') mu = C z0 - b, H = L L'.
    Writes ``z`` (nU,) and ``lam[:m]`` = mu; False if the rows are dependent, too many or
    held at an infinite bound."""
    nU, m1 = z0.size, A1.shape[0]
    if A1.shape[1] != nU or A2.shape[1] != nU:  # the rows are copied element by element: no shape check below
        raise ValueError("equality_plan: A1 and A2 need one column per entry of z0")
    m = rows.size
    if m > nU:
        return False
    C = np.zeros((m, nU))
    b = np.empty(m)
    for k in range(m):
        r = rows[k]
        if r < nU:
            C[k, r] = 1.0
        elif r < nU + m1:
            for c in range(nU):  # element by element: a slice copy compiles numba's shape-error path
                C[k, c] = A1[r - nU, c]
        else:
            for c in range(nU):
                C[k, c] = A2[r - nU - m1, c]
        b[k] = upper[r] if sides[k] > 0 else lower[r]
        if not np.isfinite(b[k]):
            return False
    HC = np.empty((m, nU))  # rows: H^-1 c_k
    for k in range(m):
        cholesky_solve(L, C[k], HC[k])
    Sm = np.empty((m, m))
    rhs = np.empty(m)
    for k in range(m):
        for q in range(m):
            acc = 0.0
            for r in range(nU):
                acc += C[k, r] * HC[q, r]
            Sm[k, q] = acc
        acc = -b[k]
        for r in range(nU):
            acc += C[k, r] * z0[r]
        rhs[k] = acc
    Ls = np.empty((m, m))
    if m and not cholesky(Sm, Ls):
        return False
    mu = np.empty(m)
    cholesky_solve(Ls, rhs, mu)
    for r in range(nU):
        acc = z0[r]
        for k in range(m):
            acc -= HC[k, r] * mu[k]
        z[r] = acc
    for k in range(m):
        lam[k] = mu[k]
    return True


@njit(cache=True)
def try_working_set(L: np.ndarray, z0: np.ndarray, A1: np.ndarray, A2: np.ndarray, lower: np.ndarray, upper: np.ndarray,
                    rows: np.ndarray, sides: np.ndarray, tol: float, dual_tol: float, z: np.ndarray,
                    lam: np.ndarray) -> bool:  # fmt: skip
    """:func:`equality_plan` on ``rows``, accepted if it is the full QP's optimum (every row
    holds to ``tol``, every multiplier has its side's sign to ``dual_tol``). Writes ``z``
    (nU,) and ``lam[:m]``; False if refused (or the rows are dependent, or none)."""
    m = rows.size
    if m == 0 or not equality_plan(L, z0, A1, A2, lower, upper, rows, sides, z, lam):
        return False
    for k in range(m):
        if lam[k] * sides[k] < -dual_tol:
            return False
    return feasible(z, A1, A2, lower, upper, tol)


@njit(cache=True)
def plan_step(H: np.ndarray, f: np.ndarray, A1: np.ndarray, A2: np.ndarray, lower: np.ndarray, upper: np.ndarray,
              rows: np.ndarray, sides: np.ndarray, tol: float, dual_tol: float, L: np.ndarray, z0: np.ndarray,
              z: np.ndarray, lam: np.ndarray) -> int:  # fmt: skip
    """One step short of the solver on the QP (H, f, rows [z; A1 z; A2 z] within [lower,
    upper]), A = [A1; A2] in two blocks (the inputs' and the outputs'): H's factor L, the
    unconstrained optimum z0, then the working set ``rows`` (if any) and z0 as candidates.
    Returns :data:`PLAN_WORKING_SET` (``z``, ``lam[:m]``), :data:`PLAN_UNCONSTRAINED`
    (``z`` = z0), :data:`PLAN_NEEDS_SOLVER` or :data:`PLAN_NOT_DEFINITE`."""
    if not cholesky(H, L):
        return PLAN_NOT_DEFINITE
    mf = np.empty(f.size)
    for r in range(f.size):
        mf[r] = -f[r]
    cholesky_solve(L, mf, z0)
    if rows.size and try_working_set(L, z0, A1, A2, lower, upper, rows, sides, tol, dual_tol, z, lam):
        return PLAN_WORKING_SET
    if feasible(z0, A1, A2, lower, upper, tol):
        for r in range(z0.size):
            z[r] = z0[r]
        return PLAN_UNCONSTRAINED
    return PLAN_NEEDS_SOLVER


@njit(cache=True)
def accepted_working_set(
    rows: np.ndarray, sides: np.ndarray, lam_w: np.ndarray, nU: int, n: int, n_rows: int, active: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The bookkeeping of an accepted working set: the multipliers of every row (zero off
    ``rows``), ``active`` (2, n) set where an output row of the joint is in the set at
    its upper (row 0) or lower (row 1) bound, and the rows and sides whose multipliers
    are nonzero (the next step's working set)."""
    if sides.size != rows.size or lam_w.size != rows.size:
        raise ValueError("accepted_working_set: rows, sides and lam_w need one entry per working-set row")
    lam = np.zeros(n_rows)
    active[:, :] = False
    kept = 0
    for k in range(rows.size):
        lam[rows[k]] = lam_w[k]
        if rows[k] >= 2 * nU:
            active[0 if sides[k] > 0 else 1, (rows[k] - 2 * nU) % n] = True
        if lam_w[k] != 0.0:
            kept += 1
    keep_rows = np.empty(kept, dtype=np.int64)
    keep_sides = np.empty(kept)
    c = 0
    for k in range(rows.size):
        if lam_w[k] != 0.0:
            keep_rows[c] = rows[k]
            keep_sides[c] = sides[k]
            c += 1
    return lam, keep_rows, keep_sides
