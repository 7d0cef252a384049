"""Output limits that are kept whenever they can be: a lexicographic (two-stage) solve.

The Table 1 limits on the predicted outputs are constraints of the MPC, but they cannot
always hold: the paper's start has q4 outside its range, a disturbance can push a joint
out. A soft constraint with a fixed penalty (``soft_limits = "penalty"``, the classic
exact-penalty form, slack s_j >= 0 per joint, cost rho sum(s)) keeps the limits only
while rho exceeds the limit multipliers, which grow with the tracking weights; no single
rho serves every weight. ``soft_limits = "exact"`` (the default) solves instead, in
order of priority:

0. the **hard QP** (:class:`~irp6_mj.controllers.mpc.condensed.CondensedQp`, every row
   a hard constraint). If it is feasible its solution is the answer: the plan keeps
   every limit over the horizon, at any weights.
1. Only if it is infeasible, the **least violation**: over the increments, subject to
   their bounds and the input bounds, the smallest sum of squares of the violation at
   every output row (each joint, each step of the horizon) of the joints in play (those
   whose limits the unconstrained plan or the held input would cross; a joint whose
   limits the result crosses joins them, and the stage runs again).
2. then the **cost at that violation**: the hard QP with each output row's bounds
   widened by the violation that stage 1's plan realises there, times
   1 + :data:`VIOLATION_MARGIN`, plus :data:`SLACK_TOL`. Stage 1's plan is a feasible
   point of it, and every joint takes part in it again.

Why per row and why the margin. A single slack per joint, its peak over the horizon,
is too loose: with Nu = 6 the input is held for the last 34 steps, so a joint moving
toward its limit shows a large peak late in the horizon even when braking keeps it
inside now, and stage 2 would let it spend that peak at once. Per row, early rows stay
tight. Bounding each row by exactly its least violation is too strict: the fastest
return of one joint uses every joint's torque through the inertia coupling, and stage 2
would have to repeat that; the margin leaves the other joints room to track.

So the limits hold in the plan whenever they can, at any weights; when they cannot,
the plan's violation is within the margin of the least possible, row by row.
"""

from __future__ import annotations

from collections.abc import Hashable
from typing import NamedTuple

import numpy as np

from irp6_mj.controllers.mpc.backends import QpBackend, QpSolution, make_backend
from irp6_mj.controllers.mpc.condensed import CondensedQp

SLACK_TOL = 1e-6
"""Absolute tolerance [rad] added to the least violation when stage 2 widens the bounds."""

VIOLATION_MARGIN = 0.1
"""Relative margin on the least violation that stage 2 may use (module docstring)."""

REGULARISATION = 1e-8
"""Weight of 0.5 ||z||^2 in stage 1, whose cost is otherwise in the slacks alone. z is
scaled to order one, so the violation it leaves on top of the least one is of order
1e-6 rad; without it the stage is only semidefinite, which the dual active-set solver
handles by slow, fragile proximal iterations."""


class SlackQp(NamedTuple):
    """A QP in x = [z (nU); s (n)], in the backend convention ``lower <= [x; A x] <= upper``.

    Rows of ``A``: [inputs (nU); outputs - E s (nY, upper bounds); outputs + E s (nY,
    lower bounds)], E as :func:`slack_qp` describes.
    """

    H: np.ndarray
    f: np.ndarray
    A: np.ndarray
    lower: np.ndarray
    upper: np.ndarray


class SoftSolution(NamedTuple):
    """The MPC's plan at one step.

    Attributes:
        z: scaled increments dU / tau_max, (nU,).
        slack: largest predicted violation of each joint's limits allowed by the plan
            [rad], (n,); zero when the hard QP was feasible.
        ok: every stage that ran reported an optimal solution.
        status: the failing stage's solver status, or ``"optimal"``.
        iterations: solver iterations of all stages.
        stage: ``"hard"`` (limits kept), ``"least violation"`` (stages 1-2) or
            ``"penalty"``.
        lam: multipliers of the last stage's rows (backend convention), for KKT checks.
    """

    z: np.ndarray
    slack: np.ndarray
    ok: bool
    status: str
    iterations: int
    stage: str
    lam: np.ndarray


def slack_qp(qp: CondensedQp, E: np.ndarray, H_s: np.ndarray, f_s: np.ndarray, H_z: np.ndarray) -> SlackQp:
    """The QP in [z; s]: output rows ``Y - E s <= q_max`` and ``Y + E s >= q_min``.

    Args:
        qp: the hard QP.
        E: which slack relaxes which output row, (nY, m) of zeros and ones (a zero row
            keeps that row hard).
        H_s: slack Hessian, (m, m).
        f_s: slack linear term, (m,).
        H_z: Hessian of z (``qp.H``, or zeros for the least-violation stage).
    """
    nU, nY = qp.n * qp.Nu, qp.n * qp.Np
    m = E.shape[1]
    H = np.block([[H_z, np.zeros((nU, m))], [np.zeros((m, nU)), H_s]])
    Ain, Aout = qp.A[:nU], qp.A[nU:]
    A = np.block([[Ain, np.zeros((nU, m))], [Aout, -E], [Aout, E]])
    out = qp.output_rows
    inf = np.full(nY, np.inf)
    lower = np.concatenate([qp.lower[:nU], np.zeros(m), qp.lower[nU : 2 * nU], -inf, qp.lower[out]])
    upper = np.concatenate([qp.upper[:nU], np.full(m, np.inf), qp.upper[nU : 2 * nU], qp.upper[out], inf])
    return SlackQp(H=H, f=np.concatenate([qp.f, f_s]), A=A, lower=lower, upper=upper)


def per_joint(qp: CondensedQp) -> np.ndarray:
    """E of one slack per joint, on every row of that joint, (nY, n)."""
    return np.kron(np.ones((qp.Np, 1)), np.eye(qp.n))


def penalty_qp(qp: CondensedQp, penalty: float, quadratic: float) -> SlackQp:
    """The fixed-penalty soft QP: cost + penalty sum(s) + quadratic ||s||^2 (``"penalty"``),
    one slack per joint."""
    n = qp.n
    hs = 2.0 * quadratic if quadratic > 0 else 1e-9 * float(np.mean(np.diag(qp.H)))
    return slack_qp(qp, per_joint(qp), hs * np.eye(n), np.full(n, float(penalty)), qp.H)


def least_violation_qp(qp: CondensedQp, joints: np.ndarray) -> SlackQp:
    """Stage 1: over [z; s] minimise 0.5 ||s||^2 (+ :data:`REGULARISATION` 0.5 ||z||^2)
    with q_min <= Y_r + s_r <= q_max for the output rows r of ``joints``.

    s is free in sign: s_r is minus the distance of Y_r from its range (0 inside). The
    other joints' output rows are left out (the caller checks them). Rows of ``A``:
    [inputs (nU); the kept output rows (m)].
    """
    n, Np, nU = qp.n, qp.Np, qp.n * qp.Nu
    rows = np.flatnonzero(np.isin(np.tile(np.arange(n), Np), joints))  # output rows kept
    m = rows.size
    H = np.zeros((nU + m, nU + m))
    H[:nU, :nU] = REGULARISATION * np.eye(nU)
    H[nU:, nU:] = np.eye(m)
    A = np.zeros((nU + m, nU + m))
    A[:nU, :nU] = qp.A[:nU]
    A[nU:, :nU] = qp.A[nU:][rows]
    A[nU:, nU:] = np.eye(m)
    out_lo, out_hi = qp.lower[qp.output_rows][rows], qp.upper[qp.output_rows][rows]
    free = np.full(m, np.inf)
    lower = np.concatenate([qp.lower[:nU], -free, qp.lower[nU : 2 * nU], out_lo])
    upper = np.concatenate([qp.upper[:nU], free, qp.upper[nU : 2 * nU], out_hi])
    return SlackQp(H=H, f=np.zeros(nU + m), A=A, lower=lower, upper=upper)


def row_violation(qp: CondensedQp, z: np.ndarray) -> np.ndarray:
    """Predicted violation of Table 1 at each output row [rad], (nY,)."""
    return qp.violation(z)[qp.output_rows]


def widened_qp(qp: CondensedQp, v_rows: np.ndarray) -> CondensedQp:
    """Stage 2: ``qp`` with each output row's bounds widened by
    ``v_rows (1 + VIOLATION_MARGIN) + SLACK_TOL``.

    No slack variables: the widened bounds are hard, so the Hessian is ``qp.H`` and the
    stage is as well conditioned as the hard QP itself.
    """
    out = qp.output_rows
    widen = v_rows * (1.0 + VIOLATION_MARGIN) + SLACK_TOL
    lower, upper = qp.lower.copy(), qp.upper.copy()
    lower[out] -= widen
    upper[out] += widen
    return qp._replace(lower=lower, upper=upper)


class StageSolvers:
    """The backends of the stages, kept from step to step so each solve is warm-started.

    Args:
        solver: backend name (``MpcParams.solver``).
        fixed_matrices: H and A are the same at every step (the fixed model): only
            the linear term and the bounds are handed over.
    """

    MAX_KEPT = 64
    """Backends kept (the cache is emptied when full)."""

    def __init__(self, solver: str, *, fixed_matrices: bool = False) -> None:
        self.solver = solver
        self.fixed_matrices = fixed_matrices
        self._kept: dict[Hashable, QpBackend] = {}
        self.set_up = 0
        """Backends set up so far."""

    def solve(self, key: Hashable, problem: SlackQp | CondensedQp, *, semidefinite: bool = False) -> QpSolution:
        """Solve ``problem`` on the backend kept under ``key`` (set up on first use).

        Args:
            semidefinite: ``problem.H`` is only positive semidefinite.
        """
        backend = self._kept.get(key)
        if backend is None:
            if len(self._kept) >= self.MAX_KEPT:
                self._kept.clear()
            backend = make_backend(self.solver, problem.H, problem.A, problem.f, problem.lower, problem.upper,
                                   semidefinite=semidefinite)  # fmt: skip
            self._kept[key] = backend
            self.set_up += 1
        elif not self.fixed_matrices:
            backend.replace_matrices(problem.H, problem.A)
        return backend.solve(problem.f, problem.lower, problem.upper)


def solve_least_violation(
    qp: CondensedQp,
    solver: str = "active-set",
    iterations: int = 0,
    stages: StageSolvers | None = None,
) -> SoftSolution:
    """Stages 1 and 2 of the module docstring on ``qp``.

    Args:
        qp: the hard QP (infeasible, or this returns its solution with zero violation).
        solver: backend name (``MpcParams.solver``).
        iterations: iterations already spent on this step (added to the count).
        stages: backends kept between steps (default: cold solves).
    """
    stages = stages or StageSolvers(solver)
    n, nU = qp.n, qp.n * qp.Nu
    z0 = np.linalg.solve(qp.H, -qp.f)  # the unconstrained optimum
    J = np.flatnonzero((qp.output_violation(z0) > 0.0) | (qp.output_violation(np.zeros(nU)) > 0.0))
    its = iterations
    while True:
        first = stages.solve(("1", tuple(J)), least_violation_qp(qp, J))
        its += first.iterations
        if not first.ok:
            return SoftSolution(first.x[:nU], np.zeros(n), False, first.status, its, "least violation", first.lam)
        z1 = first.x[:nU]
        crossed = np.setdiff1d(np.flatnonzero(qp.output_violation(z1) > SLACK_TOL), J)
        if not crossed.size:
            break
        J = np.union1d(J, crossed)
    second = stages.solve("2", widened_qp(qp, row_violation(qp, z1)))
    its += second.iterations
    z = second.x[:nU]
    return SoftSolution(z, qp.output_violation(z), second.ok, second.status, its, "least violation", second.lam)


def solve_exact(qp: CondensedQp, solver: str = "active-set", stages: StageSolvers | None = None) -> SoftSolution:
    """The exact-soft solve of the module docstring: stage 0 on every row.

    With the default ``stages`` every solve is cold: the plain reference the MPC's
    engines are checked against.
    """
    stages = stages or StageSolvers(solver)
    hard = stages.solve("0", qp)
    if hard.ok:
        return SoftSolution(hard.x, np.zeros(qp.n), True, hard.status, hard.iterations, "hard", hard.lam)
    return solve_least_violation(qp, solver, hard.iterations, stages)


def solve_penalty(
    qp: CondensedQp, penalty: float, quadratic: float, solver: str = "active-set", stages: StageSolvers | None = None
) -> SoftSolution:
    """The fixed-penalty soft QP (``soft_limits = "penalty"``), every row."""
    nU = qp.n * qp.Nu
    sol = (stages or StageSolvers(solver)).solve("penalty", penalty_qp(qp, penalty, quadratic))
    return SoftSolution(sol.x[:nU], sol.x[nU:], sol.ok, sol.status, sol.iterations, "penalty", sol.lam)
