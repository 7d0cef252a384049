"""Output limits that are kept whenever they can be, and a priority where they cannot.

The Table 1 limits on the predicted outputs are constraints of the MPC, but they cannot
always hold: the paper's start has q4 outside its range, a disturbance can push a joint
out. A soft constraint with a fixed penalty (``soft_limits = "penalty"``, the classic
exact-penalty form, slack s_j >= 0 per joint, cost rho sum(s)) keeps the limits only
while rho exceeds the limit multipliers, which grow with the tracking weights; no single
rho serves every weight. ``soft_limits = "exact"`` (the default) solves instead, in
order of priority (docs/reading-the-paper.md, Reading 24):

0. the **hard QP** (:class:`~irp6_mj.control.mpc.condensed.CondensedQp`, every row a
   hard constraint). If it is feasible its solution is the answer: the plan keeps every
   limit over the horizon, at any weights.
R. Only if it is infeasible, the **relaxed QP** (:func:`relaxed_qp`, :func:`solve_relaxed`):
   every joint inside its range keeps its limits (hard rows); a joint outside (measured
   now) has its violated limit moved to where it stands, so its violation may contract
   as fast as the tracking cost asks, never grow. A joint inside is never pushed out to
   help one outside, and the plan is the tracking cost's own.
1. Only if that is infeasible too (a joint moving out faster than it can stop), the
   **least violation** on the relaxed limits: one slack s_j >= 0 per joint, its largest
   violation over the horizon, and the smallest sum of them subject to the increment and
   input bounds (the limit of the exact l1 penalty as its weight grows; linear in s, a
   quadratic cost would leave small violations in place at no cost);
2. then the **cost at that violation**: the soft QP of the fixed-penalty form (one slack
   per joint, cost ``slack_penalty`` sum(s) + ``slack_quadratic`` ||s||^2) with every
   slack bounded above by the least violation of stage 1's plan plus, for a joint that
   lies outside its range now and has not been inside it since the run began (the start
   outside Table 1 of the paper's q4), ``MpcParams.violation_tol``; any other joint is
   held to its least violation plus at most :data:`VIOLATION_TOL` (the default tolerance,
   ten times the stage's accuracy). A tolerance on a joint inside would be a budget for crossing that the
   tracking spends in full, and the plant adds its model error on top (1 mrad of
   tolerance gave 1.3-3.2 mrad after entry in the acceptance grid).

Each of stages 1-2 may keep the output rows of some (joint, side) pairs only
(:func:`solve_least_violation` with ``sides``): a relaxation of the full stage; a pair
whose dropped rows the stage's plan breaks joins, and the stage runs again, so the answer
is the full stage's. Stage 2 needs only the pairs its own plan presses on.
"""

from __future__ import annotations

from collections.abc import Hashable, Iterable

import numpy as np

from irp6_mj.control.mpc.condensed import CondensedQp
from irp6_mj.control.mpc.slack_qps import (
    REGULARISATION,
    SLACK_TOL,
    VIOLATION_TOL,
    SideRows,
    SlackQp,
    bounded_penalty_qp,
    in_play,
    least_violation_qp,
    penalty_qp,
    side_rows,
    sided_slack_qp,
)
from irp6_mj.control.mpc.stages import (  # noqa: F401 (ROW_TOL, StageSolvers: re-exported with the stages)
    PRIMAL_TOL,
    ROW_TOL,
    SoftSolution,
    StageSolvers,
)


def _stage_key(stage: str, sides: np.ndarray) -> Hashable:
    """A stage's backend key: its name alone for every side, else with the sides in play."""
    return stage if sides.all() else (stage, *np.flatnonzero(sides.ravel()).tolist())


def _active_sides(lam: np.ndarray, nU: int, rows: SideRows, n: int) -> np.ndarray:
    """The output sides (2, n) with a nonzero multiplier in a stage's solution ``lam``."""
    m, ku = rows.joints.size, rows.upper.size
    out_lam = lam[2 * nU + m :]  # [upper rows (ku); lower rows (kl)]
    active = np.zeros((2, n), dtype=bool)
    active[0, rows.upper_joint[out_lam[:ku] != 0.0]] = True
    active[1, rows.lower_joint[out_lam[ku:] != 0.0]] = True
    return active


def solve_least_violation(
    qp: CondensedQp,
    solver: str = "active-set",
    iterations: int = 0,
    stages: StageSolvers | None = None,
    *,
    penalty: float = 1e5,
    quadratic: float = 1e3,
    tolerance: float = VIOLATION_TOL,
    joints: Iterable[int] | None = None,
    sides: np.ndarray | None = None,
    stop_if_kept: bool = False,
    outside: np.ndarray | None = None,
) -> SoftSolution:
    """Stages 1 and 2 of the module docstring on ``qp``.

    With ``joints`` (both their sides) or ``sides`` (a (2, n) mask, :func:`in_play`) each
    stage starts from the output rows of those sides alone, plus those the stage's
    :attr:`StageSolvers.hints` name, and stage 2 also from the sides stage 1's plan
    crosses; a side whose dropped rows the stage's plan violates (by more than
    :data:`ROW_TOL`) joins and the stage runs again. A restricted stage is a relaxation of
    the full one, so a plan that meets the dropped rows is the full stage's plan.

    Args:
        qp: the hard QP (infeasible, or this returns its solution with zero violation).
        solver: backend name (``MpcParams.solver``).
        iterations: iterations already spent on this step (added to the count).
        stages: backends kept between steps (default: cold solves).
        penalty, quadratic: the slacks' cost in stage 2 (``MpcParams.slack_penalty``,
            ``slack_quadratic``).
        tolerance: what stage 2 may add to the least violation of a joint in ``outside``
            [rad] (``MpcParams.violation_tol``); the others get at most
            :data:`VIOLATION_TOL` (the default, the smallest stage 2 solves reliably).
        joints: the joints whose output rows start in play (default every joint).
        sides: the output sides that start in play, (2, n) (instead of ``joints``).
        stop_if_kept: return after stage 1 if its least violation is at most
            :data:`SLACK_TOL` for every joint (stage 1's plan then; the caller solves the
            hard QP, which is feasible to that accuracy).
        outside: the joints that lie outside their range now, (n,) bool (default every
            joint: the tolerance for all).
    """
    stages = stages or StageSolvers(solver)
    n, nU = qp.n, qp.n * qp.Nu
    start = in_play(n, joints, sides)
    its = iterations
    S = start | stages.hints.get("1", False)
    while True:  # stage 1, grown until its plan meets every dropped row
        first = stages.solve(_stage_key("1", S), least_violation_qp(qp, sides=S))
        its += first.iterations
        if not first.ok:
            return SoftSolution(first.x[:nU], np.zeros(n), False, first.status, its, "least violation", first.lam,
                                sides=np.zeros((2, n)))  # fmt: skip
        v = qp.side_violation(first.x[:nU])  # (2, n)
        crossed = v > ROW_TOL
        if not (crossed & ~S).any():
            break
        S |= crossed
    stages.hints["1"] = S.copy()
    s_star = v.max(axis=0)  # the peaks stage 1's plan realises, (n,)
    if stop_if_kept and s_star.max() <= SLACK_TOL:
        return SoftSolution(first.x[:nU], s_star.copy(), True, first.status, its, "least violation", first.lam, s_star,
                            v)  # fmt: skip
    S = start | crossed | stages.hints.get("2", False)
    tol = np.where(np.ones(n, bool) if outside is None else outside, tolerance, min(tolerance, VIOLATION_TOL))
    while True:  # stage 2, grown the same way
        rows = side_rows(n, qp.Np, S)
        second = stages.solve(_stage_key("2", S), bounded_penalty_qp(qp, s_star[rows.joints], penalty, quadratic,
                                                                     tol[rows.joints], sides=S))  # fmt: skip
        its += second.iterations
        z = second.x[:nU]
        v = qp.side_violation(z)
        crossed = v > ROW_TOL
        if not (second.ok and (crossed & ~S).any()):
            break
        S |= crossed
    if second.ok:
        stages.hints["2"] = _active_sides(second.lam, nU, rows, n)
    return SoftSolution(z, v.max(axis=0), second.ok, second.status, its, "least violation", second.lam, s_star, v)


def relaxation(q: np.ndarray, q_min: np.ndarray, q_max: np.ndarray) -> np.ndarray:
    """How far each joint lies outside its upper (row 0) and lower (row 1) limit at the
    measured positions ``q`` [rad], (2, n), >= 0: what :func:`solve_relaxed` allows it."""
    return np.stack([np.maximum(q - q_max, 0.0), np.maximum(q_min - q, 0.0)])


def relaxed_qp(qp: CondensedQp, relax: np.ndarray) -> CondensedQp:
    """``qp`` with each joint's output limits moved out by ``relax`` (2, n) [rad] over the
    whole horizon: a joint outside its range may stay where it is, never go further out."""
    out = qp.output_rows
    upper, lower = qp.upper.copy(), qp.lower.copy()
    upper[out].reshape(qp.Np, qp.n)[:] += relax[0]  # in place through a view: each step p, each joint
    lower[out].reshape(qp.Np, qp.n)[:] -= relax[1]
    return qp._replace(lower=lower, upper=upper)


def solve_relaxed(
    qp: CondensedQp,
    relax: np.ndarray,
    solver: str = "active-set",
    iterations: int = 0,
    stages: StageSolvers | None = None,
    *,
    penalty: float = 1e5,
    quadratic: float = 1e3,
    tolerance: float = VIOLATION_TOL,
    sides: np.ndarray | None = None,
    granted: np.ndarray | None = None,
) -> SoftSolution:
    """What follows an infeasible hard QP ``qp`` (the module docstring's priority):

    1. the **relaxed QP** (:func:`relaxed_qp`), every row hard: the joints inside their
       range keep their limits, those outside (``relax`` > 0, measured now) may come back
       as fast as the tracking asks but not go further out; its plan is stage
       ``"relaxed"``, its ``slack`` the planned violation of Table 1;
    2. if that is infeasible too (a joint moving out faster than it can stop, inside or
       not), the least-violation stages (:func:`solve_least_violation`) on the relaxed QP,
       the tolerance for the joints ``granted`` (n,) bool only (default: those outside,
       ``relax`` > 0; the engines grant it to those outside that have not been inside
       since the run began, :attr:`~irp6_mj.control.mpc.core.LinearMpc.tolerance_joints`).
    """
    stages = stages or StageSolvers(solver)
    its = iterations
    if np.any(relax > 0.0):
        moved = relaxed_qp(qp, relax)
        sol = stages.solve("relaxed", moved)
        its += sol.iterations
        if sol.ok:
            v = qp.side_violation(sol.x)  # the planned violation of Table 1, at most relax (to round-off)
            return SoftSolution(sol.x, v.max(axis=0), True, sol.status, its, "relaxed", sol.lam, sides=v)
        qp = moved
    return solve_least_violation(qp, solver, its, stages, penalty=penalty, quadratic=quadratic, tolerance=tolerance,
                                 sides=sides, outside=relax.max(axis=0) > 0.0 if granted is None else granted)  # fmt: skip


def solve_exact(
    qp: CondensedQp,
    solver: str = "active-set",
    stages: StageSolvers | None = None,
    *,
    penalty: float = 1e5,
    quadratic: float = 1e3,
    tolerance: float = VIOLATION_TOL,
    relax: np.ndarray | None = None,
    granted: np.ndarray | None = None,
) -> SoftSolution:
    """The exact-soft solve of the module docstring: stage 0 on every row, then
    :func:`solve_relaxed` with ``relax`` and ``granted`` (default none measured: the least
    violation, its tolerance granted to every joint).

    With the default ``stages`` every solve is cold: the plain reference the MPC's
    engines are checked against.
    """
    stages = stages or StageSolvers(solver)
    hard = stages.solve("0", qp)
    if hard.ok:
        return SoftSolution(hard.x, np.zeros(qp.n), True, hard.status, hard.iterations, "hard", hard.lam)
    if relax is None:  # nothing measured: the least violation, the tolerance for every joint
        return solve_least_violation(qp, solver, hard.iterations, stages, penalty=penalty, quadratic=quadratic,
                                     tolerance=tolerance)  # fmt: skip
    return solve_relaxed(qp, relax, solver, hard.iterations, stages, penalty=penalty, quadratic=quadratic,
                         tolerance=tolerance, granted=granted)  # fmt: skip


def solve_penalty(
    qp: CondensedQp, penalty: float, quadratic: float, solver: str = "active-set", stages: StageSolvers | None = None
) -> SoftSolution:
    """The fixed-penalty soft QP (``soft_limits = "penalty"``), every row."""
    nU = qp.n * qp.Nu
    sol = (stages or StageSolvers(solver)).solve("penalty", penalty_qp(qp, penalty, quadratic))
    return SoftSolution(sol.x[:nU], sol.x[nU:], sol.ok, sol.status, sol.iterations, "penalty", sol.lam)


__all__ = [
    "PRIMAL_TOL",
    "REGULARISATION",
    "ROW_TOL",
    "SLACK_TOL",
    "VIOLATION_TOL",
    "SideRows",
    "SlackQp",
    "SoftSolution",
    "StageSolvers",
    "bounded_penalty_qp",
    "in_play",
    "least_violation_qp",
    "penalty_qp",
    "side_rows",
    "sided_slack_qp",
    "relaxation",
    "relaxed_qp",
    "solve_exact",
    "solve_least_violation",
    "solve_relaxed",
    "solve_penalty",
]
