"""The fixed-model engine's working set: a primal active-set step on the engine's work
vector, compiled, before any solver runs.

The fixed model's QP has the same rows C = [I; J; Theta_S] (the problem's G) and the same
Hessian H at every step; only the bounds move. So S = C H^-1 C' and the response of the
engine's work vector ``w`` (:class:`~irp6_mj.control.mpc.row_sets.WorkLayout`: the input, z0
and every row's excess over its upper and its lower bound at the unconstrained optimum
z0) to a step delta = z - z0 are computed once. For a working set A of rows held at their
bounds (``signs`` +1 upper, -1 lower), with g = C_A z0 - b_A the rows' excess over the
bounds they are held at, the equality-constrained QP on A is

.. math::

    \\lambda = S_{AA}^{-1} g, \\qquad \\delta = -H^{-1} C_A^T \\lambda, \\qquad
    w(z) = w(z_0) - \\frac{\\partial w}{\\partial \\delta} H^{-1} C_A^T \\lambda,

one small Cholesky factor and one product. Its plan is the full QP's optimum exactly when
every multiplier has its side's sign and every row holds (the KKT conditions; the optimum
is unique, H being positive definite). :func:`plan_on_working_set` starts from the last
step's working set, drops the row of the most negative multiplier or adds the most
violated row until both hold, and gives up after a few changes (the engine then solves
the QP with its backend, which is exact wherever this is not tried or does not finish).
:func:`fixed_step` is the engine's whole step short of the solver in one call: the state
vector's update, the work vector's product, the unconstrained optimum's check, then the
working set.

The time-varying engine's QP changes every step, so nothing is precomputed there:
:func:`repair_working_set` takes the same steps on the built QP (each an
:func:`~irp6_mj.control.mpc.kernels.equality_plan` from H's factor), where the last
working set alone did not give the optimum.

The arrays are packed, fewer arguments for the compiled call (:class:`WorkingSet` names
them): ``SG`` = [S, G] with G (nc, nd) the work vector's response to each row's unit
multiplier; ``ip`` = [perm; pos]; ``iv`` = [e0, working rows m, most changes, valid,
rows (nU)]; ``fv`` = [signs (nU), multipliers (nU), g (nU), w(z) (nd), tol, dual tol].
"""

from __future__ import annotations

import numpy as np
from numba import njit

from irp6_mj.control.mpc.cholesky import cholesky, cholesky_solve
from irp6_mj.control.mpc.kernels import equality_plan


@njit(cache=True)
def _drop_wrong_sign(rows: np.ndarray, signs: np.ndarray, lam: np.ndarray, m: int, dual_tol: float) -> bool:
    """Drop from the first ``m`` working rows the one whose multiplier has the most negative
    sign-adjusted value below ``-dual_tol`` (the last row takes its place); False if none."""
    worst, kw = -dual_tol, -1
    for k in range(m):
        if signs[k] * lam[k] < worst:
            worst, kw = signs[k] * lam[k], k
    if kw < 0:
        return False
    rows[kw], signs[kw] = rows[m - 1], signs[m - 1]
    return True


@njit(cache=True)
def plan_on_working_set(SG: np.ndarray, w: np.ndarray, ip: np.ndarray, iv: np.ndarray, fv: np.ndarray,
                        mats: np.ndarray) -> int:  # fmt: skip
    """The module docstring's steps from the working set ``iv[4 : 4 + iv[1]]`` on the work
    vector ``w`` (its excess sections at ``iv[0]``: ``c - hi`` of every row, then ``lo - c``
    of row ``ip[0, i]`` at i).

    Returns:
        the number of equality-constrained solves (>= 1) if the plan is the QP's optimum
        (the packed arrays then hold its working set, signs, multipliers and the work
        vector there, and ``iv[3]`` = 1), else -1 (``iv[3]`` = 0: not tried again until a
        plan is kept); -1 at once if ``iv[3]`` is 0.
    """
    if iv[3] == 0:
        return -1
    e0, m, changes = iv[0], iv[1], iv[2]
    nc = SG.shape[0]
    nd = e0 + 2 * nc
    rows = iv[4:]
    cap = rows.size
    signs, lam, g, buf = fv[:cap], fv[cap : 2 * cap], fv[2 * cap : 3 * cap], fv[3 * cap : 3 * cap + nd]
    tol, dual_tol = fv[3 * cap + nd], fv[3 * cap + nd + 1]
    pos = ip[1]
    Sm, Lf = mats[0], mats[1]
    iv[3] = 0
    for it in range(changes + 1):
        for k in range(m):  # g = C_A z0 - b_A
            r = rows[k]
            g[k] = w[e0 + r] if signs[k] > 0.0 else -w[e0 + nc + pos[r]]
            for j in range(k + 1):
                Sm[k, j] = SG[r, rows[j]]
        if m > 0:
            if not cholesky(Sm[:m, :m], Lf[:m, :m]):
                return -1
            cholesky_solve(Lf[:m, :m], g[:m], lam[:m])
        if _drop_wrong_sign(rows, signs, lam, m, dual_tol):
            m -= 1
            continue
        for i in range(nd):
            buf[i] = w[i]
        for k in range(m):
            a, row = lam[k], SG[rows[k], nc:]
            for i in range(nd):
                buf[i] -= a * row[i]
        worst, iw = tol, -1
        for i in range(e0, nd):
            if buf[i] > worst:
                worst, iw = buf[i], i
        if iw < 0:
            iv[1], iv[3] = m, 1
            return it + 1
        if m == cap or it == changes:
            return -1
        j = iw - e0
        new, side = (j, 1.0) if j < nc else (ip[0, j - nc], -1.0)
        for k in range(m):
            if rows[k] == new:  # the row violates its other side: not this way
                return -1
        rows[m], signs[m] = new, side
        m += 1
    return -1


@njit(cache=True)
def fixed_step(WT: np.ndarray, q: np.ndarray, qd: np.ndarray, xi: np.ndarray, pre: np.ndarray, w: np.ndarray,
               SG: np.ndarray, ip: np.ndarray, iv: np.ndarray, fv: np.ndarray, mats: np.ndarray) -> int:  # fmt: skip
    """The fixed-model engine's step short of the solver. The state vector
    ``xi`` = [q (N); qd (N); u(k-1) (n); d - b0 (n); qd(k-1) (N)] takes the measured ``q``,
    ``qd``; then ``w[:len(pre)] = W xi + pre`` (``WT`` = W', so that the product runs down
    W's columns; each row still sums its terms in the order of xi), the ``lo - c`` section
    taken from the ``c - hi`` one (row i of it is minus row ``ip[0, i]``'s linear part);
    ``xi`` takes the updated disturbance (w's section after ``lo - c``) and ``qd`` as the
    previous velocity. Returns 0 if the unconstrained optimum meets every row, else
    :func:`plan_on_working_set`'s answer."""
    e0, nc = iv[0], SG.shape[0]
    lo0, nd = e0 + nc, e0 + 2 * nc
    nw = WT.shape[1]
    N = q.size
    n = (xi.size - 3 * N) // 2
    if qd.size != N or n < 0 or 3 * N + 2 * n != xi.size or WT.shape[0] != xi.size or pre.size < nw or w.size < nw:
        raise ValueError("fixed_step: q, qd (N,), xi (3 N + 2 n,), W' (xi.size, len(w)) do not fit together")
    for i in range(N):
        xi[i] = q[i]
        xi[N + i] = qd[i]
    for i in range(nw):
        w[i] = 0.0
    for c in range(xi.size):
        x, col = xi[c], WT[c]
        for i in range(lo0):
            w[i] += col[i] * x
        for i in range(nd, nw):
            w[i] += col[i] * x
    perm = ip[0]
    for i in range(nc):
        w[lo0 + i] = pre[lo0 + i] - w[e0 + perm[i]]
    worst = -np.inf
    for i in range(nw):
        if not lo0 <= i < nd:
            w[i] += pre[i]
        if e0 <= i < nd and w[i] > worst:
            worst = w[i]
    for i in range(n):
        xi[2 * N + n + i] = w[nd + i]
    for i in range(N):
        xi[2 * N + 2 * n + i] = qd[i]
    if worst <= 0.0:
        return 0
    return plan_on_working_set(SG, w, ip, iv, fv, mats)


@njit(cache=True)
def repair_working_set(L: np.ndarray, z0: np.ndarray, A1: np.ndarray, A2: np.ndarray, lower: np.ndarray,
                       upper: np.ndarray, rows: np.ndarray, sides: np.ndarray, iv: np.ndarray, tol: float,
                       dual_tol: float, z: np.ndarray, lam: np.ndarray) -> int:  # fmt: skip
    """The module docstring's steps on the QP (H = L L', unconstrained optimum z0, rows
    [z; A1 z; A2 z] within [lower, upper]) from the working set ``rows[:iv[0]]`` at
    ``sides`` (+1 upper, -1 lower; capacity nU), at most ``iv[1]`` rows added or dropped.

    Returns:
        the number of equality-constrained solves (>= 1) if the plan ``z`` is the QP's
        optimum (``rows[:iv[0]]``, ``sides``, ``lam`` its working set and multipliers),
        else -1.
    """
    nU, m1 = z0.size, A1.shape[0]
    m, changes = iv[0], iv[1]
    cap = rows.size
    for it in range(changes + 1):
        if not equality_plan(L, z0, A1, A2, lower, upper, rows[:m], sides[:m], z, lam):
            return -1
        if _drop_wrong_sign(rows, sides, lam, m, dual_tol):
            m -= 1
            continue
        worst, iw, side = tol, -1, 0.0
        for r in range(nU + m1 + A2.shape[0]):
            if r < nU:
                v = z[r]
            else:
                v = 0.0
                a = A1[r - nU] if r < nU + m1 else A2[r - nU - m1]
                for c in range(nU):
                    v += a[c] * z[c]
            if v - upper[r] > worst:
                worst, iw, side = v - upper[r], r, 1.0
            if lower[r] - v > worst:
                worst, iw, side = lower[r] - v, r, -1.0
        if iw < 0:
            iv[0] = m
            return it + 1
        if m == cap or it == changes:
            return -1
        for k in range(m):
            if rows[k] == iw:  # the row violates its other side: not this way
                return -1
        rows[m], sides[m] = iw, side
        m += 1
    return -1


class WorkingSet:
    """The fixed-model engine's working set and the packed arrays of :func:`fixed_step`.

    Args:
        H: the QP's Hessian, (nU, nU).
        C: the rows [z; A z] (the problem's G), (nc, nU).
        dw: the response of the work vector's first ``nd`` entries to delta, (nd, nU).
        e0: offset of the excess sections in the work vector.
        perm: the rows of the ``lo - c`` section, in its order, (nc,).
        tol: a row may exceed its bound by this much in a plan.
        dual_tol: a multiplier may have the wrong sign by this much.
        changes: most working rows added or dropped in one step.
    """

    def __init__(self, H: np.ndarray, C: np.ndarray, dw: np.ndarray, e0: int, perm: np.ndarray, tol: float,
                 dual_tol: float, changes: int = 3) -> None:  # fmt: skip
        nU, nc, nd = H.shape[0], C.shape[0], dw.shape[0]
        HiC = np.linalg.solve(H, C.T)  # H^-1 C'
        self.SG = np.ascontiguousarray(np.hstack([C @ HiC, (dw @ HiC).T]))
        perm = np.asarray(perm, dtype=np.int64)
        self.ip = np.ascontiguousarray(np.vstack([perm, np.argsort(perm)]))
        self.iv = np.zeros(4 + nU, dtype=np.int64)
        self.iv[[0, 2]] = e0, changes
        self.fv = np.zeros(3 * nU + nd + 2)
        self.fv[-2:] = tol, dual_tol
        self.rows, self.signs, self.lam = self.iv[4:], self.fv[:nU], self.fv[nU : 2 * nU]
        self.buf = self.fv[3 * nU : 3 * nU + nd]
        """The work vector at the last plan found."""
        self.mats = np.zeros((2, nU, nU))
        self.nc = nc

    @property
    def size(self) -> int:
        """Rows in the working set."""
        return int(self.iv[1])

    @property
    def valid(self) -> bool:
        """Whether the working set is tried at the next step."""
        return bool(self.iv[3])

    def plan(self, w: np.ndarray) -> int:
        """:func:`plan_on_working_set` on the work vector ``w``."""
        return plan_on_working_set(self.SG, w, self.ip, self.iv, self.fv, self.mats)

    def multipliers(self) -> np.ndarray:
        """The multipliers of every row of [z; A z] (zero off the working set), (nc,)."""
        lam = np.zeros(self.nc)
        m = self.iv[1]
        lam[self.rows[:m]] = self.lam[:m]
        return lam

    def keep(self, lam: np.ndarray) -> None:
        """Take the working set of a plan's multipliers ``lam`` of every row (nonzero:
        held, at the side of its sign)."""
        rows = np.flatnonzero(lam)
        m = rows.size
        if m > self.rows.size:
            self.clear(valid=False)
            return
        self.rows[:m] = rows
        self.signs[:m] = np.where(lam[rows] > 0.0, 1.0, -1.0)
        self.iv[1], self.iv[3] = m, 1

    def clear(self, valid: bool) -> None:
        """An empty working set; tried next time if ``valid`` (the unconstrained optimum
        was the plan), else not (the hard QP was infeasible)."""
        self.iv[1], self.iv[3] = 0, int(valid)
