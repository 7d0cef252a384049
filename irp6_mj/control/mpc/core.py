"""The MPC of one joint subset: state, reference, fallback, diagnostics.

:class:`LinearMpc` is what both controllers (``mpc`` and the hybrid's wrist) drive:
``reset_state``, ``set_reference``, ``step``. It holds the problem
(:class:`~irp6_mj.control.mpc.problem.MpcProblem`, :attr:`LinearMpc.problem`); two engines
solve it, each compiled from the problem's terms:

* :class:`~irp6_mj.control.mpc.fixed.FixedModelMpc`, the fixed (``"initial"``) model
  with exact soft limits: precomputed from the problem's parametric QP;
* :class:`~irp6_mj.control.mpc.varying.VaryingModelMpc`, a model evaluated every step
  (``"current"``, ``"predicted"``), a known torque, or the fixed penalty: the problem's
  QP built every step from the step's model.

:func:`~irp6_mj.control.mpc.controller.build_mpc` picks the engine.

Failures: a solve whose status is not optimal falls back to the previous plan shifted
by one step, clipped to the increment and torque bounds (``stats.qp_fallbacks``,
``stats.fallback_reasons``). :attr:`LinearMpc.inject` holds control steps whose solve is
treated as failed (status :data:`~irp6_mj.control.mpc.records.INJECTED_FAILURE`).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable

import numpy as np

from irp6_mj.control.base import ControllerStats
from irp6_mj.control.mpc.backends import solver_label
from irp6_mj.control.mpc.condensed import CondensedQp, smoothing_factor
from irp6_mj.control.mpc.linearisation import Linearisation
from irp6_mj.control.mpc.model import KnownTorque
from irp6_mj.control.mpc.problem import MpcProblem
from irp6_mj.control.mpc.ranges import JointRanges
from irp6_mj.control.mpc.records import MpcDiagnostics, Reference
from irp6_mj.control.mpc.soft_limits import SoftSolution, StageSolvers, relaxation
from irp6_mj.control.mpc.terms import InputBounds, SlackCost, default_problem
from irp6_mj.control.params import MpcParams
from irp6_mj.model.dynamics import MujocoDynamics

ProblemSpec = MpcProblem | Callable[[MpcProblem], MpcProblem] | None
"""What an engine is asked to solve (:class:`LinearMpc`'s ``problem``)."""


class LinearMpc:
    """The shared part of both engines: limits, weights, state, reference, fallback.

    Args:
        dynamics: the dynamics-terms function (the controller's model).
        Ts: control period [s].
        params: tuning, validated for the joints.
        joints: controlled joints (0-based) of the arm's.
        problem: the problem solved (:class:`~irp6_mj.control.mpc.problem.MpcProblem`),
            or a function of :meth:`default_problem` returning it (a term added or
            changed); default: :meth:`default_problem`. Its terms, not the engines, say
            what the QP is.
    """

    def __init__(self, dynamics: MujocoDynamics, Ts: float, params: MpcParams, joints: Iterable[int],
                 problem: ProblemSpec = None) -> None:  # fmt: skip
        self.joints = np.array(list(joints), dtype=int)
        n = self.n = self.joints.size
        j0 = int(self.joints[0]) if n else 0
        # the joints' columns as a slice where they are contiguous (a view, not a gather)
        self._cols = slice(j0, j0 + n) if np.array_equal(self.joints, np.arange(j0, j0 + n)) else self.joints
        pr, st = params.problem, params.strategy  # what is solved, and how
        self.Np, self.Nu, self.Ts = pr.Np, pr.Nu, Ts
        self.nU, self.nY = n * pr.Nu, n * pr.Np
        self.params, self.strategy = params, st
        self._clipped_reference = pr.reference == "clipped"  # read every step (params.problem builds a record)
        self.nv = dynamics.model.nv
        limits = dynamics.limits  # the arm's: eq. 5 and Table 1 on the IRp-6
        self.tau_max = limits.torque_limit[self.joints].copy()
        self.q_min, self.q_max = limits.q_min[self.joints].copy(), limits.q_max[self.joints].copy()
        du_max = self.tau_max.copy() if pr.du_max is None else np.array(pr.du_max, dtype=float)
        # The actuators' rate limit bounds every increment too: |du| <= rate x Ts.
        self.du_max = np.minimum(du_max, limits.torque_rate_limit[self.joints] * Ts)
        self.psi, self.lam = np.asarray(pr.psi, float), np.asarray(pr.lam, float)
        base = self.default_problem()
        self.problem = base if problem is None else problem(base) if callable(problem) else problem
        self.problem.term(InputBounds)  # every engine needs the three constraint terms
        self.slack_cost: SlackCost = self.problem.term(SlackCost)
        """The soft rows' slack cost (the problem's :class:`~irp6_mj.control.mpc.terms.SlackCost`)."""
        self.alpha = smoothing_factor(Ts, pr.T_ref)
        self.disturbance_gain = float(st.disturbance_gain)
        self.solver, self.solver_name = st.solver, solver_label(st.solver)
        self.linearisation = Linearisation(dynamics, self.joints, pr.Np, st.linearisation, st.linearisation_points)
        self.stats = ControllerStats()
        self.inject: set[int] = set()
        self.diagnostics = MpcDiagnostics(np.zeros(n), np.zeros(n))
        self.last_status = ""
        self._q_now = np.zeros(n)  # the controlled joints' positions at the last step [rad]
        self.ranges = JointRanges(self.q_min, self.q_max)
        """The joints' Table 1 ranges: the projection onto them, and which joints have entered them."""
        self.last_solution: SoftSolution | None = None
        """The last step's plan (None after a fallback or a skipped step)."""
        self.plan = np.zeros(self.nU)
        """Scaled increments z = dU / tau_max of the last step's plan (shifted after a fallback)."""
        from irp6_mj.control.mpc.kernels import first_input  # numba, imported with an engine

        self._first_input = first_input
        (rest := np.zeros((2, self.Np + 2, self.nv))).flags.writeable = False
        self._ref = Reference(*rest)  # q and qd at rest, read-only as set_reference leaves them
        self._stages = StageSolvers(self.solver, fixed_matrices=st.linearisation == "initial")
        """The backends of the stages after an infeasible hard QP (and the time-varying engine's row sets), kept
        between steps, with the stages' starting sides (:attr:`StageSolvers.hints`)."""

    def default_problem(self) -> MpcProblem:
        """The problem of eq. 12 with this MPC's parameters and limits."""
        p = self.params.problem
        return default_problem(psi=self.psi, lam=self.lam, du_max=self.du_max, q_min=self.q_min, q_max=self.q_max,
                               slack_penalty=p.slack_penalty, slack_quadratic=p.slack_quadratic,
                               soft=p.soft_limits != "hard")  # fmt: skip

    # ------------------------------------------------------------------ reference
    def set_reference(self, q_d: np.ndarray, qd_d: np.ndarray | None = None) -> None:
        """Desired positions (and velocities) of all six joints at steps 0, 1, ... (T, 6);
        the last sample is held beyond T.

        With ``MpcParams.reference = "clipped"`` (the default) the controlled joints'
        desired positions are projected onto their Table 1 ranges (the velocities stay as
        given: the engines read desired velocities only of the joints they do not drive),
        and the reference trajectory starts from the measured positions projected the same
        way (:meth:`filter_start`). The cost then tracks the nearest reference the output
        limits allow, so a goal beyond a joint's range does not press the plan against the
        limit rows (docs/reading-the-paper.md, Reading 24).

        .. math:: q_d^{MPC}(k) = P(q_d(k))

        with P the projection (:meth:`~irp6_mj.control.mpc.ranges.JointRanges.project`).
        """
        q_d = np.array(q_d, dtype=float)
        qd_d = np.zeros_like(q_d) if qd_d is None else np.asarray(qd_d, dtype=float)
        if self._clipped_reference:
            q_d[:, self.joints] = self.ranges.project(q_d[:, self.joints])
        pad = self.Np + 1
        q_ref = np.vstack([q_d, np.repeat(q_d[-1:], pad, axis=0)])
        qd_ref = np.vstack([qd_d, np.zeros((pad, q_d.shape[1]))])
        q_ref.flags.writeable = qd_ref.flags.writeable = False  # so is every window of it (desired_window)
        self._ref = Reference(q_ref, qd_ref, q_d.shape[0])
        self._reference_changed()

    def _reference_changed(self) -> None:
        """Hook for engines that precompute reference terms."""

    @property
    def reference(self) -> Reference:
        """The reference of all joints, (q, qd) at steps 0 .. T + Np, the last sample held
        (read-only: :meth:`set_reference` replaces it)."""
        return self._ref

    @property
    def last_relaxation(self) -> np.ndarray:
        """How far each joint lay outside its upper (row 0) and lower (row 1) limit at the
        last step [rad], (2, n): what the relaxed stage allowed it
        (:func:`~irp6_mj.control.mpc.soft_limits.solve_relaxed`)."""
        return relaxation(self._q_now, self.q_min, self.q_max)

    def filter_start(self, q: np.ndarray) -> np.ndarray:
        """Where the reference trajectory starts (the q of
        :func:`~irp6_mj.control.mpc.condensed.reference_trajectory`) for the controlled
        joints' measured positions ``q`` [rad], (n,): ``q`` itself, or with
        ``MpcParams.reference = "clipped"`` its projection onto Table 1, so that a joint
        outside its range is led back to it from its limit rather than from where it
        stands (docs/reading-the-paper.md, Reading 24).

        .. math:: q_{start}(k) = P(q(k))
        """
        return self.ranges.project(q) if self._clipped_reference else q

    @property
    def tolerance_joints(self) -> np.ndarray:
        """The joints ``MpcParams.violation_tol`` is granted to in the least-violation
        stages (:func:`~irp6_mj.control.mpc.soft_limits.solve_relaxed`), (n,) bool: those
        outside their range at the last step that have not been inside it since the run
        began (``reset_state``; an engine switch and a change of the hybrid's split carry
        the record over, joint by joint: :meth:`take_entry_from`). A joint that has entered
        its range and crossed again is held to its least violation
        (docs/reading-the-paper.md, Reading 24)."""
        return self.ranges.outside(self._q_now) & self.ranges.pending

    def take_entry_from(self, old: LinearMpc) -> None:
        """Take over from ``old`` which of this MPC's joints have entered their range (a
        joint ``old`` did not control keeps this MPC's record)."""
        self.ranges.take_from(old.ranges, self.joints, old.joints)

    def _measured(self, q: np.ndarray) -> None:
        """Take the controlled joints' measured positions ``q`` [rad], (n,), of this step."""
        self._q_now = q
        self.ranges.note(q)

    def desired_window(self, k: int) -> np.ndarray:
        """q_d of the controlled joints at steps k..k+Np [rad], (Np + 1, n), read-only (a
        view of the reference where the joints are contiguous)."""
        k = min(k, self._ref.T - 1)
        out = self._ref.q[k : k + self.Np + 1, self._cols]  # a read-only view, or a copy (joints apart)
        if out.flags.writeable:
            out.flags.writeable = False
        return out

    # ------------------------------------------------------------------ state
    def reset_state(self, u_prev: np.ndarray, qd_prev: np.ndarray | None = None, d: np.ndarray | None = None) -> None:
        """Restart from the previous input ``u_prev`` [N m] of the joints, (n,).

        Args:
            u_prev: input applied before the next step [N m], (n,).
            qd_prev: previous velocity measurement (six joints), if any.
            d: disturbance estimate [N m], default the rest assumption (the previous
                input held the arm at rest under the model of the first step).
        """
        raise NotImplementedError

    def carry_state_from(self, old: LinearMpc) -> None:
        """Take over the input, estimate, statistics, diagnostics and injected failures of
        ``old`` (and, between engines that keep them, the last step's model and plan)."""
        self.reset_state(old.u_prev, old.qd_prev, old.d)
        self.stats, self.inject, self.diagnostics = old.stats, old.inject, old.diagnostics
        self.take_entry_from(old)

    def reset_diagnostics(self) -> None:
        """Start a new :class:`MpcDiagnostics` record (a new run)."""
        self.diagnostics = MpcDiagnostics(np.zeros(self.n), np.zeros(self.n))

    @property
    def u_prev(self) -> np.ndarray:
        """The last input [N m] of the joints (a copy)."""
        raise NotImplementedError

    @property
    def d(self) -> np.ndarray:
        """The input-disturbance estimate [N m] (a copy)."""
        raise NotImplementedError

    @property
    def qd_prev(self) -> np.ndarray | None:
        """The previous velocity measurement (six joints), None before the first step."""
        raise NotImplementedError

    accepts_known_torque = False
    """Whether :meth:`step` takes a :class:`~irp6_mj.control.mpc.model.KnownTorque`."""

    def step(self, k: int, q: np.ndarray, qd: np.ndarray, known: KnownTorque | None = None) -> np.ndarray:
        """Torque of the joints [N m], (n,), at control step ``k`` from the measured state
        ``q``, ``qd`` of all six joints; ``known``: torques the model leaves out but the
        caller knows (engines with :attr:`accepts_known_torque` only; build with
        ``known_torque=True``). The returned array is the caller's."""
        raise NotImplementedError

    def planned_inputs(self) -> np.ndarray:
        """The inputs [N m] the last plan holds for steps k+1 .. k+Np after step k, (Np, n):
        u(k) plus the planned increments, the last one held beyond the control horizon."""
        n = self.n
        Z = self.tau_max * self.plan.reshape(self.Nu, n)  # (Nu, n) increments [N m]; row 0 was applied
        u = np.empty((self.Np, n))
        m = min(self.Nu - 1, self.Np)
        u[:m] = self.u_prev + np.cumsum(Z[1 : m + 1], axis=0)
        u[m:] = u[m - 1] if m else self.u_prev
        return u

    def step_qp(self) -> CondensedQp:
        """The hard condensed QP of the last step (eq. 10-13, every row); treat it as
        read-only."""
        raise NotImplementedError

    # ------------------------------------------------------------------ shared pieces
    def _fallback(self, status: str, iterations: int, u_prev: np.ndarray) -> np.ndarray:
        """Safe input: the previous plan shifted by one step, clipped to the bounds."""
        n, stats = self.n, self.stats
        stats.qp_fallbacks += 1
        stats.fallback_reasons.append(status)
        stats.qp_iterations.append(iterations)
        self.last_status = status
        plan = self.plan
        plan[:-n] = plan[n:].copy()
        plan[-n:] = 0.0
        du = np.clip(self.tau_max * plan[:n], -self.du_max, self.du_max)
        u = np.clip(u_prev + du, -self.tau_max, self.tau_max)
        plan[:n] = (u - u_prev) / self.tau_max
        self.last_solution = None
        return u

    def _record(self, sol: SoftSolution) -> None:
        if sol.stage == "hard":  # the limits hold again (no slack): the stages start afresh next time
            self._stages.clear_hints()
            return
        dg = self.diagnostics
        np.maximum(dg.max_slack, sol.slack, out=dg.max_slack)
        if sol.stage in ("least violation", "relaxed"):
            dg.least_violation_steps += 1

    def accept_plan(self, sol: SoftSolution, u_prev: np.ndarray) -> np.ndarray:
        """Record an optimal plan and return its first input (within eq. 5)."""
        self.stats.qp_iterations.append(sol.iterations)
        self.last_status = sol.status
        self.last_solution = sol
        self._record(sol)
        self.plan[:] = sol.z
        return self._first_input(self.tau_max, sol.z, u_prev)
