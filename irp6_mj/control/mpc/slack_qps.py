"""The QPs of the soft output limits, in x = [z; s]: one slack s_j >= 0 per joint.

Built from the hard :class:`~irp6_mj.control.mpc.condensed.CondensedQp` for the stages of
:mod:`~irp6_mj.control.mpc.soft_limits` (which says what each is for): the fixed-penalty
QP (:func:`penalty_qp`), stage 1's least violation (:func:`least_violation_qp`) and stage
2's cost at that violation (:func:`bounded_penalty_qp`). Each can keep the output rows of
some (joint, side) pairs only (``sides``, :func:`in_play`): :func:`sided_slack_qp` lays
out the rows kept.
"""

from __future__ import annotations

from collections.abc import Iterable
from functools import lru_cache
from typing import NamedTuple

import numpy as np

from irp6_mj.control.mpc.condensed import CondensedQp
from irp6_mj.control.params import DEFAULT_VIOLATION_TOL

SLACK_TOL = 1e-6
"""A joint whose least violation is at most this [rad] counts as keeping its limits; in
stage 2 its slack is bounded by it (the solver's accuracy)."""

VIOLATION_TOL = DEFAULT_VIOLATION_TOL
"""Default of ``MpcParams.violation_tol`` [rad]."""

REGULARISATION = 1e-8
"""Weight of 0.5 ||z||^2 + 0.5 ||s||^2 in stage 1, whose cost is otherwise linear in the
slacks (1 per rad, with z of order one): it makes the stage strictly convex, one dense
solve, where a semidefinite Hessian would need the solver's proximal iterations."""

SLACK_CURVATURE = 2e-6
"""Least curvature of the slack cost in :func:`penalty_qp` (and so stage 2), relative to
the mean of the tracking Hessian's diagonal: 2 ``quadratic`` is raised to this times
mean(diag H). At 3e-7 of it the dual active-set solver (DAQP) reported a feasible QP
primal infeasible, so an accepted ``slack_quadratic`` of 0 ended in the fallback
(measured on the paper's MPC at psi x1 and x100 and on a two-joint case, both
engines); from 1e-6 on every one solved. The default ``slack_quadratic`` (1e3) lies above
the floor wherever mean(diag H) is below 1e9 (the IRp-6's MPC: 5e4 at psi x1, 5e6 at
x100; the test suite's arms up to 5e7), where the floor changes nothing."""


class SlackQp(NamedTuple):
    """A QP in x = [z (nU); s (m)], in the backend convention ``lower <= [x; A x] <= upper``.

    Rows of ``A``: [inputs (nU); output rows minus their slack, upper bounds; output rows
    plus their slack, lower bounds], those of the sides in play (:func:`sided_slack_qp`).
    """

    H: np.ndarray
    f: np.ndarray
    A: np.ndarray
    lower: np.ndarray
    upper: np.ndarray


def in_play(n: int, joints: Iterable[int] | None = None, sides: np.ndarray | None = None) -> np.ndarray:
    """The output sides in play, (2, n) booleans: row 0 the upper limits, row 1 the lower.

    ``sides`` as given (a copy); else both sides of ``joints``; else every side.
    """
    if sides is not None:
        out = np.array(sides, dtype=bool)
        if out.shape != (2, n):
            raise ValueError(f"sides must be (2, n) = (2, {n}) booleans, got shape {out.shape}")
        return out
    out = np.zeros((2, n), dtype=bool)
    out[:, np.arange(n) if joints is None else np.asarray(list(joints), dtype=int)] = True
    return out


class SideRows(NamedTuple):
    """The rows of a slack QP restricted to some output sides (:func:`side_rows`).

    Attributes:
        upper, lower: the output rows (indices into the nY outputs, p-major) whose upper
            (lower) limit is kept, (ku,), (kl,).
        upper_joint, lower_joint: the joint of each of those rows, (ku,), (kl,).
        slack_of: the slack of each joint (its column after z), -1 for a joint without
            one (no side in play), (n,).
        joints: the joints with a slack, ascending, (m,).
    """

    upper: np.ndarray
    lower: np.ndarray
    upper_joint: np.ndarray
    lower_joint: np.ndarray
    slack_of: np.ndarray
    joints: np.ndarray


@lru_cache(maxsize=256)
def _side_rows(n: int, Np: int, key: tuple[bool, ...]) -> SideRows:
    sides = np.array(key, dtype=bool).reshape(2, n)
    joints = np.flatnonzero(sides.any(axis=0))
    slack_of = np.full(n, -1)
    slack_of[joints] = np.arange(joints.size)
    p = n * np.arange(Np)[:, None]
    ju, jl = np.flatnonzero(sides[0]), np.flatnonzero(sides[1])
    out = SideRows((p + ju).ravel(), (p + jl).ravel(), np.tile(ju, Np), np.tile(jl, Np), slack_of, joints)
    for a in out:
        a.flags.writeable = False  # shared by every call with these sides
    return out


def side_rows(n: int, Np: int, sides: np.ndarray) -> SideRows:
    """The rows and slacks of the output ``sides`` in play, (2, n) (read-only arrays)."""
    return _side_rows(n, Np, tuple(in_play(n, None, sides).ravel().tolist()))


class _Layout(NamedTuple):
    """Where :func:`sided_slack_qp` puts each entry, for one (n, Np, Nu, sides)."""

    A_rows: np.ndarray  # the rows of qp.A kept below the inputs: upper sides, then lower
    slack_rows: np.ndarray  # the rows of the slack entries (-1 upper, +1 lower) ...
    slack_cols: np.ndarray  # ... their columns
    slack_signs: np.ndarray  # ... and values
    lower_index: np.ndarray  # lower bounds: indices into [qp.lower; 0; -inf; inf]
    upper_index: np.ndarray  # upper bounds: indices into [qp.upper; 0; -inf; inf]


_CONSTANTS = np.array([0.0, -np.inf, np.inf])
"""Appended to a hard QP's bounds for the entries :class:`_Layout` indexes past them."""
_CONSTANTS.flags.writeable = False


@lru_cache(maxsize=256)
def _layout(n: int, Np: int, Nu: int, key: tuple[bool, ...]) -> _Layout:
    r = _side_rows(n, Np, key)
    nU, nb = n * Nu, 2 * n * Nu + n * Np  # unknowns z; bounds of the hard QP
    m, ku, kl = r.joints.size, r.upper.size, r.lower.size
    zero, minus_inf, plus_inf = nb, nb + 1, nb + 2  # where _CONSTANTS lands
    z, inputs = np.arange(nU), nU + np.arange(nU)
    lower = np.concatenate([z, np.full(m, zero), inputs, np.full(ku, minus_inf), 2 * nU + r.lower])
    upper = np.concatenate([z, np.full(m, plus_inf), inputs, 2 * nU + r.upper, np.full(kl, plus_inf)])
    layout = _Layout(
        A_rows=nU + np.concatenate([r.upper, r.lower]),
        slack_rows=nU + np.arange(ku + kl),
        slack_cols=nU + np.concatenate([r.slack_of[r.upper_joint], r.slack_of[r.lower_joint]]),
        slack_signs=np.concatenate([np.full(ku, -1.0), np.full(kl, 1.0)]),
        lower_index=lower,
        upper_index=upper,
    )
    for a in layout:
        a.flags.writeable = False
    return layout


def sided_slack_qp(qp: CondensedQp, sides: np.ndarray, H_s: np.ndarray, f_s: np.ndarray, H_z: np.ndarray) -> SlackQp:
    """The QP in [z; s], one slack per joint that has a side in play, on the output rows of
    the sides in play only: ``Y - s_j <= q_max`` where joint j's upper side is in play,
    ``Y + s_j >= q_min`` where its lower side is.

    Args:
        qp: the hard QP.
        sides: the output sides in play, (2, n) (:func:`in_play`).
        H_s: slack Hessian, (m, m), m the joints with a side in play.
        f_s: slack linear term, (m,).
        H_z: Hessian of z, (nU, nU).
    """
    lay = _layout(qp.n, qp.Np, qp.Nu, tuple(in_play(qp.n, None, sides).ravel().tolist()))
    nU, m = qp.n * qp.Nu, H_s.shape[0]
    H = np.zeros((nU + m, nU + m))  # blockdiag(H_z, H_s)
    H[:nU, :nU] = H_z
    H[nU:, nU:] = H_s
    A = np.zeros((nU + lay.A_rows.size, nU + m))  # [[inputs, 0], [upper rows, -E_u], [lower rows, E_l]]
    A[:nU, :nU] = qp.A[:nU]
    A[nU:, :nU] = qp.A[lay.A_rows]
    A[lay.slack_rows, lay.slack_cols] = lay.slack_signs
    lower = np.concatenate([qp.lower, _CONSTANTS])[lay.lower_index]
    upper = np.concatenate([qp.upper, _CONSTANTS])[lay.upper_index]
    return SlackQp(H=H, f=np.concatenate([qp.f, f_s]), A=A, lower=lower, upper=upper)


def penalty_qp(qp: CondensedQp, penalty: float, quadratic: float, joints: Iterable[int] | None = None,
               sides: np.ndarray | None = None) -> SlackQp:  # fmt: skip
    """The fixed-penalty soft QP: cost + penalty sum(s) + quadratic ||s||^2 (``"penalty"``;
    2 quadratic at least :data:`SLACK_CURVATURE` mean(diag H)), one slack per joint
    (restricted to ``joints``, or to the output ``sides`` in play, by :func:`sided_slack_qp`)."""
    S = in_play(qp.n, joints, sides)
    m = int(S.any(axis=0).sum())
    hs = max(2.0 * quadratic, SLACK_CURVATURE * float(np.mean(np.diag(qp.H))))  # SLACK_CURVATURE: solvable
    return sided_slack_qp(qp, S, hs * np.eye(m), np.full(m, float(penalty)), qp.H)


def least_violation_qp(
    qp: CondensedQp, joints: Iterable[int] | None = None, sides: np.ndarray | None = None
) -> SlackQp:
    """Stage 1: minimise sum(s) over [z; s] (+ :data:`REGULARISATION` 0.5 ||[z; s]||^2),
    s >= 0 one slack per joint, its largest violation over the horizon (restricted to
    ``joints`` or ``sides`` as :func:`penalty_qp` is)."""
    S = in_play(qp.n, joints, sides)
    nU, m = qp.n * qp.Nu, int(S.any(axis=0).sum())
    problem = sided_slack_qp(qp, S, REGULARISATION * np.eye(m), np.ones(m), REGULARISATION * np.eye(nU))
    return problem._replace(f=np.concatenate([np.zeros(nU), np.ones(m)]))  # no tracking cost: slacks only


def bounded_penalty_qp(
    qp: CondensedQp,
    s_star: np.ndarray,
    penalty: float,
    quadratic: float,
    tolerance: float | np.ndarray = VIOLATION_TOL,
    joints: Iterable[int] | None = None,
    sides: np.ndarray | None = None,
) -> SlackQp:
    """Stage 2: :func:`penalty_qp` with each slack bounded by its joint's least violation
    ``s_star`` (one per joint with a slack, ascending) plus ``tolerance`` [rad] (one
    number, or one per slack) (module docstring of :mod:`~irp6_mj.control.mpc.soft_limits`)."""
    problem = penalty_qp(qp, penalty, quadratic, joints, sides)
    nU, m = qp.n * qp.Nu, len(s_star)
    upper = problem.upper.copy()
    upper[nU : nU + m] = np.where(s_star > SLACK_TOL, s_star + tolerance, SLACK_TOL)
    return problem._replace(upper=upper)
