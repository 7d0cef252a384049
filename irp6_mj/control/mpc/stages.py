"""The records the soft-limit stages share with the engines: the plan of one step
(:class:`SoftSolution`), the tolerances it is accepted to, and the stages' backends kept
from step to step (:class:`StageSolvers`). The stages themselves are in
:mod:`~irp6_mj.control.mpc.soft_limits`."""

from __future__ import annotations

from collections.abc import Hashable
from typing import NamedTuple

import numpy as np

from irp6_mj.control.mpc.backends import QpBackend, QpSolution, backend_class, kkt_residuals, make_backend
from irp6_mj.control.mpc.condensed import CondensedQp
from irp6_mj.control.mpc.slack_qps import SlackQp

PRIMAL_TOL = 1e-9
"""Bound violation [rad, or torque / tau_max] allowed in an accepted solution."""

DUAL_TOL = 1e-10
"""A multiplier of the wrong sign up to this size is round-off at a degenerate row (the
engines' working-set steps)."""

ROW_TOL = PRIMAL_TOL
"""A dropped output row (:func:`solve_least_violation` with ``joints`` or ``sides``)
counts as met up to this violation [rad]."""


class SoftSolution(NamedTuple):
    """The MPC's plan at one step.

    Attributes:
        z: scaled increments dU / tau_max, (nU,).
        slack: largest predicted violation of each joint's limits allowed by the plan
            [rad], (n,); zero when the hard QP was feasible.
        ok: every stage that ran reported an optimal solution.
        status: the failing stage's solver status, or ``"optimal"``.
        iterations: solver iterations of all stages.
        stage: ``"hard"`` (limits kept), ``"least violation"`` (stages 1-2; stage 1
            alone where :func:`solve_least_violation` stopped with ``stop_if_kept``) or
            ``"penalty"``.
        lam: multipliers of the rows the last stage solved with (backend convention;
            a least-violation stage restricted to the sides in play has only their
            output rows), for KKT checks; a hard plan carries those of every row of the hard QP,
            ``[z; A z]`` (zero where a row is inactive; none for the fixed-model engine's
            unconstrained optimum).
        least: ``"least violation"`` only: stage 1's least violation of each joint [rad],
            (n,); any entry above :data:`SLACK_TOL` proves the hard QP infeasible.
        sides: ``"least violation"`` only: the plan's largest violation of each joint's
            upper (row 0) and lower (row 1) limit [rad], (2, n); ``slack`` is its larger side.
    """

    z: np.ndarray
    slack: np.ndarray
    ok: bool
    status: str
    iterations: int
    stage: str
    lam: np.ndarray
    least: np.ndarray | None = None
    sides: np.ndarray | None = None

    def residuals(self, qp: CondensedQp) -> dict[str, float]:
        """KKT residuals (:func:`~irp6_mj.control.mpc.backends.kkt_residuals`) of a hard
        plan, (z, lam) on the hard QP ``qp`` whose rows ``lam`` holds."""
        return kkt_residuals(qp.H, qp.A, qp.f, qp.lower, qp.upper, self.z, self.lam)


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
        self.hints: dict[str, np.ndarray] = {}
        """Where :func:`solve_least_violation` starts its stages next time, output sides
        (2, n): for stage 1 (``"1"``) every side its last solve needed, for stage 2
        (``"2"``) those active in its last plan. The restricted stages give the full ones'
        answers from any start; a good start saves solves. Stage 1's plan is one of many
        with the least violation (its cost is nearly flat), so a side can be needed
        without being active; its hint therefore only grows, until :meth:`clear_hints`."""

    def clear_hints(self) -> None:
        """Forget :attr:`hints` (the engines call this when a plan keeps every limit, and in
        ``reset_state``)."""
        self.hints.clear()

    def prepare(self, key: Hashable, H: np.ndarray, A: np.ndarray) -> bool:
        """Set up the backend of ``key`` for a QP with Hessian ``H`` (n, n) and rows ``A``
        (m, n) before its first :meth:`solve` (each solve hands over the linear term and
        the bounds), so that the step which first needs it pays no set-up: the fixed
        model's engine knows its relaxed QP's matrices when it is built. Only a backend
        whose set-up does not depend on the data
        (:attr:`~irp6_mj.control.mpc.backends.QpBackend.setup_without_data`: DAQP, not
        OSQP, whose set-up reads the bounds) is prepared, so a prepared solve is the one
        set up by its first solve. A backend already kept stays as it is. Whether one was
        set up."""
        if key not in self._kept and backend_class(self.solver).setup_without_data:
            n, m = H.shape[0], A.shape[0]
            self._kept[key] = make_backend(self.solver, H, A, np.zeros(n), -np.ones(n + m), np.ones(n + m))
            self.set_up += 1
            return True
        return False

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
