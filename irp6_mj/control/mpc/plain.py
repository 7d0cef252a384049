"""The plain engine: the condensed QP of eq. 10-13 built every step, any linearisation.

Per step: the disturbance update (:mod:`~irp6_mj.control.mpc.estimator`), the model
of the step (:mod:`~irp6_mj.control.mpc.linearisation`), the QP
(:class:`~irp6_mj.control.mpc.condensed.CondensedQpBuilder`), the unconstrained
optimum (if it meets every row it is the QP's solution and no solver runs), otherwise a
solve on the input rows plus the output rows of the (joint, side) pairs in play (violated
at the unconstrained optimum or active at the last solve); rows left out are checked at
the solution and added if violated, so the answer is the full QP's. A hard QP that is
infeasible goes to the least-violation stages of
:mod:`~irp6_mj.control.mpc.soft_limits`, started from the output rows of the (joint,
side) pairs in play, those the last crossing crossed and those the stages last needed
(:attr:`~irp6_mj.control.mpc.soft_limits.StageSolvers.hints`). After a step that had to cross, the next step runs those stages first: a least
violation above :data:`~irp6_mj.control.mpc.soft_limits.SLACK_TOL` proves the hard QP
infeasible, so its solve is skipped; otherwise the step takes the hard path (and stage 2
does not run).
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from irp6_mj.control.mpc.condensed import CondensedQp, CondensedQpBuilder, reference_trajectory
from irp6_mj.control.mpc.core import INJECTED_FAILURE, LinearMpc
from irp6_mj.control.mpc.estimator import disturbance_update, rest_disturbance
from irp6_mj.control.mpc.linearisation import HorizonModel
from irp6_mj.control.mpc.model import KnownTorque, Rollout, SegmentedHorizon
from irp6_mj.control.mpc.soft_limits import (
    PRIMAL_TOL,
    SLACK_TOL,
    SlackQp,
    SoftSolution,
    solve_least_violation,
    solve_penalty,
)
from irp6_mj.control.params import MpcParams
from irp6_mj.model.dynamics import MujocoDynamics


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
        self._lv_sides = np.zeros((2, self.n), dtype=bool)  # (side, joint) the last least-violation plan crossed
        self._qp: CondensedQp | None = None
        self._builder = CondensedQpBuilder(n=self.n, Np=self.Np, Nu=self.Nu, psi=self.psi, lam=self.lam,
                                           tau_max=self.tau_max, du_max=self.du_max, q_min=self.q_min,
                                           q_max=self.q_max)  # fmt: skip
        self._joint_of_row = np.tile(np.arange(self.n), self.Np)  # output row r = p n + j belongs to joint j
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
        self._lv_sides[:] = False
        self._stages.clear_hints()
        self._qp = None
        self._step_terms: tuple | None = None  # (model, horizon, free, q_ref, u_prev) of the last step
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
            if self._step_terms is None:
                raise RuntimeError("step_qp() needs a step first: call step()")
            self._qp = self._build_qp()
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
    def _model_at(self, k: int, q: np.ndarray, qd: np.ndarray, known: KnownTorque | None = None) -> HorizonModel:
        lin = self.linearisation
        if lin.mode == "initial":
            return lin.initial
        steps = lin.steps  # steps[0] = 0: the measured state
        states = np.empty((steps.size, 2, self.nv))
        if self._predicted is None:
            states[:] = q, qd
        else:  # joints outside the MPC follow their desired trajectory
            if self.n == self.nv:  # every joint is the MPC's
                states[:] = self._predicted[steps]  # row r: step k + r of the last plan
            else:
                if known is not None and known.states is not None:  # the caller's prediction of the other joints
                    states[:] = known.states[steps]
                else:
                    kk = np.minimum(k + steps, self._ref.q.shape[0] - 1)
                    states[:, 0], states[:, 1] = self._ref.q[kk], self._ref.qd[kk]
                states[:, :, self.joints] = self._predicted[steps]
            states[0, 0], states[0, 1] = q, qd
        return lin.at(states)

    accepts_known_torque = True

    def step(self, k: int, q: np.ndarray, qd: np.ndarray, known: KnownTorque | None = None) -> np.ndarray:
        J = self.joints
        qJ, qdJ = q[J], qd[J]
        if self._qd_prev is not None:
            mp = self._model_prev
            u_acted = self._u_prev if known is None or known.previous is None else self._u_prev + known.previous
            self._d = disturbance_update(self._d, qdJ, self._qd_prev[J], u_acted, mp.M_s[0], mp.bias_s[0],
                                         self.Ts, self.disturbance_gain)  # fmt: skip
        self._qd_prev = np.array(qd, dtype=float)
        model = self._model_at(k, q, qd, known)
        self._model_prev = model
        u_prev = self._u_prev
        if self._rest_pending:  # rest under the model of this first step, not the initial one
            self._d = rest_disturbance(model.bias_s[0], u_prev)
            self._rest_pending = False
        w = u_prev - model.bias_s + self._d  # (S, n) net torque with u held at u(k-1)
        horizon = self._horizon if model.starts.size == self._horizon.S else self._single
        free = self._free_response(horizon, qJ, qdJ, model.Minv_s, w)
        if known is not None:  # the known torque's response adds to the free response
            if known.horizon.shape != (self.Np, self.n):
                raise ValueError(f"known.horizon must be (Np, n) = {(self.Np, self.n)}, got {known.horizon.shape}")
            extra = horizon.known_response(model.Minv_s, known.horizon)
            free = Rollout(q=free.q + extra.q, qd=free.qd + extra.qd)
        q_ref = reference_trajectory(self.desired_window(k), qJ, self.alpha)
        if k in self.inject:
            self._step_terms = (model, horizon, free, q_ref, u_prev)
            self._qp = None
            u = self._fallback(INJECTED_FAILURE, 0, u_prev)
        else:
            u = self._plan(model, horizon, free, q_ref, u_prev)
        if self.linearisation.mode == "predicted":
            self._predict(model, horizon, free)
        self._u_prev = u
        return u.copy()

    def _free_response(self, horizon: SegmentedHorizon, q: np.ndarray, qd: np.ndarray, Minv_s: np.ndarray,
                       w: np.ndarray) -> Rollout:  # fmt: skip
        """The response to the torque ``w`` (S, n) held on each segment, from (q, qd)."""
        return horizon.free(q, qd, Minv_s, w)

    def _plan(self, model: HorizonModel, horizon: SegmentedHorizon, free: Rollout, q_ref: np.ndarray,
              u_prev: np.ndarray) -> np.ndarray:  # fmt: skip
        """The step's QP built and solved: the first input of its plan (or the fallback's)."""
        self._step_terms = (model, horizon, free, q_ref, u_prev)
        qp = self._qp = self._build_qp()
        sol = self._solve(qp)
        return self._accept(sol, u_prev) if sol.ok else self._fallback(sol.status, sol.iterations, u_prev)

    def _build_qp(self) -> CondensedQp:
        """The condensed QP of the step whose terms :meth:`_plan` recorded."""
        model, horizon, free, q_ref, u_prev = self._step_terms
        Theta = self._fixed_theta if self.linearisation.mode == "initial" else horizon.theta(model.Minv_s)
        return self._builder.build(Theta, free.q, q_ref, u_prev)

    def _predict(self, model: HorizonModel, horizon: SegmentedHorizon, free: Rollout) -> None:
        """The states the plan predicts at k+1..k+Np (the next step's linearisation)."""
        dU = (self.tau_max * self.plan.reshape(self.Nu, self.n)).ravel()  # the plan's increments [N m]
        q = free.q + (horizon.theta(model.Minv_s) @ dU).reshape(self.Np, self.n)
        qd = free.qd + (horizon.theta(model.Minv_s, velocity=True) @ dU).reshape(self.Np, self.n)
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
        z0 = self._unconstrained(qp)
        r = qp.rows(z0)
        over, under = r - qp.upper, qp.lower - r
        if max(over.max(), under.max()) <= 0.0:
            self.stats.qp_skipped += 1
            self._sticky[:] = False
            return SoftSolution(z0, np.zeros(self.n), True, "optimal", 0, "hard", np.zeros(2 * self.nU + self.nY))
        self.stats.qp_solves += 1
        if self._lv_sides.any():
            # The last step had to cross: the least violation first, whose stage 1 proves
            # the hard QP infeasible (a violation above SLACK_TOL) or sends it to the hard path.
            sol = solve_least_violation(qp, self.solver, 0, self._stages, penalty=self.params.slack_penalty,
                                        quadratic=self.params.slack_quadratic, tolerance=self.params.violation_tol,
                                        sides=self._sides_of(over, under) | self._lv_sides,
                                        stop_if_kept=True)  # fmt: skip
            if sol.ok and sol.least is not None and sol.least.max() > SLACK_TOL:
                self._sticky[:] = False
                self._lv_sides = sol.sides > 0.0
                return sol
            its = sol.iterations
        else:
            its = 0
        sol = self._solve_rows(qp, z0)
        return sol._replace(iterations=sol.iterations + its) if its else sol

    def _unconstrained(self, qp: CondensedQp) -> np.ndarray:
        """The unconstrained optimum -H^-1 f of ``qp``."""
        return np.linalg.solve(qp.H, -qp.f)

    def _sides_of(self, over: np.ndarray, under: np.ndarray) -> np.ndarray:
        """The (side, joint) pairs (2, n) whose output rows a plan breaks, from its rows'
        excess over the upper bounds and shortfall below the lower ones ([z; A z])."""
        out = slice(2 * self.nU, 2 * self.nU + self.nY)
        return np.stack([(over[out] > 0.0).reshape(self.Np, self.n).any(axis=0),
                         (under[out] > 0.0).reshape(self.Np, self.n).any(axis=0)])  # fmt: skip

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
                self._lv_sides[:] = False
                full = np.zeros(2 * nU + self.nY)  # the multipliers of every row of the QP
                full[: 2 * nU] = sol.lam[: 2 * nU]
                full[2 * nU + sel] = lam
                return SoftSolution(sol.x, np.zeros(n), True, sol.status, its, "hard", full)
            flags = flags | bad
        # The hard QP (restricted, hence also the full one) is infeasible, or the solver
        # failed: the least violation, from the pairs in play and those that crossed last time.
        self._sticky[:] = False
        sol = solve_least_violation(qp, self.solver, its, self._stages, penalty=self.params.slack_penalty,
                                     quadratic=self.params.slack_quadratic, tolerance=self.params.violation_tol,
                                     sides=flags | self._lv_sides)  # fmt: skip
        self._lv_sides = sol.sides > 0.0
        return sol

    def _record_multipliers(self, qp: CondensedQp, sol: SoftSolution) -> None:
        n, Np, nU = self.n, self.Np, self.nU
        lam = sol.lam[nU + n + nU :]  # output rows: [upper (nY); lower (nY)]
        mult = np.abs(lam[: self.nY]).reshape(Np, n).sum(axis=0) + np.abs(lam[self.nY :]).reshape(Np, n).sum(axis=0)
        ratio = np.where(sol.slack <= PRIMAL_TOL, mult / self.params.slack_penalty, 0.0)
        np.maximum(self.diagnostics.max_multiplier_ratio, ratio, out=self.diagnostics.max_multiplier_ratio)
