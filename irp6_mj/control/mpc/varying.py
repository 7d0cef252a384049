"""The engine of a model evaluated every step (``"current"``, ``"predicted"``; also the
fixed model with a known torque, and either model with the fixed penalty).

Per step: the disturbance update (:mod:`~irp6_mj.control.mpc.estimator`), the model of
the step (:mod:`~irp6_mj.control.mpc.linearisation`), constant on S segments of the
horizon (:class:`~irp6_mj.control.mpc.model.SegmentedHorizon`), its free response and
increment response, and the step's QP from the problem's terms
(:meth:`~irp6_mj.control.mpc.problem.MpcProblem.qp`; the tracking term's Hessian from the
segments' structure, :func:`~irp6_mj.control.mpc.horizon_kernels.segmented_gram`). With exact
soft limits (or hard ones) the step then tries, in order:

1. the last step's active set (the working set an active-set solver would start from):
   the equality-constrained QP on those rows, one KKT solve, accepted if every row holds
   to :data:`~irp6_mj.control.mpc.soft_limits.PRIMAL_TOL` and every multiplier has its
   side's sign; these are the KKT conditions of the full QP, whose optimum is unique (H
   is positive definite), so the answer is the full QP's;
2. the unconstrained optimum, accepted if it meets every row; then the last active set
   with up to three rows added or dropped
   (:func:`~irp6_mj.control.mpc.active_set.repair_working_set`), accepted as in 1;
3. otherwise a solve on the input rows plus the output rows of the (side, joint) pairs
   in play (violated at the unconstrained optimum or active at the last solve); rows left
   out are checked at the solution and added if violated, so the answer is the full QP's.
   A hard QP that is infeasible goes to the relaxed limits and, if need be, the
   least-violation stages (:func:`~irp6_mj.control.mpc.soft_limits.solve_relaxed`); one
   whose infeasibility is certain before any solve (a joint outside its range and an
   output row out of reach of every increment within its bounds,
   :func:`~irp6_mj.control.mpc.kernels.out_of_reach`) goes there unsolved (the fixed-model
   engine, whose backends keep their factors, tries it). A hard plan's active set seeds
   step 1 of the next step. Hard output rows (``OutputBounds(soft=False)``) have no
   relaxed limits: such a step fails (:data:`~irp6_mj.control.mpc.records.HARD_INFEASIBLE`)
   and the MPC falls back.

Steps 1-2 run compiled (:mod:`~irp6_mj.control.mpc.kernels`) on the built QP. A step
whose H has no Cholesky factor (not the positive definite H the problem asks for) skips
them and goes to 3 from the last solve's pairs: the solver refuses it, the MPC falls back.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from irp6_mj.control.mpc.condensed import CondensedQp, reference_trajectory
from irp6_mj.control.mpc.core import LinearMpc
from irp6_mj.control.mpc.estimator import disturbance_update, rest_disturbance
from irp6_mj.control.mpc.linearisation import HorizonModel
from irp6_mj.control.mpc.model import KnownTorque, Rollout, SegmentedHorizon
from irp6_mj.control.mpc.problem import MpcProblem, ParametricQp, Prediction
from irp6_mj.control.mpc.records import HARD_INFEASIBLE, INJECTED_FAILURE
from irp6_mj.control.mpc.row_sets import solve_on_sides
from irp6_mj.control.mpc.soft_limits import PRIMAL_TOL, SoftSolution, solve_penalty, solve_relaxed
from irp6_mj.control.mpc.stages import DUAL_TOL
from irp6_mj.control.params import MpcParams
from irp6_mj.model.dynamics import MujocoDynamics

__all__ = ["DUAL_TOL", "VaryingModelMpc"]


class VaryingModelMpc(LinearMpc):
    """The MPC of :mod:`~irp6_mj.control.mpc.core` with the QP built every step (module
    docstring). Args: as :class:`~irp6_mj.control.mpc.core.LinearMpc`."""

    accepts_known_torque = True

    def __init__(self, dynamics: MujocoDynamics, Ts: float, params: MpcParams, joints: Iterable[int],
                 problem: MpcProblem | None = None) -> None:  # fmt: skip
        super().__init__(dynamics, Ts, params, joints, problem)
        from irp6_mj.control.mpc import active_set, horizon_kernels, kernels  # numba, imported with the first engine

        self._k, self._hk, self._repair = kernels, horizon_kernels, active_set.repair_working_set
        n, Nu, nU = self.n, self.Nu, self.nU
        hz = self._horizon = SegmentedHorizon(self.Np, Nu, Ts, self.linearisation.steps)
        self._Wq, self._Wv = np.ascontiguousarray(hz.Wq), np.ascontiguousarray(hz.Wv)  # (S, Np, Nu)
        self._G4 = np.ascontiguousarray(np.einsum("spl,tpm->lmst", hz.Wq, hz.Wq))  # (Nu, Nu, S, S): W_s' W_t
        self._ThS_fixed = None  # the fixed model's increment response, if the model never changes
        if self.linearisation.mode == "initial":
            self._ThS_fixed = np.empty((self.nY, nU))
            self._hk.scaled_theta(self.linearisation.initial.Minv_s * self.tau_max, self._Wq, self._ThS_fixed)
        self._L, self._z0, self._z, self._lam_w = np.empty((nU, nU)), np.empty(nU), np.empty(nU), np.empty(nU)
        # the step's buffers, written in place every step (the step's QP reads them until the next step)
        self._ThS, self._gram_out = np.empty((self.nY, nU)), np.empty((nU, nU))
        self._free = Rollout(q=np.empty((self.Np, n)), qd=np.empty((self.Np, n)))
        self._T = np.empty((self.linearisation.steps.size, n, n))  # M_s^-1 diag(tau_max) of the step's model
        self._penalty, self._predicts = params.problem.soft_limits == "penalty", self.linearisation.mode == "predicted"
        self._no_rows = (np.empty(0, dtype=np.int64), np.empty(0))
        self._active = np.zeros((2, n), dtype=bool)  # the output sides active at the last hard solve
        self._rows_w, self._sides_w = np.zeros(nU, dtype=np.int64), np.zeros(nU)  # the working set repaired
        self._iv = np.array([0, 3], dtype=np.int64)  # its size, most rows added or dropped in one step
        self.reset_state(np.zeros(n))

    def reset_state(self, u_prev: np.ndarray, qd_prev: np.ndarray | None = None, d: np.ndarray | None = None) -> None:
        self.ranges.restart()
        self._u_prev = np.array(u_prev, dtype=float)
        b0 = self.linearisation.initial.bias_s[0]
        self._d = rest_disturbance(b0, self._u_prev) if d is None else np.array(d, dtype=float)
        self._rest_pending = d is None  # the first step's own model then sets the rest estimate
        self._qd_prev = None if qd_prev is None else np.array(qd_prev, dtype=float)
        self._model_prev: HorizonModel = self.linearisation.initial  # the model of the last step
        self._predicted: np.ndarray | None = None  # (S, 2, n): the last plan's states at the next step's points
        self._last_plan: tuple | None = None  # (T, z, q_free, qd_free) of the last plan, for predicted_states
        # (T and the free response are the engine's buffers: the next step overwrites them and replaces the record)
        self._working: tuple[np.ndarray, np.ndarray] | None = None  # rows and sides active in the last plan
        self._hard = True  # the last plan kept every limit (a working set is worth repairing)
        self._active[:] = False
        self._stages.clear_hints()
        self._step: ParametricQp | None = None  # the last step's QP (theta = [1])
        self._qp: CondensedQp | None = None  # ... as a record, built from it on demand (step_qp)
        self.last_solution = None
        self.plan[:] = 0.0

    def carry_state_from(self, old: LinearMpc) -> None:
        super().carry_state_from(old)
        if isinstance(old, VaryingModelMpc) and old.Np == self.Np and np.array_equal(old.joints, self.joints):
            self._model_prev = old.last_model  # the model the last step predicted with
            if np.array_equal(old.linearisation.steps, self.linearisation.steps):
                self._predicted = old._predicted  # never written after its step
                self._last_plan = None if old._last_plan is None else tuple(np.array(a) for a in old._last_plan)

    @property
    def u_prev(self) -> np.ndarray:
        return self._u_prev.copy()

    @property
    def d(self) -> np.ndarray:
        return self._d.copy()

    @property
    def qd_prev(self) -> np.ndarray | None:
        return None if self._qd_prev is None else self._qd_prev.copy()

    def step_qp(self) -> CondensedQp:
        if self._step is None:
            raise RuntimeError("step_qp() needs a step first: call step()")
        if self._qp is None:
            self._qp = self._step.at()
        return self._qp

    @property
    def last_model(self) -> HorizonModel:
        """The prediction model of the last step."""
        return self._model_prev

    @property
    def predicted_states(self) -> np.ndarray | None:
        """``"predicted"`` only: the last plan's states [q; qd] at k+1 .. k+Np, (Np, 2, n)
        (the step itself computes only the rows at the next step's evaluation points, the
        same numbers)."""
        if self._last_plan is None:
            return None
        out = np.empty((self.Np, 2, self.n))
        self._hk.predicted_states(self._last_plan[0], self._Wq, self._Wv, *self._last_plan[1:], out)
        return out

    # ------------------------------------------------------------------ the step
    def _model_at(self, k: int, q: np.ndarray, qd: np.ndarray, known: KnownTorque | None) -> HorizonModel:
        lin, others = self.linearisation, None
        if lin.mode != "initial" and self._predicted is not None and self.n < self.nv:
            if known is not None and known.states is not None:  # the caller's prediction of the other joints
                others = known.states[lin.steps]
            else:  # the other joints follow their desired trajectory
                kk = np.minimum(k + lin.steps, self._ref.q.shape[0] - 1)
                others = np.stack((self._ref.q[kk], self._ref.qd[kk]), axis=1)
        return lin.along(q, qd, self._predicted, others)

    def step(self, k: int, q: np.ndarray, qd: np.ndarray, known: KnownTorque | None = None) -> np.ndarray:
        J, Np, n = self.joints, self.Np, self.n
        if known is not None and known.horizon.shape != (Np, n):  # before the step changes any state
            raise ValueError(f"known.horizon must be (Np, n) = {(Np, n)}, got {known.horizon.shape}")
        qJ, qdJ = q[J], qd[J]
        self._measured(qJ)
        if self._qd_prev is not None:
            mp = self._model_prev
            u_acted = self._u_prev if known is None or known.previous is None else self._u_prev + known.previous
            self._d = disturbance_update(self._d, qdJ, self._qd_prev[J], u_acted, mp.M_s[0], mp.bias_s[0],
                                         self.Ts, self.disturbance_gain)  # fmt: skip
        self._qd_prev = np.array(qd, dtype=float)
        model = self._model_prev = self._model_at(k, q, qd, known)
        u_prev = self._u_prev
        if self._rest_pending:  # rest under the model of this first step, not the initial one
            self._d = rest_disturbance(model.bias_s[0], u_prev)
            self._rest_pending = False
        free, T, hz = self._free, self._T, self._horizon
        # the free response (u held at u(k-1)), T = M_s^-1 diag(tau_max) and the increment response Theta_S
        ThS = self._ThS if self._ThS_fixed is None else self._ThS_fixed
        self._hk.step_responses(qJ, qdJ, model.Minv_s, u_prev, model.bias_s, self._d, self.tau_max, hz.Vq, hz.Vv,
                                self._Wq, self.Ts, free.q, free.qd, T, ThS, self._ThS_fixed is None)  # fmt: skip
        if known is not None:  # the known torque's response adds to the free response
            extra = hz.known_response(model.Minv_s, known.horizon)
            free = Rollout(q=free.q + extra.q, qd=free.qd + extra.qd)
        q_ref = reference_trajectory(self.desired_window(k), self.filter_start(qJ), self.alpha)
        pred = Prediction.evaluated(ThS, free.q, q_ref, u_prev, self.tau_max, Np, self.Nu, self._gram)
        self._step = self.problem.parametric(pred)  # this step's QP; built as a record on demand
        self._qp = None
        if k in self.inject:
            u = self._fallback(INJECTED_FAILURE, 0, u_prev)
        else:
            u = self._plan(u_prev)
        if self._predicts:  # the next step's model reads the plan's states at its points only
            steps = self.linearisation.steps
            at = np.empty((steps.size, 2, n))
            self._hk.predicted_states_at(T, self._Wq, self._Wv, self.plan, free.q, free.qd, steps, at)
            self._predicted, self._last_plan = at, (T, self.plan.copy(), free.q, free.qd)
        self._u_prev = u
        return u.copy()

    def _gram(self, psi: np.ndarray) -> np.ndarray:
        """Theta_S' diag(psi) Theta_S of this step's model (the engine's buffer, overwritten
        by the next step)."""
        out = self._gram_out
        self._hk.segmented_gram(self._T, psi, self._G4, out)
        return out

    # ------------------------------------------------------------------ the plan
    def _plan(self, u_prev: np.ndarray) -> np.ndarray:
        """The step's QP solved: the first input of its plan (or the fallback's)."""
        stages, dg = self._stages, self.diagnostics
        solves0, set_up0 = stages.solves, stages.set_up
        soft = self._step.rows[2].soft  # hard output rows: the hard QP alone, whatever soft_limits says
        sol = self._solve_penalty(self.step_qp()) if self._penalty and soft else self._solve_exact()
        dg.backend_solves += stages.solves - solves0
        dg.row_sets += stages.set_up - set_up0
        return self.accept_plan(sol, u_prev) if sol.ok else self._fallback(sol.status, sol.iterations, u_prev)

    def _solve_penalty(self, qp: CondensedQp) -> SoftSolution:
        self.stats.qp_solves += 1
        slack = self.slack_cost
        sol = solve_penalty(qp, slack.penalty, slack.quadratic, self.solver, self._stages)
        if sol.ok:
            n, Np, nU, nY = self.n, self.Np, self.nU, self.nY
            lam = sol.lam[nU + n + nU :]  # output rows: [upper (nY); lower (nY)]
            mult = np.abs(lam[:nY]).reshape(Np, n).sum(axis=0) + np.abs(lam[nY:]).reshape(Np, n).sum(axis=0)
            ratio = np.where(sol.slack <= PRIMAL_TOL, mult / slack.penalty, 0.0)
            np.maximum(self.diagnostics.max_multiplier_ratio, ratio, out=self.diagnostics.max_multiplier_ratio)
        return sol

    def _solve_exact(self) -> SoftSolution:
        n, nU, nrows = self.n, self.nU, 2 * self.nU + self.nY
        rows, sides = self._no_rows if self._working is None else self._working
        k, step = self._k, self._step
        lower, upper = step.bounds()
        code = k.plan_step(step.H, step.linear(), step.rows[1].G, step.rows[2].G, lower, upper, rows, sides, PRIMAL_TOL,
                           DUAL_TOL, self._L, self._z0, self._z, self._lam_w)  # fmt: skip
        its = 1
        # The working set, rows added or dropped (active_set); a working set has at most nU rows (an OSQP plan's
        # inexact multipliers can name more: no working set to repair, the solver decides).
        if code == k.PLAN_NEEDS_SOLVER and self._hard and rows.size <= nU:
            m = rows.size
            self._rows_w[:m], self._sides_w[:m], self._iv[0] = rows, sides, m
            its = self._repair(self._L, self._z0, step.rows[1].G, step.rows[2].G, lower, upper, self._rows_w,
                               self._sides_w, self._iv, PRIMAL_TOL, DUAL_TOL, self._z, self._lam_w)  # fmt: skip
            if its > 0:
                code, rows, sides = k.PLAN_WORKING_SET, self._rows_w[: self._iv[0]], self._sides_w[: self._iv[0]]
        if code == k.PLAN_WORKING_SET:
            self.stats.qp_solves += 1
            lam, keep_rows, keep_sides = k.accepted_working_set(rows, sides, self._lam_w[: rows.size], nU, n, nrows,
                                                                self._active)  # fmt: skip
            self._working, self._hard = (keep_rows, keep_sides), True
            return SoftSolution(self._z.copy(), np.zeros(n), True, "optimal", its, "hard", lam)
        if code == k.PLAN_UNCONSTRAINED:
            self.stats.qp_skipped += 1
            self._working, self._hard = None, True
            self._active[:] = False
            return SoftSolution(self._z.copy(), np.zeros(n), True, "optimal", 0, "hard", np.zeros(nrows))
        qp = self.step_qp()
        if code == k.PLAN_NEEDS_SOLVER:  # the unconstrained optimum z0 breaks a row: those rows are in play
            r = qp.rows(self._z0)
            over, under = r - qp.upper, qp.lower - r
        else:  # PLAN_NOT_DEFINITE: no Cholesky factor of H, so no optimum to trust; the solver decides
            over = under = np.full(qp.lower.size, -np.inf)
        self.stats.qp_solves += 1
        sol = self._solve_hard_or_least(qp, over, under)
        self._hard = sol.ok and sol.stage == "hard"
        self._working = (np.flatnonzero(sol.lam), np.sign(sol.lam[np.flatnonzero(sol.lam)])) if self._hard else None
        return sol

    def _solve_hard_or_least(self, qp: CondensedQp, over: np.ndarray, under: np.ndarray) -> SoftSolution:
        """Step 3 of the module docstring, from the rows' excess over the upper bounds and
        shortfall below the lower ones at the unconstrained optimum."""
        out = qp.output_rows
        shape = (self.Np, self.n)
        violated = np.stack(
            [(over[out] > 0.0).reshape(shape).any(axis=0), (under[out] > 0.0).reshape(shape).any(axis=0)]
        )
        tol, slack = self.strategy.violation_tol, self.slack_cost
        relax = self.last_relaxation
        sides, its = violated | self._active, 0
        # A joint outside its range and an output row out of reach of every increment within its bounds: the hard
        # QP is infeasible (kernels.out_of_reach), and the step goes to the relaxed limits without solving it.
        reach = not (relax.any() and self._k.out_of_reach(qp.A[self.nU :], qp.lower, qp.upper, self.nU, PRIMAL_TOL))
        if reach:
            sol, sides, its = solve_on_sides(qp, sides, self._stages)
            if sol is not None:
                self._active = sides
                return sol
        # The hard QP (restricted, hence also the full one) is infeasible, or the solver
        # failed: the relaxed limits, then the least violation, from the pairs in play.
        self._active[:] = False
        if not self._step.rows[2].soft:  # hard output rows: no plan keeps them, the step fails
            why = f"{HARD_INFEASIBLE} ({'infeasible or the solver failed' if reach else 'out of reach'})"
            return SoftSolution(np.zeros(self.nU), np.zeros(self.n), False, why, its, "hard", np.zeros(0))
        sol = solve_relaxed(qp, relax, self.solver, its, self._stages, penalty=slack.penalty,
                            quadratic=slack.quadratic, tolerance=tol, sides=sides,
                            granted=self.tolerance_joints)  # fmt: skip
        return sol
