"""Output limits that are kept whenever they can be: a lexicographic (two-stage) solve.

The Table 1 limits on the predicted outputs are constraints of the MPC, but they cannot
always hold: the paper's start has q4 outside its range, a disturbance can push a joint
out. A soft constraint with a fixed penalty (``soft_limits = "penalty"``, the classic
exact-penalty form, slack s_j >= 0 per joint, cost rho sum(s)) keeps the limits only
while rho exceeds the limit multipliers, which grow with the tracking weights; no single
rho serves every weight. ``soft_limits = "exact"`` (the default) solves instead, in
order of priority:

0. the **hard QP** (:class:`~irp6_mj.control.mpc.condensed.CondensedQp`, every row
   a hard constraint). If it is feasible its solution is the answer: the plan keeps
   every limit over the horizon, at any weights.
1. Only if it is infeasible, the **least violation**: one slack s_j >= 0 per joint, its
   largest violation over the horizon (q_min - s <= Y <= q_max + s), and the smallest
   sum of them subject to the increment and input bounds (the limit of the exact l1
   penalty as its weight grows). The cost is linear in s: a quadratic one would be
   flat near s = 0, and leave small violations in place at no cost.
2. then the **cost at that violation**: the soft QP of the fixed-penalty form (one slack
   per joint, cost ``slack_penalty`` sum(s) + ``slack_quadratic`` ||s||^2) with every
   slack bounded above by the least violation that stage 1's plan realises, plus
   ``MpcParams.violation_tol`` (:data:`VIOLATION_TOL`, the solver's accuracy): zero, to :data:`SLACK_TOL`, for each
   joint that can keep its limits. Stage 1's plan is a feasible point of it; every
   joint takes part again, and the penalty decides how the plan uses what little room
   the tolerance leaves.

So the result does not depend on the weights: whatever psi, T_ref or penalty, the joints
cross their limits only by the least possible total (the sum over joints of each
joint's largest violation over the horizon), plus ``violation_tol`` for each joint that
must cross. That is a strict priority, and
it can cost tracking: a joint far outside its range (the paper's start) reaches its
least violation one step ahead only with every torque that helps it, other joints'
included through the inertia coupling, and the plan takes them, where the fixed
penalty would trade that last sliver of violation against the other joints' tracking.
A looser bound (``MpcParams.violation_tol``) restores their tracking but lets the
returning joint come back only as fast as the penalty asks; REPRODUCTION.md ("Beyond the
paper") measures the strict form against the fixed penalty.
"""

from __future__ import annotations

from collections.abc import Hashable
from typing import NamedTuple

import numpy as np

from irp6_mj.control.mpc.backends import QpBackend, QpSolution, make_backend
from irp6_mj.control.mpc.condensed import CondensedQp
from irp6_mj.control.params import DEFAULT_VIOLATION_TOL

SLACK_TOL = 1e-6
"""A joint whose least violation is at most this [rad] counts as keeping its limits; in
stage 2 its slack is bounded by it (the solver's accuracy)."""

VIOLATION_TOL = DEFAULT_VIOLATION_TOL
"""Default of ``MpcParams.violation_tol`` [rad]."""

PRIMAL_TOL = 1e-9
"""Bound violation [rad, or torque / tau_max] allowed in an accepted solution."""

ROW_TOL = PRIMAL_TOL
"""A dropped output row (:func:`solve_least_violation` with ``joints``) counts as met up
to this violation [rad]."""

REGULARISATION = 1e-8
"""Weight of 0.5 ||z||^2 + 0.5 ||s||^2 in stage 1, whose cost is otherwise linear in the
slacks (1 per rad, with z of order one): it makes the stage strictly convex, one dense
solve, where a semidefinite Hessian would need the solver's proximal iterations."""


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
        lam: multipliers of the rows the last stage solved with (backend convention;
            a least-violation stage restricted to the joints in play has only their
            output rows), for KKT checks; a hard plan of the plain and varying engines carries those
            of every row of the hard QP, ``[z; A z]`` (zero where a row is inactive).
        least: ``"least violation"`` only: stage 1's least violation of each joint [rad],
            (n,); any entry above :data:`SLACK_TOL` proves the hard QP infeasible.
    """

    z: np.ndarray
    slack: np.ndarray
    ok: bool
    status: str
    iterations: int
    stage: str
    lam: np.ndarray
    least: np.ndarray | None = None


def slack_qp(
    qp: CondensedQp, E: np.ndarray, H_s: np.ndarray, f_s: np.ndarray, H_z: np.ndarray, rows: np.ndarray | None = None
) -> SlackQp:
    """The QP in [z; s]: output rows ``Y - E s <= q_max`` and ``Y + E s >= q_min``.

    Args:
        qp: the hard QP.
        E: which slack relaxes which output row, (nY', m) of zeros and ones (a zero row
            keeps that row hard).
        H_s: slack Hessian, (m, m).
        f_s: slack linear term, (m,).
        H_z: Hessian of z (``qp.H``, or a small regularisation for the least-violation stage).
        rows: the output rows kept (indices into the nY outputs, nY' of them); default all.
    """
    nU = qp.n * qp.Nu
    m = E.shape[1]
    H = np.zeros((nU + m, nU + m))  # blockdiag(H_z, H_s)
    H[:nU, :nU] = H_z
    H[nU:, nU:] = H_s
    out = np.arange(qp.n * qp.Np) if rows is None else np.asarray(rows)
    k = out.size
    A = np.zeros((nU + 2 * k, nU + m))  # [[inputs, 0], [outputs, -E], [outputs, E]]
    A[:nU, :nU] = qp.A[:nU]
    A[nU : nU + k, :nU] = A[nU + k :, :nU] = qp.A[nU:][out]
    A[nU : nU + k, nU:] = -E
    A[nU + k :, nU:] = E
    inf = np.full(k, np.inf)
    lower = np.concatenate([qp.lower[:nU], np.zeros(m), qp.lower[nU : 2 * nU], -inf, qp.lower[2 * nU :][out]])
    upper = np.concatenate([qp.upper[:nU], np.full(m, np.inf), qp.upper[nU : 2 * nU], qp.upper[2 * nU :][out], inf])
    return SlackQp(H=H, f=np.concatenate([qp.f, f_s]), A=A, lower=lower, upper=upper)


def per_joint(qp: CondensedQp, joints: np.ndarray | None = None) -> np.ndarray:
    """E of one slack per joint, on every row of that joint, (nY, n); with ``joints``,
    the output rows of those joints only, (Np len(joints), len(joints))."""
    m = qp.n if joints is None else len(joints)
    return np.kron(np.ones((qp.Np, 1)), np.eye(m))


def output_rows_of(qp: CondensedQp, joints: np.ndarray | None) -> np.ndarray | None:
    """Indices of the output rows (p, j) of ``joints`` into the nY outputs, p-major
    (None: every joint)."""
    if joints is None:
        return None
    return (qp.n * np.arange(qp.Np)[:, None] + np.asarray(joints)[None, :]).ravel()


def penalty_qp(qp: CondensedQp, penalty: float, quadratic: float, joints: np.ndarray | None = None) -> SlackQp:
    """The fixed-penalty soft QP: cost + penalty sum(s) + quadratic ||s||^2 (``"penalty"``),
    one slack per joint (of ``joints`` only, whose output rows alone are kept)."""
    m = qp.n if joints is None else len(joints)
    hs = 2.0 * quadratic if quadratic > 0 else 1e-9 * float(np.mean(np.diag(qp.H)))
    return slack_qp(qp, per_joint(qp, joints), hs * np.eye(m), np.full(m, float(penalty)), qp.H,
                    output_rows_of(qp, joints))  # fmt: skip


def least_violation_qp(qp: CondensedQp, joints: np.ndarray | None = None) -> SlackQp:
    """Stage 1: minimise sum(s) over [z; s] (+ :data:`REGULARISATION` 0.5 ||[z; s]||^2),
    s >= 0 one slack per joint, its largest violation over the horizon (of ``joints``
    only, whose output rows alone are kept)."""
    nU = qp.n * qp.Nu
    m = qp.n if joints is None else len(joints)
    problem = slack_qp(qp, per_joint(qp, joints), REGULARISATION * np.eye(m), np.ones(m), REGULARISATION * np.eye(nU),
                       output_rows_of(qp, joints))  # fmt: skip
    return problem._replace(f=np.concatenate([np.zeros(nU), np.ones(m)]))  # no tracking cost: slacks only


def bounded_penalty_qp(
    qp: CondensedQp,
    s_star: np.ndarray,
    penalty: float,
    quadratic: float,
    tolerance: float = VIOLATION_TOL,
    joints: np.ndarray | None = None,
) -> SlackQp:
    """Stage 2: :func:`penalty_qp` with each joint's slack bounded by its least violation
    ``s_star`` (one per joint of ``joints``) plus ``tolerance`` [rad] (module docstring)."""
    problem = penalty_qp(qp, penalty, quadratic, joints)
    nU, m = qp.n * qp.Nu, len(s_star)
    upper = problem.upper.copy()
    upper[nU : nU + m] = np.where(s_star > SLACK_TOL, s_star + tolerance, SLACK_TOL)
    return problem._replace(upper=upper)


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
        self.solves = 0
        """Solves handed to the backends so far."""

    def solve(self, key: Hashable, problem: SlackQp | CondensedQp) -> QpSolution:
        """Solve ``problem`` on the backend kept under ``key`` (set up on first use).

        A backend that refuses the matrices (DAQP finds H not positive definite to its
        accuracy, at a state far from any the model was meant for) is a failed solve,
        not an error: the status says why, and the MPC falls back.
        """
        backend = self._kept.get(key)
        try:
            if backend is None:
                if len(self._kept) >= self.MAX_KEPT:
                    self._kept.clear()
                backend = make_backend(self.solver, problem.H, problem.A, problem.f, problem.lower, problem.upper)
                self._kept[key] = backend
                self.set_up += 1
            elif not self.fixed_matrices:
                backend.replace_matrices(problem.H, problem.A)
        except ValueError as exc:
            self._kept.pop(key, None)  # set up afresh next time
            return QpSolution(np.zeros(problem.H.shape[0]), False, f"setup failed: {exc}", 0, np.zeros(0))
        self.solves += 1
        return backend.solve(problem.f, problem.lower, problem.upper)


def solve_least_violation(
    qp: CondensedQp,
    solver: str = "active-set",
    iterations: int = 0,
    stages: StageSolvers | None = None,
    *,
    penalty: float = 1e5,
    quadratic: float = 1e3,
    tolerance: float = VIOLATION_TOL,
    joints: np.ndarray | None = None,
) -> SoftSolution:
    """Stages 1 and 2 of the module docstring on ``qp``.

    With ``joints`` the stages start from the output rows and slacks of those joints
    alone (the joints in play); a joint whose dropped rows the plan of a stage violates
    (by more than :data:`ROW_TOL`) joins and the stages run again. The restricted stage is
    a relaxation of the full one, so a plan that meets the dropped rows with zero slack
    is the full stage's plan.

    Args:
        qp: the hard QP (infeasible, or this returns its solution with zero violation).
        solver: backend name (``MpcParams.solver``).
        iterations: iterations already spent on this step (added to the count).
        stages: backends kept between steps (default: cold solves).
        penalty, quadratic: the slacks' cost in stage 2 (``MpcParams.slack_penalty``,
            ``slack_quadratic``).
        tolerance: what stage 2 may add to the least violation [rad]
            (``MpcParams.violation_tol``).
        joints: the joints whose output rows start in play (default every joint).
    """
    stages = stages or StageSolvers(solver)
    n, nU = qp.n, qp.n * qp.Nu
    J = np.arange(n) if joints is None else np.unique(np.asarray(joints, dtype=int))
    its = iterations
    while True:
        sub = None if J.size == n else J
        tag = () if sub is None else tuple(J.tolist())
        first = stages.solve("1" if sub is None else ("1", *tag), least_violation_qp(qp, sub))
        its += first.iterations
        if not first.ok:
            return SoftSolution(first.x[:nU], np.zeros(n), False, first.status, its, "least violation", first.lam)
        s_star = qp.output_violation(first.x[:nU])  # the peaks stage 1's plan realises, (n,)
        kept = np.zeros(n, dtype=bool)
        kept[J] = True
        out = (s_star > ROW_TOL) & ~kept
        if out.any():  # stage 1's plan breaks a dropped joint's rows
            J = np.flatnonzero(kept | out)
            continue
        second = stages.solve("2" if sub is None else ("2", *tag), bounded_penalty_qp(qp, s_star[J], penalty, quadratic,
                                                                            tolerance, sub))  # fmt: skip
        its += second.iterations
        z = second.x[:nU]
        slack = qp.output_violation(z)
        out = (slack > ROW_TOL) & ~kept
        if second.ok and out.any():
            J = np.flatnonzero(kept | out)
            continue
        return SoftSolution(z, slack, second.ok, second.status, its, "least violation", second.lam, s_star)


def solve_exact(
    qp: CondensedQp,
    solver: str = "active-set",
    stages: StageSolvers | None = None,
    *,
    penalty: float = 1e5,
    quadratic: float = 1e3,
    tolerance: float = VIOLATION_TOL,
) -> SoftSolution:
    """The exact-soft solve of the module docstring: stage 0 on every row.

    With the default ``stages`` every solve is cold: the plain reference the MPC's
    engines are checked against.
    """
    stages = stages or StageSolvers(solver)
    hard = stages.solve("0", qp)
    if hard.ok:
        return SoftSolution(hard.x, np.zeros(qp.n), True, hard.status, hard.iterations, "hard", hard.lam)
    return solve_least_violation(qp, solver, hard.iterations, stages, penalty=penalty, quadratic=quadratic,
                                 tolerance=tolerance)  # fmt: skip


def solve_penalty(
    qp: CondensedQp, penalty: float, quadratic: float, solver: str = "active-set", stages: StageSolvers | None = None
) -> SoftSolution:
    """The fixed-penalty soft QP (``soft_limits = "penalty"``), every row."""
    nU = qp.n * qp.Nu
    sol = (stages or StageSolvers(solver)).solve("penalty", penalty_qp(qp, penalty, quadratic))
    return SoftSolution(sol.x[:nU], sol.x[nU:], sol.ok, sol.status, sol.iterations, "penalty", sol.lam)
