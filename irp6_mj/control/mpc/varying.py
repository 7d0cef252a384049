"""The fast engine for a model that changes every step (``"current"``, ``"predicted"``).

It gives the answers of :class:`~irp6_mj.control.mpc.plain.PlainMpc` (the tests check
every step of both scenarios against a cold solve of the plain QP) without building the
QP's dense matrices, from the structure of a model constant on S segments of the horizon
(:class:`~irp6_mj.control.mpc.model.SegmentedHorizon`): every block of Theta is a
sum over segments of a scalar weight W_s(p, l) times M_s^-1, so with
T_s = M_s^-1 diag(tau_max)

.. math::

    H = 2 \\sum_{s,t} (W_s^T W_t) \\otimes (T_s^T \\Psi T_t) + 2 \\Lambda_S, \\qquad
    f = 2 \\sum_s \\operatorname{vec}(W_s^T E \\Psi T_s), \\quad E = y_{free} - q_{ref},

where the Nu x Nu products W_s^T W_t depend on the horizon alone (computed once), and
the outputs of a plan are Y = y_free + sum_s W_s Z T_s^T (Z the plan as (Nu, n)). The
arithmetic of steps 1-2 below is compiled (:mod:`~irp6_mj.control.mpc.kernels`).

A step then tries, in order:

1. the last step's active set (the working set an active-set solver would start from):
   the equality-constrained QP on those rows, one KKT solve, accepted if every row holds
   to :data:`~irp6_mj.control.mpc.soft_limits.PRIMAL_TOL` and every multiplier has its
   side's sign; these are the KKT conditions of the full QP, whose optimum is unique (H
   is positive definite), so the answer is the full QP's;
2. the unconstrained optimum, accepted if it meets every row;
3. otherwise the plain engine's path on the built QP (row sets with DAQP, and the
   least-violation stages if the hard QP is infeasible); its active set seeds step 1 of
   the next step.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from irp6_mj.control.mpc.condensed import CondensedQp
from irp6_mj.control.mpc.linearisation import HorizonModel
from irp6_mj.control.mpc.model import KnownTorque, Rollout, SegmentedHorizon
from irp6_mj.control.mpc.plain import PlainMpc
from irp6_mj.control.mpc.soft_limits import PRIMAL_TOL, SoftSolution
from irp6_mj.control.params import MpcParams
from irp6_mj.model.dynamics import MujocoDynamics

DUAL_TOL = 1e-10
"""A multiplier of the wrong sign up to this size is round-off at a degenerate row."""


class VaryingMpc(PlainMpc):
    """:class:`~irp6_mj.control.mpc.plain.PlainMpc` on the structured matrices of the
    module docstring (exact soft limits, a model evaluated every step)."""

    def __init__(self, dynamics: MujocoDynamics, Ts: float, params: MpcParams, joints: Iterable[int]) -> None:
        super().__init__(dynamics, Ts, params, joints)
        from irp6_mj.control.mpc import kernels  # numba, imported with the first engine that needs it

        self._k = kernels
        Nu, nU = self.Nu, self.nU
        hz = self._horizon if params.linearisation == "predicted" else self._single
        S = hz.S
        self._S = S
        self._Wq = np.ascontiguousarray(hz.Wq)  # (S, Np, Nu)
        self._Wv = np.ascontiguousarray(hz.Wv)
        self._G4 = np.ascontiguousarray(2.0 * np.einsum("spl,tpm->lmst", hz.Wq, hz.Wq))  # (Nu, Nu, S, S): 2 W_s' W_t
        self._lam2 = 2.0 * np.tile(self.lam * self.tau_max**2, Nu)  # (nU,): the diagonal 2 Lambda
        self._dz = np.tile(self.du_max / self.tau_max, Nu)  # (nU,)
        self._H = np.empty((nU, nU))
        self._L = np.empty((nU, nU))
        self._z0 = np.empty(nU)
        self._f = np.empty(nU)
        self._qp_terms_of: HorizonModel | None = None  # the model self._H, self._f were built for
        self._builder_rows = (self._builder.L, np.tile(self.q_min, self.Np), np.tile(self.q_max, self.Np))
        self._z = np.empty(nU)
        self._lam_w = np.empty(nU)
        self._no_rows = (np.empty(0, dtype=np.int64), np.empty(0))
        self._active: tuple[np.ndarray, np.ndarray] | None = None  # rows and sides active in the last plan
        self._z0_of: CondensedQp | None = None  # the QP whose unconstrained optimum self._z0 holds
        self._T_of: tuple[HorizonModel | None, np.ndarray] = (None, np.empty(0))  # (model, its T) of the last plan

    def reset_state(self, u_prev: np.ndarray, qd_prev: np.ndarray | None = None, d: np.ndarray | None = None) -> None:
        super().reset_state(u_prev, qd_prev, d)
        self._active = None
        self._z0_of = None

    def step(self, k: int, q: np.ndarray, qd: np.ndarray, known: KnownTorque | None = None) -> np.ndarray:
        self._qp_terms_of = None  # this step's H and f are not built yet (an injected failure builds none)
        return super().step(k, q, qd, known)

    # ------------------------------------------------------------------ the plan
    def _plan(self, model: HorizonModel, horizon: SegmentedHorizon, free: Rollout, q_ref: np.ndarray,
              u_prev: np.ndarray) -> np.ndarray:  # fmt: skip
        self._step_terms = (model, horizon, free, q_ref, u_prev)
        self._qp = None
        self._z0_of = None  # set below if this step's QP goes to the solve path
        n, nU = self.n, self.nU
        T = model.Minv_s * self.tau_max  # (S, n, n): M_s^-1 diag(tau_max)
        self._T_of = (model, T)  # for the prediction of this step
        ut = u_prev / self.tau_max
        rows, sides = self._no_rows if self._active is None else self._active
        code = self._k.plan_step(T, self.psi, self._G4, self._lam2, self._Wq, free.q - q_ref, free.q, ut, self._dz,
                                 self.q_min, self.q_max, rows, sides, PRIMAL_TOL, DUAL_TOL, self._H, self._L,
                                 self._z0, self._z, self._lam_w, self._f)  # fmt: skip
        self._qp_terms_of = model  # self._H and self._f are this step's
        if code == self._k.PLAN_WORKING_SET:
            return self._accept(self._working_set_solution(rows, sides, self._lam_w[: rows.size]), u_prev)
        if code == self._k.PLAN_UNCONSTRAINED:
            self.stats.qp_skipped += 1
            self._active = None
            self._sticky[:] = False
            sol = SoftSolution(self._z.copy(), np.zeros(n), True, "optimal", 0, "hard", np.zeros(2 * nU + self.nY))
            return self._accept(sol, u_prev)
        # The plain engine's path on the built QP; its active set seeds the next step.
        qp = self._qp = self._build_qp()
        self._z0_of = qp if code == self._k.PLAN_NEEDS_SOLVER else None  # self._z0 is this QP's optimum
        sol = self._solve(qp)
        self._active = self._active_set_of(sol) if sol.ok and sol.stage == "hard" else None
        return self._accept(sol, u_prev) if sol.ok else self._fallback(sol.status, sol.iterations, u_prev)

    def _unconstrained(self, qp: CondensedQp) -> np.ndarray:
        if qp is self._z0_of:  # the kernel's, from the factor of the same H
            return self._z0.copy()
        return super()._unconstrained(qp)

    def _build_qp(self) -> CondensedQp:
        """The step's QP as :class:`~irp6_mj.control.mpc.plain.PlainMpc` builds it, from
        the structured H and f and the compiled increment response (the tests check the
        two builds agree)."""
        model, horizon, free, q_ref, u_prev = self._step_terms
        n, Np, Nu, nU, nY = self.n, self.Np, self.Nu, self.nU, self.nY
        T = model.Minv_s * self.tau_max
        if self._qp_terms_of is not model:  # the step did not plan (an injected failure)
            self._k.hessian_and_gradient(T, self.psi, self._G4, self._lam2, self._Wq, free.q - q_ref, self._H, self._f)
            self._qp_terms_of = model
        ThS = np.empty((nY, nU))
        self._k.scaled_theta(T, self._Wq, ThS)
        L, y_min, y_max = self._builder_rows
        y_free = free.q.reshape(nY)
        ut = np.tile(u_prev / self.tau_max, Nu)
        lower = np.concatenate([-self._dz, -1.0 - ut, y_min - y_free])
        upper = np.concatenate([self._dz, 1.0 - ut, y_max - y_free])
        return CondensedQp(H=self._H.copy(), f=self._f.copy(), A=np.vstack([L, ThS]), lower=lower, upper=upper, n=n,
                           Np=Np, Nu=Nu)  # fmt: skip

    def _working_set_solution(self, rows: np.ndarray, sides: np.ndarray, lam_w: np.ndarray) -> SoftSolution:
        """The accepted working-set plan in ``self._z`` as a solution: the multipliers of
        every row, the output sides that were active (the plain path's row sets), and the
        rows with nonzero multipliers as the next step's working set."""
        n = self.n
        self.stats.qp_solves += 1
        lam, keep_rows, keep_sides = self._k.accepted_working_set(rows, sides, lam_w, self.nU, n,
                                                                  2 * self.nU + self.nY, self._sticky)  # fmt: skip
        self._active = (keep_rows, keep_sides)
        return SoftSolution(self._z.copy(), np.zeros(n), True, "optimal", 1, "hard", lam)

    def _active_set_of(self, sol: SoftSolution) -> tuple[np.ndarray, np.ndarray]:
        """The rows (index into [z; inputs; outputs]) and sides (+1 upper, -1 lower) on
        which a hard plan of the plain path has nonzero multipliers."""
        rows = np.flatnonzero(sol.lam)
        return rows, np.sign(sol.lam[rows])

    def _try_active_set(self, R: np.ndarray, z0: np.ndarray, T: np.ndarray, ut: np.ndarray, y_free: np.ndarray,
                        rows: np.ndarray, sides: np.ndarray) -> SoftSolution | None:  # fmt: skip
        """The equality-constrained QP on ``rows`` at their ``sides``' bounds, if it is the
        full QP's optimum (module docstring, step 1); else None.

        Args:
            R: Cholesky factor of the Hessian, H = R' R, (nU, nU).
            z0: the unconstrained optimum -H^-1 f, (nU,).
            T: M_s^-1 diag(tau_max) of each segment, (S, n, n).
            ut: u(k-1) / tau_max, (n,).
            y_free: free response [rad], (Np, n).
            rows: active rows, ascending indices into [z; inputs; outputs].
            sides: +1 where the upper bound is active, -1 the lower, (len(rows),).
        """
        rows = np.asarray(rows, dtype=np.int64)
        sides = np.asarray(sides, dtype=float)
        ok = self._k.try_working_set(np.ascontiguousarray(R.T), np.asarray(z0, float), T, self._Wq, ut, y_free,
                                     self._dz, self.q_min, self.q_max, rows, sides, PRIMAL_TOL, DUAL_TOL, self._z,
                                     self._lam_w)  # fmt: skip
        return self._working_set_solution(rows, sides, self._lam_w[: rows.size].copy()) if ok else None

    def _free_response(self, horizon: SegmentedHorizon, q: np.ndarray, qd: np.ndarray, Minv_s: np.ndarray,
                       w: np.ndarray) -> Rollout:  # fmt: skip
        Np, n = self.Np, self.n
        free = Rollout(q=np.empty((Np, n)), qd=np.empty((Np, n)))
        self._k.free_response(q, qd, Minv_s, w, horizon.Vq, horizon.Vv, self.Ts, free.q, free.qd)
        return free

    def _predict(self, model: HorizonModel, horizon: SegmentedHorizon, free: Rollout) -> None:
        out = np.empty((self.Np, 2, self.n))
        of, T = self._T_of
        if of is not model:  # the step did not plan (an injected failure)
            T = model.Minv_s * self.tau_max
        self._k.predicted_states(T, self._Wq, self._Wv, self.plan, free.q, free.qd, out)
        self._predicted = out
