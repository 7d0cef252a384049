"""The hard QP on the input rows and only the output rows of some (side, joint) pairs,
the rows left out checked after the solve and added if violated, so the answer is the
full QP's: :func:`solve_on_sides` on a built QP (the time-varying engine), and
:class:`RowSetQp` in delta = z - z0 with its bounds gathered from the fixed-model engine's
work vector (:class:`WorkLayout`).

The (side, joint) pairs are one type throughout the package: ``sides``, a (2, n) boolean
array, row 0 the upper limits, row 1 the lower (:func:`~irp6_mj.control.mpc.slack_qps.in_play`);
the fixed-model engine keys its row sets by the same pairs as bits ``side * n + joint``.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from irp6_mj.control.mpc.backends import QpBackend, make_backend
from irp6_mj.control.mpc.condensed import CondensedQp
from irp6_mj.control.mpc.slack_qps import SlackQp
from irp6_mj.control.mpc.soft_limits import PRIMAL_TOL, SoftSolution, StageSolvers


def solve_on_sides(
    qp: CondensedQp, sides: np.ndarray, stages: StageSolvers
) -> tuple[SoftSolution | None, np.ndarray, int]:
    """The hard QP on the input rows and the output rows of the joints with a side in
    ``sides`` (2, n), grown until the plan meets every row left out.

    Returns the plan (None if the restricted QP, hence the full one, is infeasible or the
    solver failed) with the multipliers of every row of ``qp``, the sides active in it
    (or, on failure, the sides in play), and the iterations spent.
    """
    n, Np, nU = qp.n, qp.Np, qp.n * qp.Nu
    out = qp.output_rows
    up, lo = qp.upper[out].reshape(Np, n), qp.lower[out].reshape(Np, n)
    joint_of_row = np.tile(np.arange(n), Np)  # output row r = p n + j belongs to joint j
    flags = np.array(sides, dtype=bool)
    its = 0
    while True:
        sel = np.flatnonzero(flags.any(axis=0)[joint_of_row])  # output rows of flagged joints
        js = joint_of_row[sel]
        A = np.vstack([qp.A[:nU], qp.A[nU:][sel]])
        # A joint flagged on one side only has the other side open (it is checked below).
        lower = np.concatenate([qp.lower[: 2 * nU], np.where(flags[1, js], qp.lower[out][sel], -np.inf)])
        upper = np.concatenate([qp.upper[: 2 * nU], np.where(flags[0, js], qp.upper[out][sel], np.inf)])
        sol = stages.solve(("rows", *flags.ravel().tolist()), SlackQp(H=qp.H, f=qp.f, A=A, lower=lower, upper=upper))
        its += sol.iterations
        if not sol.ok:
            return None, flags, its
        y = (qp.A[nU:] @ sol.x).reshape(Np, n)
        bad = np.stack([(y - up > PRIMAL_TOL).any(axis=0), (lo - y > PRIMAL_TOL).any(axis=0)]) & ~flags
        if not bad.any():
            lam = sol.lam[2 * nU :]
            active = np.zeros((2, n), dtype=bool)
            active[0, js[lam > 0]] = True
            active[1, js[lam < 0]] = True
            full = np.zeros(2 * nU + n * Np)  # the multipliers of every row of the QP
            full[: 2 * nU] = sol.lam[: 2 * nU]
            full[2 * nU + sel] = lam
            return SoftSolution(sol.x, np.zeros(n), True, sol.status, its, "hard", full), active, its
        flags = flags | bad


class WorkLayout(NamedTuple):
    """Offsets of the sections of the fixed-model engine's work vector (its module docstring)."""

    u: int
    z: int
    e_hi: int
    e_lo: int
    dm: int
    hi_minus_c: int
    zero: int
    inf: int
    neg_inf: int

    @classmethod
    def of(cls, n: int, nU: int, nc: int) -> WorkLayout:
        """The layout for n joints, nU decision variables and nc rows: u (n), z0 (nU),
        ``c - hi`` (nc), ``lo - c`` (nc), the disturbance (n), ``hi - c`` (nc), 0, +inf, -inf."""
        o_e = n + nU
        o_dm = o_e + 2 * nc
        o_0 = o_dm + n + nc
        return cls(0, n, o_e, o_e + nc, o_dm, o_dm + n, o_0, o_0 + 1, o_0 + 2)

    @property
    def size(self) -> int:
        """Length of the work vector."""
        return self.neg_inf + 1


class FlagRows:
    """Each (side, joint) flag's pieces of a :class:`RowSetQp`, computed once per engine
    (flag ``b`` = ``side * n + joint``; its output rows r = p n + joint, p = 0..Np-1): the
    rows ``ThS[r]``, their indices in [z; A z], where the work vector holds their bounds
    (``iu``, ``il``; the constant +-inf where the flag leaves a side open) and, for a flag
    left out of a row set, its check ``ver_M`` = +-ThS[r] (sign of the side) at ``ver_idx``.

    Args: as :class:`RowSetQp`.
    """

    __slots__ = ("A", "full", "iu", "il", "ver_M", "ver_idx", "ver_bits", "head_full", "head_iu", "head_il")

    def __init__(self, o: WorkLayout, ThS: np.ndarray, *, n: int, Np: int, Nu: int) -> None:
        nU, nY = n * Nu, n * Np
        a, p = np.arange(nU), np.arange(Np)
        c, e_lo = o.hi_minus_c, o.e_lo  # hi - c, rows [box, inputs, outputs]; lo - c, rows [outputs, box, inputs]
        self.head_full = np.concatenate([a, nU + a])
        self.head_iu = np.concatenate([c + a, c + nU + a])
        self.head_il = np.concatenate([e_lo + nY + a, e_lo + nY + nU + a])
        self.A, self.full, self.iu, self.il, self.ver_M, self.ver_idx, self.ver_bits = [], [], [], [], [], [], []
        for b in range(2 * n):
            side, jnt = divmod(b, n)
            r = p * n + jnt
            self.A.append(ThS[r])
            self.full.append(2 * nU + r)
            self.iu.append(c + 2 * nU + r if side == 0 else np.full(Np, o.inf))
            self.il.append(np.full(Np, o.neg_inf) if side == 0 else e_lo + r)
            self.ver_M.append(ThS[r] * (1.0 if side == 0 else -1.0))
            self.ver_idx.append(o.e_hi + 2 * nU + r if side == 0 else e_lo + r)
            self.ver_bits.append(np.full(Np, 1 << b, dtype=np.int64))


class RowSetQp:
    """The hard QP in delta restricted to the output rows of the (side, joint) flags of
    ``sides_bits`` (the sides (2, n) as bits ``side * n + joint``, side 0 the upper limits), with a warm-started
    backend set up once.

    Rows: [inputs; upper rows of the upper flags; lower rows of the lower flags]; bounds
    gathered from the work vector at ``iu`` / ``il`` into ``bu`` / ``bl``; the output rows
    left out are checked after the solve: ``ver_M delta + w[ver_idx] <= tol`` (``ver_bits``
    names each row's flag; all None when every row is in).

    Args:
        sides_bits: the sides in play, as bits.
        o: the work vector's layout.
        w: the work vector (read for which bounds are finite).
        H: the QP's Hessian, (nU, nU).
        L: the input rows J of eq. 12, (nU, nU).
        ThS: the output rows, (nY, nU).
        n: controlled joints.
        Np: prediction horizon [steps].
        Nu: control horizon [steps].
        solver: ``MpcParams.solver``.
        flags: the engine's :class:`FlagRows` (built here if not given).
    """

    __slots__ = ("flag_bits", "backend", "iu", "il", "bu", "bl", "ver_M", "ver_idx", "ver_bits", "ver_buf", "full_rows")

    flag_bits: np.ndarray
    backend: QpBackend

    def __init__(self, sides_bits: int, o: WorkLayout, w: np.ndarray, H: np.ndarray, L: np.ndarray, ThS: np.ndarray, *,
                 n: int, Np: int, Nu: int, solver: str, flags: FlagRows | None = None) -> None:  # fmt: skip
        t = FlagRows(o, ThS, n=n, Np=Np, Nu=Nu) if flags is None else flags
        # Flags in bit order: the upper sides by joint, then the lower ones (flag-major rows).
        ins = [b for b in range(2 * n) if sides_bits >> b & 1]
        outs = [b for b in range(2 * n) if not sides_bits >> b & 1]
        A = np.vstack([L, *(t.A[b] for b in ins)])
        self.full_rows = np.concatenate([t.head_full, *(t.full[b] for b in ins)])  # each row's index in [z; A z]
        rq = self
        rq.flag_bits = np.array([1 << b for b in ins], dtype=np.int64)
        rq.iu = np.concatenate([t.head_iu, *(t.iu[b] for b in ins)]).astype(np.intp)
        rq.il = np.concatenate([t.head_il, *(t.il[b] for b in ins)]).astype(np.intp)
        rq.bu, rq.bl = np.zeros(rq.iu.size), np.zeros(rq.il.size)
        lo0 = np.where(np.isfinite(w[rq.il]), -1.0, -np.inf)
        hi0 = np.where(np.isfinite(w[rq.iu]), 1.0, np.inf)
        rq.backend = make_backend(solver, H, A, np.zeros(n * Nu), lo0, hi0)
        # Rows left out, checked after the solve: e + (+-ThS) delta <= tol.
        if outs:
            rq.ver_M = np.vstack([t.ver_M[b] for b in outs])
            rq.ver_idx = np.concatenate([t.ver_idx[b] for b in outs]).astype(np.intp)
            rq.ver_bits = np.concatenate([t.ver_bits[b] for b in outs])
            rq.ver_buf = np.zeros(rq.ver_idx.size)
        else:
            rq.ver_M = rq.ver_idx = rq.ver_bits = rq.ver_buf = None
