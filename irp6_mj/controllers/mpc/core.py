"""The MPC of one joint subset: state, reference, fallback, and the plain engine.

:class:`LinearMpc` is what both controllers (``mpc`` and the hybrid's wrist) drive:
``reset_state``, ``set_reference``, ``step``. Two engines implement its step:

* :class:`PlainMpc` builds the condensed QP of eq. 10-13 every step
  (:class:`~irp6_mj.controllers.mpc.condensed.CondensedQpBuilder`) from the model of
  :mod:`~irp6_mj.controllers.mpc.linearisation`, any mode, and solves it with the soft
  limits of :mod:`~irp6_mj.controllers.mpc.soft_limits`;
* :class:`~irp6_mj.controllers.mpc.fast.FastMpc`, for the fixed (``"initial"``) model
  with exact soft limits: the same answers from precomputed matrices.

:func:`~irp6_mj.controllers.mpc.controller.build_mpc` picks the engine. Per step: the disturbance update
(:mod:`~irp6_mj.controllers.mpc.estimator`), the unconstrained optimum (if it meets
every row it is the QP's solution and no solver runs), otherwise a solve on the input
rows plus the output rows of the (joint, side) pairs in play (violated at the
unconstrained optimum or active at the last solve); rows left out are checked at the
solution and added if violated, so the answer is the full QP's. A hard QP that is
infeasible goes to the least-violation stages.

Failures: a solve whose status is not optimal falls back to the previous plan shifted
by one step, clipped to the increment and torque bounds (``stats.qp_fallbacks``,
``stats.fallback_reasons``). :attr:`LinearMpc.inject` holds control steps whose solve is
treated as failed (status :data:`INJECTED_FAILURE`).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np

from irp6_mj.config import MpcParams
from irp6_mj.controllers.base import ControllerStats
from irp6_mj.controllers.mpc.condensed import (
    CondensedQp,
    CondensedQpBuilder,
    reference_trajectory,
    smoothing_factor,
)
from irp6_mj.controllers.mpc.estimator import disturbance_update, rest_disturbance
from irp6_mj.controllers.mpc.linearisation import HorizonModel, Linearisation
from irp6_mj.controllers.mpc.model import Rollout, SegmentedHorizon
from irp6_mj.controllers.mpc.soft_limits import (
    SlackQp,
    SoftSolution,
    StageSolvers,
    solve_least_violation,
    solve_penalty,
)
from irp6_mj.dynamics import MujocoDynamics
from irp6_mj.params import PAPER

INJECTED_FAILURE = "injected failure"
"""Status text recorded for a solve failed on purpose (:attr:`LinearMpc.inject`)."""

PRIMAL_TOL = 1e-9
"""Bound violation [rad, or torque / tau_max] allowed in an accepted solution."""


@dataclass
class MpcDiagnostics:
    """What the MPC saw over a run.

    Attributes:
        max_slack: largest planned violation of each joint's limits [rad], (n,): nonzero
            only at steps whose hard QP was infeasible (or, with ``"penalty"``, where the
            penalty let the plan cross).
        least_violation_steps: steps whose hard QP was infeasible (stages 1-2 ran).
        max_multiplier_ratio: ``"penalty"`` only: the largest sum of a joint's output-bound
            multipliers over ``slack_penalty`` at zero slack (the penalty is exact while
            it stays below 1), (n,).
        backend_solves: QPs handed to a backend, row sets and least-violation stages alike
            (a step may need several).
        row_sets: QP backends set up (row sets and stages; each is kept and warm-started).
    """

    max_slack: np.ndarray
    max_multiplier_ratio: np.ndarray
    least_violation_steps: int = 0
    backend_solves: int = 0
    row_sets: int = 0


@dataclass
class _Reference:
    q: np.ndarray  # (T + Np + 1, 6) desired positions, last one held
    qd: np.ndarray  # (T + Np + 1, 6) desired velocities
    T: int = field(default=1)


class LinearMpc:
    """The shared part of both engines: limits, weights, state, reference, fallback.

    Args:
        dynamics: the dynamics-terms function (the controller's model).
        Ts: control period [s].
        params: tuning, validated for the joints.
        joints: controlled joints (0-based) of the six.
    """

    def __init__(self, dynamics: MujocoDynamics, Ts: float, params: MpcParams, joints: Iterable[int]) -> None:
        self.joints = np.array(list(joints), dtype=int)
        n = self.n = self.joints.size
        self.Np, self.Nu, self.Ts = params.Np, params.Nu, Ts
        self.nU, self.nY = n * params.Nu, n * params.Np
        self.params = params
        self.nv = dynamics.model.nv
        self.tau_max = PAPER.torque_limit[self.joints].copy()
        self.q_min = PAPER.q_min[self.joints].copy()
        self.q_max = PAPER.q_max[self.joints].copy()
        self.du_max = self.tau_max.copy() if params.du_max is None else np.array(params.du_max, dtype=float)
        self.psi = np.asarray(params.psi, float)
        self.lam = np.asarray(params.lam, float)
        self.alpha = smoothing_factor(Ts, params.T_ref)
        self.disturbance_gain = float(params.disturbance_gain)
        self.solver = params.solver
        self.solver_name = {"active-set": "active-set (daqp)", "osqp": "osqp"}[params.solver]
        self.linearisation = Linearisation(dynamics, self.joints, params.Np, params.linearisation,
                                           params.linearisation_points)  # fmt: skip
        self.stats = ControllerStats()
        self.inject: set[int] = set()
        self.diagnostics = MpcDiagnostics(np.zeros(n), np.zeros(n))
        self.last_status = ""
        self.last_solution: SoftSolution | None = None
        """The last step's plan (None after a fallback or a skipped step)."""
        self.plan = np.zeros(self.nU)
        """Scaled increments z = dU / tau_max of the last step's plan (shifted after a fallback)."""
        self._ref = _Reference(np.zeros((self.Np + 2, self.nv)), np.zeros((self.Np + 2, self.nv)))

    # ------------------------------------------------------------------ reference
    def set_reference(self, q_d: np.ndarray, qd_d: np.ndarray | None = None) -> None:
        """Desired positions (and velocities) of all six joints at steps 0, 1, ... (T, 6);
        the last sample is held beyond T."""
        q_d = np.asarray(q_d, dtype=float)
        qd_d = np.zeros_like(q_d) if qd_d is None else np.asarray(qd_d, dtype=float)
        pad = self.Np + 1
        self._ref = _Reference(np.vstack([q_d, np.repeat(q_d[-1:], pad, axis=0)]),
                               np.vstack([qd_d, np.zeros((pad, q_d.shape[1]))]), q_d.shape[0])  # fmt: skip
        self._reference_changed()

    def _reference_changed(self) -> None:
        """Hook for engines that precompute reference terms."""

    def desired_window(self, k: int) -> np.ndarray:
        """q_d of the controlled joints at steps k..k+Np [rad], (Np + 1, n)."""
        k = min(k, self._ref.T - 1)
        return self._ref.q[k : k + self.Np + 1, self.joints]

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

    def step(self, k: int, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Torque of the joints [N m], (n,), at control step ``k`` from the measured state
        ``q``, ``qd`` of all six joints. The returned array is the caller's."""
        raise NotImplementedError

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
        dg = self.diagnostics
        np.maximum(dg.max_slack, sol.slack, out=dg.max_slack)
        if sol.stage == "least violation":
            dg.least_violation_steps += 1

    def _accept(self, sol: SoftSolution, u_prev: np.ndarray) -> np.ndarray:
        """Record an optimal plan and return its first input (within eq. 5)."""
        self.stats.qp_iterations.append(sol.iterations)
        self.last_status = sol.status
        self.last_solution = sol
        self._record(sol)
        self.plan[:] = sol.z
        u = u_prev + self.tau_max * sol.z[: self.n]
        return np.clip(u, -self.tau_max, self.tau_max)  # round-off: the solver meets |u| <= tau to 1e-9


class PlainMpc(LinearMpc):
    """The engine that builds the QP of eq. 10-13 every step (any linearisation, both
    soft-limit forms). See the module docstring."""

    def __init__(self, dynamics: MujocoDynamics, Ts: float, params: MpcParams, joints: Iterable[int]) -> None:
        super().__init__(dynamics, Ts, params, joints)
        self._single = SegmentedHorizon(self.Np, self.Nu, Ts, np.array([0]))  # one segment: a model held
        self._horizon = SegmentedHorizon(self.Np, self.Nu, Ts, self.linearisation.steps)
        self._fixed_theta = self._single.theta(self.linearisation.initial.Minv_s)
        self._u_prev = np.zeros(self.n)
        self._d = np.zeros(self.n)
        self._qd_prev: np.ndarray | None = None
        self._model_prev: HorizonModel = self.linearisation.initial  # the model of the last step
        self._predicted: np.ndarray | None = None  # (Np, 2, n): the last plan's states k+1..k+Np
        self._sticky = np.zeros((2, self.n), dtype=bool)  # (side, joint) active at the last solve
        self._qp: CondensedQp | None = None
        self._builder = CondensedQpBuilder(n=self.n, Np=self.Np, Nu=self.Nu, psi=self.psi, lam=self.lam,
                                           tau_max=self.tau_max, du_max=self.du_max, q_min=self.q_min,
                                           q_max=self.q_max)  # fmt: skip
        self._joint_of_row = np.tile(np.arange(self.n), self.Np)  # output row r = p n + j belongs to joint j
        self._stages = StageSolvers(self.solver, fixed_matrices=self.linearisation.mode == "initial")
        self.reset_state(np.zeros(self.n))

    def reset_state(self, u_prev: np.ndarray, qd_prev: np.ndarray | None = None, d: np.ndarray | None = None) -> None:
        self._u_prev = np.array(u_prev, dtype=float)
        b0 = self.linearisation.initial.bias_s[0]
        self._d = rest_disturbance(b0, self._u_prev) if d is None else np.array(d, dtype=float)
        self._rest_pending = d is None  # the first step's own model then sets the rest estimate
        self._qd_prev = None if qd_prev is None else np.array(qd_prev, dtype=float)
        self._model_prev = self.linearisation.initial
        self._predicted = None
        self._sticky[:] = False
        self._qp = None
        self.last_solution = None
        self.plan[:] = 0.0

    def carry_state_from(self, old: LinearMpc) -> None:
        super().carry_state_from(old)
        if isinstance(old, PlainMpc) and old.Np == self.Np and np.array_equal(old.joints, self.joints):
            self._model_prev = old.last_model  # the model the last step predicted with
            if np.array_equal(old.linearisation.steps, self.linearisation.steps):
                self._predicted = old.predicted_states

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
        if self._qp is None:
            raise RuntimeError("step_qp() needs a step first: call step()")
        return self._qp

    @property
    def last_model(self) -> HorizonModel:
        """The prediction model of the last step."""
        return self._model_prev

    @property
    def predicted_states(self) -> np.ndarray | None:
        """``"predicted"`` only: the last plan's states [q; qd] at k+1 .. k+Np, (Np, 2, n)."""
        return None if self._predicted is None else self._predicted.copy()

    # ------------------------------------------------------------------ the step
    def _model_at(self, k: int, q: np.ndarray, qd: np.ndarray) -> HorizonModel:
        lin = self.linearisation
        if lin.mode == "initial":
            return lin.initial
        states = np.empty((lin.steps.size, 2, self.nv))
        J = self.joints
        for i, s in enumerate(lin.steps):
            if s == 0 or self._predicted is None:
                states[i] = q, qd
            else:  # joints outside the MPC follow their desired trajectory
                kk = min(k + s, self._ref.q.shape[0] - 1)
                states[i] = self._ref.q[kk], self._ref.qd[kk]
                states[i, :, J] = self._predicted[s].T  # row r: step k + r of the last plan
        return lin.at(states)

    def step(self, k: int, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        J = self.joints
        qJ, qdJ = q[J], qd[J]
        if self._qd_prev is not None:
            mp = self._model_prev
            self._d = disturbance_update(self._d, qdJ, self._qd_prev[J], self._u_prev, mp.M_s[0], mp.bias_s[0],
                                         self.Ts, self.disturbance_gain)  # fmt: skip
        self._qd_prev = np.array(qd, dtype=float)
        model = self._model_at(k, q, qd)
        self._model_prev = model
        u_prev = self._u_prev
        if self._rest_pending:  # rest under the model of this first step, not the initial one
            self._d = rest_disturbance(model.bias_s[0], u_prev)
            self._rest_pending = False
        w = u_prev - model.bias_s + self._d  # (S, n) net torque with u held at u(k-1)
        horizon = self._horizon if model.starts.size == self._horizon.S else self._single
        free = horizon.free(qJ, qdJ, model.Minv_s, w)
        Theta = self._fixed_theta if self.linearisation.mode == "initial" else horizon.theta(model.Minv_s)
        q_ref = reference_trajectory(self.desired_window(k), qJ, self.alpha)
        qp = self._qp = self._builder.build(Theta, free.q, q_ref, u_prev)
        if k in self.inject:
            u = self._fallback(INJECTED_FAILURE, 0, u_prev)
        else:
            sol = self._solve(qp)
            u = self._accept(sol, u_prev) if sol.ok else self._fallback(sol.status, sol.iterations, u_prev)
        if self.linearisation.mode == "predicted":
            self._predict(free, Theta, horizon.theta(model.Minv_s, velocity=True))
        self._u_prev = u
        return u.copy()

    def _predict(self, free: Rollout, Theta: np.ndarray, Theta_v: np.ndarray) -> None:
        """The states the plan predicts at k+1..k+Np (the next step's linearisation)."""
        dU = self.tau_max * self.plan.reshape(self.Nu, self.n)  # the plan's increments [N m]
        q = free.q + (Theta @ dU.ravel()).reshape(self.Np, self.n)
        qd = free.qd + (Theta_v @ dU.ravel()).reshape(self.Np, self.n)
        self._predicted = np.stack([q, qd], axis=1)

    def _solve(self, qp: CondensedQp) -> SoftSolution:
        stages, dg = self._stages, self.diagnostics
        solves0, set_up0 = stages.solves, stages.set_up
        sol = self._solve_step(qp)
        dg.backend_solves += stages.solves - solves0
        dg.row_sets += stages.set_up - set_up0
        return sol

    def _solve_step(self, qp: CondensedQp) -> SoftSolution:
        if self.params.soft_limits == "penalty":
            self.stats.qp_solves += 1
            sol = solve_penalty(qp, self.params.slack_penalty, self.params.slack_quadratic, self.solver, self._stages)
            if sol.ok:
                self._record_multipliers(qp, sol)
            return sol
        z0 = np.linalg.solve(qp.H, -qp.f)  # the unconstrained optimum
        viol = qp.violation(z0)
        if viol.max() <= 0.0:
            self.stats.qp_skipped += 1
            self._sticky[:] = False
            return SoftSolution(z0, np.zeros(self.n), True, "optimal", 0, "hard", np.zeros(0))
        self.stats.qp_solves += 1
        return self._solve_rows(qp, z0)

    def _solve_rows(self, qp: CondensedQp, z0: np.ndarray) -> SoftSolution:
        """The hard QP on the input rows and the output rows of the pairs in play."""
        n, Np, nU = self.n, self.Np, self.nU
        out = qp.output_rows
        rows = qp.rows(z0)[out].reshape(Np, n)
        flags = np.stack([(rows > qp.upper[out].reshape(Np, n)).any(axis=0),
                          (rows < qp.lower[out].reshape(Np, n)).any(axis=0)]) | self._sticky  # fmt: skip
        joint_of_row = self._joint_of_row
        its = 0
        while True:
            sel = np.flatnonzero(flags.any(axis=0)[joint_of_row])  # output rows of flagged joints
            js = joint_of_row[sel]
            A = np.vstack([qp.A[:nU], qp.A[nU:][sel]])
            # A joint flagged on one side only has the other side open (it is checked below).
            lo = np.concatenate([qp.lower[: 2 * nU], np.where(flags[1, js], qp.lower[out][sel], -np.inf)])
            hi = np.concatenate([qp.upper[: 2 * nU], np.where(flags[0, js], qp.upper[out][sel], np.inf)])
            key = ("rows", *flags.ravel().tolist())
            sol = self._stages.solve(key, SlackQp(H=qp.H, f=qp.f, A=A, lower=lo, upper=hi))
            its += sol.iterations
            if not sol.ok:
                break
            y = (qp.A[nU:] @ sol.x).reshape(Np, n)
            bad = np.stack([(y - qp.upper[out].reshape(Np, n) > PRIMAL_TOL).any(axis=0),
                            (qp.lower[out].reshape(Np, n) - y > PRIMAL_TOL).any(axis=0)]) & ~flags  # fmt: skip
            if not bad.any():
                lam = sol.lam[2 * nU :]
                active = np.zeros((2, n), dtype=bool)
                active[0, js[lam > 0]] = True
                active[1, js[lam < 0]] = True
                self._sticky = active
                return SoftSolution(sol.x, np.zeros(n), True, sol.status, its, "hard", sol.lam)
            flags = flags | bad
        # The hard QP (restricted, hence also the full one) is infeasible, or the solver
        # failed: the least violation, on every row.
        self._sticky[:] = False
        return solve_least_violation(qp, self.solver, its, self._stages, penalty=self.params.slack_penalty,
                                     quadratic=self.params.slack_quadratic, tolerance=self.params.violation_tol)  # fmt: skip

    def _record_multipliers(self, qp: CondensedQp, sol: SoftSolution) -> None:
        n, Np, nU = self.n, self.Np, self.nU
        lam = sol.lam[nU + n + nU :]  # output rows: [upper (nY); lower (nY)]
        mult = np.abs(lam[: self.nY]).reshape(Np, n).sum(axis=0) + np.abs(lam[self.nY :]).reshape(Np, n).sum(axis=0)
        ratio = np.where(sol.slack <= PRIMAL_TOL, mult / self.params.slack_penalty, 0.0)
        np.maximum(self.diagnostics.max_multiplier_ratio, ratio, out=self.diagnostics.max_multiplier_ratio)
