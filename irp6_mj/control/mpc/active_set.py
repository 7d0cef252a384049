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
"""

from __future__ import annotations

import numpy as np
from numba import njit

from irp6_mj.control.mpc.cholesky import cholesky, cholesky_solve


@njit(cache=True)
def plan_on_working_set(S: np.ndarray, GwT: np.ndarray, w: np.ndarray, perm: np.ndarray, pos: np.ndarray,
                        rows: np.ndarray, vec: np.ndarray, mats: np.ndarray, buf: np.ndarray, iv: np.ndarray,
                        tol: float, dual_tol: float) -> int:  # fmt: skip
    """The module docstring's steps from the working set ``rows[:iv[1]]``, ``vec[0]`` its
    signs.

    Args:
        S: C H^-1 C', (nc, nc).
        GwT: (dw / d delta) H^-1 C' transposed, (nc, nd): row r is the response of
            ``w[:nd]`` to a unit multiplier of row r.
        w: the work vector (read), its excess sections at ``iv[0]``: ``c - hi`` of every
            row (nc), then ``lo - c`` of row ``perm[i]`` at i (nc).
        perm, pos: the lower section's rows, and each row's place in it, (nc,).
        rows: the working rows (capacity nU), updated.
        vec: (3, nU): signs (updated), multipliers lam (out), scratch.
        mats: (2, nU, nU) scratch.
        buf: ``w[:nd]`` at the plan (out), nd = iv[0] + 2 nc.
        iv: [offset of the excess sections, working rows (updated), most changes].
        tol: a row may exceed its bound by this much.
        dual_tol: a multiplier may have the wrong sign by this much.

    Returns:
        the number of equality-constrained solves (>= 1) if the plan is the QP's optimum
        (``rows[:iv[1]]``, ``vec[0]``, ``vec[1]`` its working set, signs and multipliers;
        ``buf`` the work vector there), -1 if not found.
    """
    e0, m, changes = iv[0], iv[1], iv[2]
    nc, nd, cap = S.shape[0], buf.size, rows.size
    signs, lam, g = vec[0], vec[1], vec[2]
    Sm, Lf = mats[0], mats[1]
    for it in range(changes + 1):
        for k in range(m):  # g = C_A z0 - b_A
            r = rows[k]
            g[k] = w[e0 + r] if signs[k] > 0.0 else -w[e0 + nc + pos[r]]
            for j in range(k + 1):
                Sm[k, j] = S[r, rows[j]]
        if m > 0:
            if not cholesky(Sm[:m, :m], Lf[:m, :m]):
                return -1
            cholesky_solve(Lf[:m, :m], g[:m], lam[:m])
        worst, kw = -dual_tol, -1
        for k in range(m):
            if signs[k] * lam[k] < worst:
                worst, kw = signs[k] * lam[k], k
        if kw >= 0:  # the row of the most negative multiplier leaves
            m -= 1
            rows[kw], signs[kw] = rows[m], signs[m]
            continue
        for i in range(nd):
            buf[i] = w[i]
        for k in range(m):
            a, row = lam[k], GwT[rows[k]]
            for i in range(nd):
                buf[i] -= a * row[i]
        worst, iw = tol, -1
        for i in range(e0, nd):
            if buf[i] > worst:
                worst, iw = buf[i], i
        if iw < 0:
            iv[1] = m
            return it + 1
        if m == cap or it == changes:
            return -1
        j = iw - e0
        new, side = (j, 1.0) if j < nc else (perm[j - nc], -1.0)
        for k in range(m):
            if rows[k] == new:  # the row violates its other side: not this way
                return -1
        rows[m], signs[m] = new, side
        m += 1
    return -1


class WorkingSet:
    """The fixed-model engine's working set and what :func:`plan_on_working_set` needs.

    Args:
        H: the QP's Hessian, (nU, nU).
        C: the rows [z; A z] (the problem's G), (nc, nU).
        dw: the response of the work vector's first ``nd`` entries to delta, (nd, nU).
        e0: offset of the excess sections in the work vector.
        perm: the rows of the ``lo - c`` section, in its order, (nc,).
        changes: most working rows added or dropped in one step.
    """

    def __init__(self, H: np.ndarray, C: np.ndarray, dw: np.ndarray, e0: int, perm: np.ndarray,
                 changes: int = 3) -> None:  # fmt: skip
        nU = H.shape[0]
        HiC = np.linalg.solve(H, C.T)  # H^-1 C'
        self.S = np.ascontiguousarray(C @ HiC)
        self.GwT = np.ascontiguousarray((dw @ HiC).T)
        self.perm = np.ascontiguousarray(perm, dtype=np.int64)
        self.pos = np.argsort(self.perm).astype(np.int64)
        self.rows = np.zeros(nU, dtype=np.int64)
        self.vec = np.zeros((3, nU))
        self.mats = np.zeros((2, nU, nU))
        self.buf = np.zeros(dw.shape[0])
        self.iv = np.array([e0, 0, changes], dtype=np.int64)
        self.valid = False
        """Whether :attr:`rows` holds the last plan's working set (else the next
        :meth:`plan` is not tried)."""

    @property
    def size(self) -> int:
        """Rows in the working set."""
        return int(self.iv[1])

    def plan(self, w: np.ndarray, tol: float, dual_tol: float) -> int:
        """:func:`plan_on_working_set` from the kept working set on the work vector ``w``
        (-1 without trying if it is not :attr:`valid`); the set is kept if found."""
        if not self.valid:
            return -1
        its = plan_on_working_set(self.S, self.GwT, w, self.perm, self.pos, self.rows, self.vec, self.mats, self.buf,
                                  self.iv, tol, dual_tol)  # fmt: skip
        self.valid = its > 0  # a failed try leaves a partial set: the solver's plan replaces it
        return its

    def multipliers(self, nc: int) -> np.ndarray:
        """The multipliers of every row of [z; A z] (zero off the working set), (nc,)."""
        lam = np.zeros(nc)
        m = self.size
        lam[self.rows[:m]] = self.vec[1, :m]
        return lam

    def keep(self, lam: np.ndarray) -> None:
        """Take the working set of a plan's multipliers ``lam`` of every row (nonzero:
        held, at the side of its sign)."""
        rows = np.flatnonzero(lam)
        self.valid = rows.size <= self.rows.size
        if self.valid:
            m = rows.size
            self.rows[:m] = rows
            self.vec[0, :m] = np.where(lam[rows] > 0.0, 1.0, -1.0)
            self.iv[1] = m

    def clear(self, valid: bool) -> None:
        """An empty working set; tried next time if ``valid`` (the unconstrained optimum
        was the plan), else not (the hard QP was infeasible)."""
        self.valid = valid
        self.iv[1] = 0
