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
the outputs of a plan are Y = y_free + sum_s W_s Z T_s^T (Z the plan as (Nu, n)).

A step then tries, in order:

1. the last step's active set (the working set an active-set solver would start from):
   the equality-constrained QP on those rows, one KKT solve, accepted if every row holds
   to :data:`~irp6_mj.control.mpc.core.PRIMAL_TOL` and every multiplier has its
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
from scipy.linalg.lapack import dposv, dpotrf, dpotrs

from irp6_mj.control.mpc.core import PRIMAL_TOL
from irp6_mj.control.mpc.linearisation import HorizonModel
from irp6_mj.control.mpc.model import Rollout, SegmentedHorizon
from irp6_mj.control.mpc.plain import PlainMpc
from irp6_mj.control.mpc.soft_limits import SoftSolution
from irp6_mj.control.params import MpcParams
from irp6_mj.model.dynamics import MujocoDynamics

DUAL_TOL = 1e-10
"""A multiplier of the wrong sign up to this size is round-off at a degenerate row."""


class VaryingMpc(PlainMpc):
    """:class:`~irp6_mj.control.mpc.plain.PlainMpc` on the structured matrices of the
    module docstring (exact soft limits, a model evaluated every step)."""

    def __init__(self, dynamics: MujocoDynamics, Ts: float, params: MpcParams, joints: Iterable[int]) -> None:
        super().__init__(dynamics, Ts, params, joints)
        n, Np, Nu = self.n, self.Np, self.Nu
        hz = self._horizon if params.linearisation == "predicted" else self._single
        S = hz.S
        self._S = S
        self._Wq = hz.Wq  # (S, Np, Nu)
        self._WqT = np.ascontiguousarray(hz.Wq.transpose(0, 2, 1))  # (S, Nu, Np)
        self._Wq_cat = np.ascontiguousarray(hz.Wq.transpose(1, 0, 2).reshape(Np, S * Nu))  # (Np, S Nu)
        self._Wv_cat = np.ascontiguousarray(hz.Wv.transpose(1, 0, 2).reshape(Np, S * Nu))
        G = np.einsum("spl,tpm->lmst", hz.Wq, hz.Wq)  # (Nu, Nu, S, S): W_s^T W_t
        self._G = np.ascontiguousarray(2.0 * G.reshape(Nu * Nu, S * S))
        self._Lam2 = 2.0 * np.diag(np.tile(self.lam * self.tau_max**2, Nu))  # (nU, nU)
        self._dz = np.tile(self.du_max / self.tau_max, Nu)  # (nU,)
        self._input_rows = np.kron(np.tril(np.ones((Nu, Nu))), np.eye(n))  # (nU, nU): the rows J of eq. 12
        self._active: tuple[np.ndarray, np.ndarray] | None = None  # rows and sides active in the last plan

    def reset_state(self, u_prev: np.ndarray, qd_prev: np.ndarray | None = None, d: np.ndarray | None = None) -> None:
        super().reset_state(u_prev, qd_prev, d)
        self._active = None

    # ------------------------------------------------------------------ structured terms
    def _outputs(self, T: np.ndarray, Z: np.ndarray, W_cat: np.ndarray) -> np.ndarray:
        """sum_s W_s Z T_s^T, (Np, n), for a plan Z (Nu, n)."""
        V = Z @ T.transpose(0, 2, 1)  # (S, Nu, n)
        return W_cat @ V.reshape(self._S * self.Nu, self.n)

    def _plan(self, model: HorizonModel, horizon: SegmentedHorizon, free: Rollout, q_ref: np.ndarray,
              u_prev: np.ndarray) -> np.ndarray:  # fmt: skip
        self._step_terms = (model, horizon, free, q_ref, u_prev)
        self._qp = None
        n, Nu, nU, S = self.n, self.Nu, self.nU, self._S
        T = model.Minv_s * self.tau_max  # (S, n, n): M_s^-1 diag(tau_max)
        TP = T * self.psi[None, :, None]  # Psi T_s
        Tc = T.transpose(1, 0, 2).reshape(n, S * n)  # [T_1 ... T_S]
        B = (Tc.T @ (self.psi[:, None] * Tc)).reshape(S, n, S, n).transpose(0, 2, 1, 3)  # (S, S, n, n): T_s' Psi T_t
        H = (self._G @ B.reshape(S * S, n * n)).reshape(Nu, Nu, n, n).transpose(0, 2, 1, 3).reshape(nU, nU)
        H += self._Lam2
        E = free.q - q_ref  # (Np, n)
        f = 2.0 * (self._WqT @ E @ TP).sum(axis=0).ravel()  # (nU,)
        ut = u_prev / self.tau_max
        y_free = free.q
        R, info = dpotrf(H)  # H = R' R
        z0, _ = dpotrs(R, -f)  # the unconstrained optimum
        sol = None
        if info == 0 and self._active is not None:
            sol = self._try_active_set(R, z0, T, ut, y_free, *self._active)
        if sol is None and info == 0 and self._feasible(z0, T, ut, y_free):
            self.stats.qp_skipped += 1
            self._active = None
            self._sticky[:] = False
            sol = SoftSolution(z0, np.zeros(n), True, "optimal", 0, "hard", np.zeros(2 * nU + self.nY))
        if sol is not None:
            return self._accept(sol, u_prev)
        # The plain engine's path on the built QP; its active set seeds the next step.
        qp = self._qp = self._build_qp()
        sol = self._solve(qp)
        self._active = self._active_set_of(sol) if sol.ok and sol.stage == "hard" else None
        return self._accept(sol, u_prev) if sol.ok else self._fallback(sol.status, sol.iterations, u_prev)

    def _feasible(self, z: np.ndarray, T: np.ndarray, ut: np.ndarray, y_free: np.ndarray) -> bool:
        """Every row of [z; inputs; outputs] within its bounds to PRIMAL_TOL."""
        if (np.abs(z) - self._dz).max() > PRIMAL_TOL:
            return False
        Z = z.reshape(self.Nu, self.n)
        u = np.cumsum(Z, axis=0)
        u += ut
        if np.abs(u).max() > 1.0 + PRIMAL_TOL:
            return False
        y = self._outputs(T, Z, self._Wq_cat)
        y += y_free
        return (y - self.q_max).max() <= PRIMAL_TOL and (self.q_min - y).max() <= PRIMAL_TOL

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
        n, nU, nY = self.n, self.nU, self.nY
        m = rows.size
        if m == 0 or m > nU:
            return None
        A = np.zeros((m, nU))
        b = np.empty(m)
        up = sides > 0
        n_box = int(np.searchsorted(rows, nU))
        n_in = int(np.searchsorted(rows, 2 * nU)) - n_box
        if n_box:  # rows sorted: box rows first
            r = rows[:n_box]
            A[np.arange(n_box), r] = 1.0
            b[:n_box] = np.where(up[:n_box], self._dz[r], -self._dz[r])
        if n_in:
            sl = slice(n_box, n_box + n_in)
            r = rows[sl] - nU
            A[sl] = self._input_rows[r]
            b[sl] = np.where(up[sl], 1.0, -1.0) - ut[r % n]
        if n_box + n_in < m:
            sl = slice(n_box + n_in, m)
            p, j = np.divmod(rows[sl] - 2 * nU, n)
            A[sl] = (self._Wq[:, p, :, None] * T[:, j, None, :]).sum(axis=0).reshape(p.size, nU)
            b[sl] = np.where(up[sl], self.q_max[j], self.q_min[j]) - y_free[p, j]
        # min 0.5 z'Hz + f'z s.t. A z = b: z = z0 - H^-1 A' lam, (A H^-1 A') lam = A z0 - b.
        HA, _ = dpotrs(R, A.T)  # H^-1 A', (nU, m)
        _, lam_w, info = dposv(A @ HA, A @ z0 - b)
        if info != 0:  # dependent rows: not a working set
            return None
        z = z0 - HA @ lam_w
        if (lam_w * sides).min() < -DUAL_TOL or not self._feasible(z, T, ut, y_free):
            return None
        lam = np.zeros(2 * nU + nY)
        lam[rows] = lam_w
        self.stats.qp_solves += 1
        self._sticky[:] = False
        if n_box + n_in < m:
            jo = j
            self._sticky[0, jo[up[sl]]] = True
            self._sticky[1, jo[~up[sl]]] = True
        keep = lam_w != 0.0
        self._active = (rows[keep], sides[keep])
        return SoftSolution(z, np.zeros(n), True, "optimal", 1, "hard", lam)

    def _predict(self, model: HorizonModel, horizon: SegmentedHorizon, free: Rollout) -> None:
        T = model.Minv_s * self.tau_max
        Z = self.plan.reshape(self.Nu, self.n)
        q = free.q + self._outputs(T, Z, self._Wq_cat)
        qd = free.qd + self._outputs(T, Z, self._Wv_cat)
        self._predicted = np.stack([q, qd], axis=1)
