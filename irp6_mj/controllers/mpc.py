"""Constrained linear MPC of eq. 8-13 (NOTES 14-18), over any subset of the joints.

Model (NOTES 14)
    For the controlled joints J (all six for ``mpc``, the wrist for the hybrid),
    x = [q_J; qd_J], dx/dt = A x + B (u + c + d) with A = [[0, I], [0, 0]],
    B = [0; M0_JJ^-1], c = -(N0 + G0 + F0)_J at q0 = qd0 = 0 (B c is the constant term v
    of eq. 8), discretised by zero-order hold at Ts (``expm`` of the augmented matrix).
    ``d`` is an input-torque disturbance estimate (offset-free MPC, NOTES 17): every
    step turns the one-step velocity prediction residual into a torque,
    d <- d + g (M0_JJ (qd(k) - qd(k-1)) / Ts - (u(k-1) + c + d)), g =
    ``disturbance_gain`` (1: dead-beat; 0: off), and holds d over the horizon. It absorbs
    gravity away from q0, friction, the coupling to joints outside J, and any other
    model error; the Table 1 limits then hold in closed loop to about 1e-4 rad.

QP (eq. 10-13, NOTES 15-16)
    Variables: the input increments du(k .. k+Nu-1) (du = 0 beyond Nu) scaled by the
    torque limits, z = du / tau_max, and one slack s_j >= 0 [rad] per joint. Cost:
    sum_{p=1..Np} ||q_ref(k+p) - y(k+p)||^2_psi + sum_{p=0..Nu-1} ||du||^2_lambda
    + slack_penalty * sum(s) + slack_quadratic * ||s||^2, reference trajectory
    q_ref(k+p) = q_d(k+p) - alpha^p (q_d(k) - q(k)), alpha = exp(-Ts / T_ref) (0 for
    T_ref = 0). Constraints: |u| <= tau_max (eq. 5, hard, on the Nu steps where u
    changes), |du| <= du_max (hard), q_min - s_j <= y_j(k+p) <= q_max + s_j for
    p = 1..Np (Table 1, soft). The linear slack term is an exact penalty (an
    l-infinity penalty on each joint's horizon): while the limits can be met, s = 0 as
    long as ``slack_penalty`` exceeds the sum of the joint's output-bound multipliers
    (NOTES 24; :class:`MpcDiagnostics` records the largest ratio, 0.72 on ``paper``).
    With soft output bounds the QP is feasible from any state, e.g. the paper's start
    with q4 outside Table 1.

Solving, and what is precomputed
    Every matrix is built once per controller (again only by ``set_params``). A step is
    affine in xi = [q; qd; u(k-1); d; qd(k-1)] plus a reference term known at reset, so
    one matrix-vector product w = Big xi + pre_k yields the unconstrained optimum z0
    (slacks 0), its input, the disturbance update and the violation of every row at z0
    (``pre_k`` is precomputed for 1024 steps at a time). If no row is violated, z0 is
    the QP's exact solution (KKT with zero row multipliers; the slack bounds take
    slack_penalty): the solver is skipped (``stats.qp_skipped``, 0 iterations).
    Otherwise the QP is solved in the shifted variables delta = z - z0 (linear term
    constant, only bounds change) with the output rows of the (joint, side) pairs in
    play: those violated at z0 or active at the last solve. The rows left out are
    checked at the solution; any violated pair is added and the QP solved again. The
    answer is then the full QP's exact solution (a relaxation whose optimum is feasible,
    with s = 0 for the pairs left out), at a fraction of the cost of handing DAQP all
    2 n Np output rows. Each row set keeps its own solver workspace, set up on first use
    and warm-started from its previous working set.

Backend (NOTES 23): ``solver = "active-set"`` (default) is DAQP, a dual active-set
    method, on the dense QP. With the paper's weights the scaled Hessian has a condition
    number of about 1.6e6 (6 joints) / 3.5e5 (wrist). DAQP solves every QP of ``paper``
    and ``limits``, for ``mpc`` and ``hybrid``, to optimality (exit flag 1; primal
    tolerance 1e-9), median 1-3 iterations, at most 70 (``tests/test_mpc.py`` also
    checks answers against a cold full solve and the KKT conditions). ``solver = "osqp"``
    runs OSQP 1.x (ADMM) on the same QPs, warm-started, polished, eps 1e-6, in Cholesky
    coordinates (:class:`~irp6_mj.controllers.qp.OsqpBackend`); it needs a median of
    about 1900 iterations on the paper MPC and hits its 4000-iteration limit on about
    one solve in eight (40 fallbacks on ``paper``), and a looser eps gives answers off
    by up to the whole torque range. It is kept for comparison, not as the default.

Failures
    A solve whose status is not optimal falls back to the previous plan shifted by one
    step (its next increment), clipped to the increment and torque bounds; it counts
    ``stats.qp_fallbacks`` and appends the status text to ``stats.fallback_reasons``.
    For fault tests :meth:`MpcController.inject_qp_failure` marks control steps whose
    solve is treated as failed (status ``"injected failure"``).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from irp6_mj.config import MpcParams
from irp6_mj.controllers.base import Controller, ControllerStats
from irp6_mj.controllers.qp import make_backend
from irp6_mj.dynamics import MujocoDynamics
from irp6_mj.params import NJ, PAPER
from irp6_mj.trajectory import TrajectoryPoint

INJECTED_FAILURE = "injected failure"
"""Status text recorded for a solve failed on purpose by ``inject_qp_failure``."""


def zoh(M0: np.ndarray, Ts: float) -> tuple[np.ndarray, np.ndarray]:
    """ZOH discretisation of x = [q; qd], dx/dt = [[0, I], [0, 0]] x + [0; M0^-1] u.

    Returns:
        Ad (2n, 2n) and Bd (2n, n).
    """
    n = M0.shape[0]
    aug = np.zeros((3 * n, 3 * n))
    aug[:n, n : 2 * n] = np.eye(n)
    aug[n : 2 * n, 2 * n :] = np.linalg.inv(M0)
    E = scipy.linalg.expm(aug * Ts)
    return E[: 2 * n, : 2 * n], E[: 2 * n, 2 * n :]


def prediction_matrices(Ad: np.ndarray, Bd: np.ndarray, Np: int, Nu: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Condensed prediction y(k+1..k+Np) = Phi x(k) + Gam u_const + Theta du(k..k+Nu-1).

    ``u_const`` is an input held over the horizon (the previous input plus the constant
    terms); du(k+l) is held from step k+l on. Rows are ordered (p, joint), columns of
    Theta (l, joint).

    Returns:
        Phi (n Np, 2n), Gam (n Np, n), Theta (n Np, n Nu).
    """
    n = Bd.shape[1]
    C = np.hstack([np.eye(n), np.zeros((n, n))])
    CA = [C]
    for _ in range(Np):
        CA.append(CA[-1] @ Ad)
    # Gsum[m] = sum_{j < m} C Ad^j Bd: the output response m steps after a step input.
    Gsum = [np.zeros((n, n))]
    for j in range(Np):
        Gsum.append(Gsum[-1] + CA[j] @ Bd)
    Phi = np.vstack(CA[1:])
    Gam = np.vstack(Gsum[1:])
    Theta = np.zeros((n * Np, n * Nu))
    for p in range(1, Np + 1):
        for l in range(min(p, Nu)):
            Theta[(p - 1) * n : p * n, l * n : (l + 1) * n] = Gsum[p - l]
    return Phi, Gam, Theta


@dataclass
class MpcDiagnostics:
    """What the MPC saw over a run (for reports and tests).

    Attributes:
        max_slack: largest slack [rad] of any solve, per joint (only with ``diagnostics``).
        max_multiplier_ratio: largest sum of a joint's output-bound multipliers divided by
            ``slack_penalty``, over solves where that joint's slack is zero (only with
            ``diagnostics``; must stay below 1 for the penalty to be exact, NOTES 24).
        backend_solves: QPs handed to the backend (a step may need more than one).
        row_sets: row-set QPs set up so far.
    """

    max_slack: np.ndarray
    max_multiplier_ratio: np.ndarray
    backend_solves: int = 0
    row_sets: int = 0


class _RowQp:
    """The step's QP restricted to the output rows of some (side, joint) flags.

    Variables [delta; s_J]: delta = z - z0 is the shift to the unconstrained optimum
    (which makes the linear term constant, f = [0; slack_penalty]), s_J the slacks of the
    flagged joints. Simple bounds on delta and s; rows [inputs; upper rows of the upper
    flags; lower rows of the lower flags]. Its bounds are gathered (``iu``, ``il``) from
    the step's work vector; the rows left out are checked after the solve (``ver_*``).
    """

    __slots__ = ("mask", "flag_bits", "joints", "backend", "iu", "il", "bu", "bl", "ver_M", "ver_idx",
                 "ver_bits", "ver_buf", "out0")  # fmt: skip


class LinearMpc:
    """The MPC of the module docstring on one joint subset (the engine of both controllers).

    Args:
        M0: inertia block M0_JJ at q0 [kg m^2], (n, n).
        bias0: (N0 + G0 + F0)_J [N m], (n,).
        Ts: control period [s].
        params: tuning, already validated for the n joints.
        tau_max: torque limits of the joints [N m], (n,).
        q_min, q_max: Table 1 limits of the joints [rad], (n,).
        joints: positions of the joints in the state vectors given to :meth:`step`
            (default 0..n-1).
        n_full: length of those state vectors (default n).
        diagnostics: record slack and multiplier statistics in :attr:`diagnostics`.
    """

    PRIMAL_TOL = 1e-9
    """Bound violation [rad, or torque / tau_max] allowed in an accepted solution."""
    CHUNK = 1024
    """Control steps whose reference terms are precomputed together."""
    MAX_ROW_SETS = 256
    """Row-set QPs kept set up (the cache is emptied when full)."""

    def __init__(
        self,
        M0: np.ndarray,
        bias0: np.ndarray,
        Ts: float,
        params: MpcParams,
        tau_max: np.ndarray,
        q_min: np.ndarray,
        q_max: np.ndarray,
        *,
        joints: Iterable[int] | None = None,
        n_full: int | None = None,
        diagnostics: bool = False,
    ) -> None:
        n = len(bias0)
        Np, Nu = params.Np, params.Nu
        self.n, self.Np, self.Nu, self.Ts = n, Np, Nu, Ts
        self.joints = np.arange(n) if joints is None else np.array(list(joints), dtype=int)
        N = n if n_full is None else int(n_full)
        self.params = params
        self.M0 = np.array(M0, dtype=float)
        self.bias0 = np.array(bias0, dtype=float)
        self.tau = np.array(tau_max, dtype=float)
        self.q_min = np.array(q_min, dtype=float)
        self.q_max = np.array(q_max, dtype=float)
        self.du_max = self.tau.copy() if params.du_max is None else np.array(params.du_max, dtype=float)
        self.alpha = 0.0 if params.T_ref == 0 else float(np.exp(-Ts / params.T_ref))
        self.gain = float(params.disturbance_gain)
        self.rho = float(params.slack_penalty)
        self.record = diagnostics
        self.solver = params.solver
        self.solver_name = {"active-set": "active-set (daqp)", "osqp": "osqp"}[params.solver]

        nU, nY = n * Nu, n * Np
        nc = 2 * nU + nY
        self.nU, self.nY, self.nc = nU, nY, nc
        Ad, Bd = zoh(self.M0, Ts)
        Phi, Gam, Theta = prediction_matrices(Ad, Bd, Np, Nu)
        self.Ad, self.Bd = Ad, Bd
        S = np.tile(self.tau, Nu)  # z = du / S
        self.ThS = ThS = Theta * S  # (nY, nU)
        psi = np.tile(np.asarray(params.psi, float), Np)
        lam = np.tile(np.asarray(params.lam, float), Nu)
        Huu = 2.0 * (ThS.T @ (psi[:, None] * ThS) + np.diag(lam * S**2))
        self.Huu = Huu = 0.5 * (Huu + Huu.T)
        F = 2.0 * ThS.T * psi  # f_z = F v with v = y_free - q_ref
        self.K = K = -np.linalg.solve(Huu, F)  # unconstrained optimum z0 = K v
        self.cond_H = float(np.linalg.cond(Huu))
        hs = 2.0 * params.slack_quadratic  # slack Hessian; if 0, a regularisation far below the rest
        self._hs = hs if hs > 0.0 else 1e-9 * float(np.mean(np.diag(Huu)))

        # Parameter vector xi = [q (N); qd (N); u_prev (n); d - bias0 (n); qd_prev (N)]: the
        # step's every quantity is affine in xi, plus a reference term known at reset.
        sel = np.zeros((n, N))
        sel[np.arange(n), self.joints] = 1.0
        nxi = 3 * N + 2 * n
        iq, iqd, iu = slice(0, N), slice(N, 2 * N), slice(2 * N, 2 * N + n)
        idm, iqdp = slice(2 * N + n, 2 * N + 2 * n), slice(2 * N + 2 * n, nxi)
        self._iq, self._iqd, self._iu, self._idm, self._iqdp = iq, iqd, iu, idm, iqdp
        Aal = np.kron((self.alpha ** np.arange(1, Np + 1))[:, None], np.eye(n))  # (nY, n)
        Pxi = np.zeros((nY, nxi))  # y_free = Pxi xi
        Pxi[:, iq] = Phi[:, :n] @ sel
        Pxi[:, iqd] = Phi[:, n:] @ sel
        Pxi[:, iu] = Gam
        Pxi[:, idm] = Gam
        Vxi = Pxi.copy()  # v = Vxi xi + (alpha-terms of q_d(k)) - q_d(k+1..k+Np)
        Vxi[:, iq] -= Aal @ sel
        Kxi = K @ Vxi
        self._KA = K @ Aal  # z0's q_d(k) term
        # Rows of the s = 0 problem, c = Cc z + Bxi xi in [lo_c, hi_c]: [z box; inputs; outputs].
        L = np.kron(np.tril(np.ones((Nu, Nu))), np.eye(n))
        dz = np.tile(self.du_max, Nu) / S
        Cc = np.vstack([np.eye(nU), L, ThS])
        Bxi = np.zeros((nc, nxi))
        Bxi[nU : 2 * nU, iu] = np.kron(np.ones((Nu, 1)), np.diag(1.0 / self.tau))
        Bxi[2 * nU :] = Pxi
        self.Cc, self.L = Cc, L
        self.lo_c = np.concatenate([-dz, -np.ones(nU), np.tile(self.q_min, Np)])
        self.hi_c = np.concatenate([dz, np.ones(nU), np.tile(self.q_max, Np)])
        Cx = Cc @ Kxi + Bxi  # c(z0) = Cx xi + Cc zr_k
        # Work vector w = Big xi + pre_k, sections (offsets in self._o):
        #   u   (n)   u_prev + tau z0[:n], the input if z0 is the solution
        #   z   (nU)  z0
        #   e   (2nc) violations [c - hi (rows box, in, out); lo - c (rows out, box, in)]
        #   dm  (n)   the updated disturbance estimate (minus bias0)
        # followed by -(c - hi) (nc, filled on the solve path) and the constants 0, inf, -inf.
        self._perm_lo = np.concatenate([np.arange(2 * nU, nc), np.arange(2 * nU)])
        Eu = np.zeros((n, nxi))
        Eu[:, iu] = np.eye(n)
        Edm = np.zeros((n, nxi))
        Edm[:, idm] = np.eye(n)
        Big0 = np.vstack([Eu + self.tau[:, None] * Kxi[:n], Kxi, Cx, -Cx[self._perm_lo], Edm])
        # Disturbance update dm += g (M0 (qd - qd_prev) / Ts - u_prev - dm), folded in:
        # the product with xi (new q, qd; old u_prev, dm, qd_prev) sees the updated dm.
        M0Ts = self.M0 / Ts
        Dd = np.zeros((n, nxi))
        Dd[:, iqd] = M0Ts @ sel
        Dd[:, iqdp] = -M0Ts @ sel
        Dd[:, iu] = -np.eye(n)
        Dd[:, idm] = -np.eye(n)
        Tupd = np.eye(nxi) + Edm.T @ (self.gain * Dd)
        self._Big0 = np.ascontiguousarray(Big0)
        self._Big = np.ascontiguousarray(Big0 @ Tupd)
        o_u, o_z, o_e = 0, n, n + nU
        o_dm = o_e + 2 * nc
        nlin = o_dm + n
        o_neg = nlin
        o_0 = o_neg + nc
        self._o = {"u": o_u, "z": o_z, "e": o_e, "dm": o_dm, "neg": o_neg, "0": o_0, "inf": o_0 + 1, "-inf": o_0 + 2}
        self._w = np.zeros(o_0 + 3)
        self._w[o_0:] = (0.0, np.inf, -np.inf)
        self._wlin = self._w[:nlin]
        self._wu = self._w[o_u : o_u + n]
        self._wz = self._w[o_z : o_z + nU]
        self._we = self._w[o_e : o_e + 2 * nc]
        self._wehi = self._w[o_e : o_e + nc]
        self._wneg = self._w[o_neg : o_neg + nc]
        self._wdm = self._w[o_dm : o_dm + n]
        self._wout = self._w[o_e + 2 * nU : o_e + nc + nY].reshape(2, Np, n)  # out rows [hi; lo]
        self._pow2 = 1 << np.arange(2 * n, dtype=np.int64)  # flag bit side * n + joint, side 0: upper
        self._ntau = -self.tau

        self._rowqps: dict[int, _RowQp] = {}
        self._sticky = 0
        self._xi = np.zeros(nxi)
        self.state_qqd = self._xi[: 2 * N]
        """The last measured full state [q; qd] (a view, read by the hybrid's PD)."""
        self._plan = np.zeros(nU)
        self.stats = ControllerStats()
        self.inject: set[int] = set()
        self.diagnostics = MpcDiagnostics(np.zeros(n), np.zeros(n))
        self._last: tuple[_RowQp, np.ndarray] | None = None
        self.last_status = ""
        self._have_prev = False
        self.set_reference(np.zeros((1, n)))
        self.reset_state(np.zeros(n), None)
        self._row_qp(0)  # the backend set up for the input rows alone, and for every row
        self._row_qp((1 << 2 * n) - 1)

    # ------------------------------------------------------------------ state
    def set_reference(self, q_ref: np.ndarray) -> None:
        """Desired positions of the joints at steps 0, 1, ... [rad], (T, n); the last is held."""
        q_ref = np.asarray(q_ref, dtype=float)
        self._ref = np.vstack([q_ref, np.repeat(q_ref[-1:], self.Np + 1, axis=0)])
        self._T = q_ref.shape[0]
        self._load_chunk(0)

    def _load_chunk(self, k0: int) -> None:
        """Precompute the reference terms of w for steps k0 .. k0 + CHUNK - 1."""
        n, Np = self.n, self.Np
        k1 = min(k0 + self.CHUNK, self._T)
        k0 = min(k0, k1 - 1)
        ks = np.arange(k0, k1)
        win = self._ref[ks[:, None] + np.arange(1, Np + 1)].reshape(ks.size, Np * n)
        zr = self._ref[ks] @ self._KA.T - win @ self.K.T  # (m, nU): z0's reference term
        cz = zr @ self.Cc.T
        self._pre = np.ascontiguousarray(np.hstack([
            self.tau * zr[:, :n], zr, cz - self.hi_c, (self.lo_c - cz)[:, self._perm_lo], np.zeros((ks.size, n)),
        ]))  # fmt: skip
        self._chunk0 = k0

    def reset_state(self, u_prev: np.ndarray, qd: np.ndarray | None, d: np.ndarray | None = None) -> None:
        """Restart from the previous input ``u_prev`` [N m] of the joints.

        Args:
            u_prev: input applied before the next step [N m], (n,).
            qd: previous velocity measurement (full state vector), if any.
            d: disturbance estimate [N m], default bias0 - u_prev (the previous input
                held the arm at rest).
        """
        xi = self._xi
        u_prev = np.array(u_prev, dtype=float)
        xi[self._iu] = u_prev
        xi[self._idm] = (self.bias0 - u_prev if d is None else np.asarray(d, float)) - self.bias0
        if qd is not None:
            xi[self._iqdp] = qd
        self._have_prev = qd is not None
        self._plan[:] = 0.0
        self._sticky = 0

    @property
    def u_prev(self) -> np.ndarray:
        """The last input [N m] of the joints (a copy)."""
        return self._xi[self._iu].copy()

    @property
    def d(self) -> np.ndarray:
        """The input-disturbance estimate [N m] (a copy)."""
        return self._xi[self._idm] + self.bias0

    @property
    def qd_prev(self) -> np.ndarray | None:
        """The previous velocity measurement (full state), None before the first step."""
        return self._xi[self._iqdp].copy() if self._have_prev else None

    @property
    def last_x(self) -> np.ndarray | None:
        """Solution [z; s] of the last backend solve (None after a fallback)."""
        if self._last is None:
            return None
        rq, x = self._last
        return np.concatenate([x[: self.nU] + self._last_z0, self._full_slacks(rq, x)])

    # ------------------------------------------------------------------ step
    def step(self, k: int, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Torque of the joints [N m], (n,), at control step ``k`` from the measured full
        state ``q``, ``qd`` (n_full,). The returned array is a new one, the caller's."""
        xi = self._xi
        xi[self._iq] = q
        xi[self._iqd] = qd
        if k in self.inject:
            self._update_estimate()
            return self._fallback(INJECTED_FAILURE, 0)
        j = (k if k < self._T else self._T - 1) - self._chunk0
        if not 0 <= j < self._pre.shape[0]:
            self._load_chunk(min(k, self._T - 1))
            j = 0
        wlin = self._wlin
        np.dot(self._Big if self._have_prev else self._Big0, xi, out=wlin)
        wlin += self._pre[j]
        xi[self._idm] = self._wdm
        xi[self._iqdp] = qd
        self._have_prev = True
        if self._we.max() <= 0.0:
            # The unconstrained optimum satisfies every row: it is the QP's solution.
            stats = self.stats
            stats.qp_skipped += 1
            stats.qp_iterations.append(0)
            self._plan[:] = self._wz
            u = self._wu.copy()
            xi[self._iu] = u
            return u
        self.stats.qp_solves += 1
        return self._solve()

    def _update_estimate(self) -> None:
        """The disturbance update alone (a step whose QP is not used)."""
        xi = self._xi
        if self._have_prev:
            xi[self._idm] = self._Big[self._o["dm"] : self._o["dm"] + self.n] @ xi
        xi[self._iqdp] = xi[self._iqd]
        self._have_prev = True

    def _solve(self) -> np.ndarray:
        """Solve with the output rows of the flags in play (violated at z0, or active at
        the last solve), adding flags until the solution satisfies every row. Then it is
        the full QP's solution: the row-set QP is a relaxation, its optimum is feasible,
        and s = 0 is optimal for the joints left out."""
        w = self._w
        np.negative(self._wehi, out=self._wneg)
        mask = int(self._pow2 @ (self._wout.max(axis=1) > 0.0).ravel()) | self._sticky
        full = (1 << 2 * self.n) - 1
        its = 0
        while True:
            rq = self._rowqps.get(mask) or self._row_qp(mask)
            w.take(rq.iu, out=rq.bu)
            w.take(rq.il, out=rq.bl)
            sol = rq.backend.solve(None, rq.bl, rq.bu)
            its += sol.iterations
            self.diagnostics.backend_solves += 1
            if not sol.ok:
                self.last_status = sol.status
                self._sticky = 0
                return self._fallback(sol.status, its)
            delta = sol.x[: self.nU]
            if rq.ver_M is None:
                break
            ev = rq.ver_M @ delta
            ev += w.take(rq.ver_idx, out=rq.ver_buf)
            if ev.max() <= self.PRIMAL_TOL or mask == full:
                break
            mask |= int(np.bitwise_or.reduce(rq.ver_bits[ev > self.PRIMAL_TOL]))
        self.last_status = sol.status
        lam_out = sol.lam[rq.out0 :]
        if rq.flag_bits.size:
            self._sticky = int(rq.flag_bits @ (lam_out.reshape(rq.flag_bits.size, self.Np) != 0.0).any(axis=1))
        else:
            self._sticky = 0
        self.stats.qp_iterations.append(its)
        self._last, self._last_z0 = (rq, sol.x), self._wz.copy()
        if self.record:
            self._record(rq, sol.x, lam_out)
        np.add(self._wz, delta, out=self._plan)
        u = self.tau * delta[: self.n]
        u += self._wu
        np.minimum(u, self.tau, out=u)  # round-off: the solver meets |u| <= tau to 1e-9
        np.maximum(u, self._ntau, out=u)
        self._xi[self._iu] = u
        return u

    def _full_slacks(self, rq: _RowQp, x: np.ndarray) -> np.ndarray:
        s = np.zeros(self.n)
        s[rq.joints] = x[self.nU :]
        return s

    def _row_qp(self, mask: int) -> _RowQp:
        rq = self._rowqps.get(mask)
        if rq is None:
            if len(self._rowqps) >= self.MAX_ROW_SETS:
                self._rowqps.clear()
            rq = self._rowqps[mask] = self._build_row_qp(mask)
            self.diagnostics.row_sets += 1
        return rq

    def _build_row_qp(self, mask: int) -> _RowQp:
        n, Np, nU, nc = self.n, self.Np, self.nU, self.nc
        o = self._o
        bits = np.array([b for b in range(2 * n) if mask >> b & 1], dtype=np.int64)
        side, jnt = np.divmod(bits, n)
        joints = np.unique(jnt)
        nJ = joints.size
        p = np.arange(Np)
        # Output rows (p, j) of each flag, flag-major: index r = p n + j into the nY rows.
        r_up = (p[None, :] * n + jnt[side == 0][:, None]).ravel()
        r_lo = (p[None, :] * n + jnt[side == 1][:, None]).ravel()
        order = np.concatenate([np.flatnonzero(side == 0), np.flatnonzero(side == 1)])
        bits, side, jnt = bits[order], side[order], jnt[order]
        col = np.searchsorted(joints, jnt)
        m_up, m_lo = r_up.size, r_lo.size
        A = np.zeros((nU + m_up + m_lo, nU + nJ))
        A[:nU, :nU] = self.L
        A[nU : nU + m_up, :nU] = self.ThS[r_up]
        A[nU + m_up :, :nU] = self.ThS[r_lo]
        sc_up = np.repeat(col[side == 0], Np)
        sc_lo = np.repeat(col[side == 1], Np)
        A[nU + np.arange(m_up), nU + sc_up] = -1.0  # ThS d - s <= hi - c
        A[nU + m_up + np.arange(m_lo), nU + sc_lo] = 1.0  # ThS d + s >= lo - c
        a = np.arange(nU)
        iu = np.concatenate([o["neg"] + a, np.full(nJ, o["inf"]), o["neg"] + nU + a, o["neg"] + 2 * nU + r_up,
                             np.full(m_lo, o["inf"])])  # fmt: skip
        e_lo = o["e"] + nc  # lo - c, rows [out, box, in]
        il = np.concatenate([e_lo + self.nY + a, np.full(nJ, o["0"]), e_lo + self.nY + nU + a, np.full(m_up, o["-inf"]),
                             e_lo + r_lo])  # fmt: skip
        H = np.zeros((nU + nJ, nU + nJ))
        H[:nU, :nU] = self.Huu
        H[nU:, nU:] = self._hs * np.eye(nJ)
        f = np.concatenate([np.zeros(nU), np.full(nJ, self.rho)])
        rq = _RowQp()
        rq.mask, rq.flag_bits, rq.joints = mask, 1 << bits, joints
        rq.iu, rq.il = iu.astype(np.intp), il.astype(np.intp)
        rq.bu, rq.bl = np.zeros(iu.size), np.zeros(il.size)
        rq.out0 = nU + nJ + nU
        lo0 = np.where(np.isfinite(self._w[rq.il]), -1.0, -np.inf)
        hi0 = np.where(np.isfinite(self._w[rq.iu]), 1.0, np.inf)
        rq.backend = make_backend(self.solver, H, A, f, lo0, hi0)
        # Rows left out, checked after the solve: e + (+-ThS) delta <= tol.
        out_bits = np.array([b for b in range(2 * n) if not mask >> b & 1], dtype=np.int64)
        if out_bits.size:
            o_side, o_j = np.divmod(out_bits, n)
            r = (o_j[:, None] + p[None, :] * n).ravel()
            s_r = np.repeat(o_side, Np)
            rq.ver_M = np.ascontiguousarray(self.ThS[r] * np.where(s_r == 0, 1.0, -1.0)[:, None])
            rq.ver_idx = np.where(s_r == 0, o["e"] + 2 * nU + r, e_lo + r).astype(np.intp)
            rq.ver_bits = np.repeat(1 << out_bits, Np)
            rq.ver_buf = np.zeros(r.size)
        else:
            rq.ver_M = rq.ver_idx = rq.ver_bits = rq.ver_buf = None
        return rq

    def _fallback(self, status: str, iterations: int) -> np.ndarray:
        """Safe input: the previous plan shifted by one step, clipped to the bounds."""
        n, stats = self.n, self.stats
        stats.qp_fallbacks += 1
        stats.fallback_reasons.append(status)
        stats.qp_iterations.append(iterations)
        plan = self._plan
        plan[:-n] = plan[n:].copy()
        plan[-n:] = 0.0
        u_prev = self._xi[self._iu].copy()
        du = np.clip(self.tau * plan[:n], -self.du_max, self.du_max)
        u = np.clip(u_prev + du, -self.tau, self.tau)
        plan[:n] = (u - u_prev) / self.tau
        self._xi[self._iu] = u
        self._last = None
        return u

    def _record(self, rq: _RowQp, x: np.ndarray, lam_out: np.ndarray) -> None:
        s = self._full_slacks(rq, x)
        dg = self.diagnostics
        np.maximum(dg.max_slack, s, out=dg.max_slack)
        mult = np.zeros(self.n)
        for i, fb in enumerate(rq.flag_bits):
            mult[(int(fb).bit_length() - 1) % self.n] += np.abs(lam_out[i * self.Np : (i + 1) * self.Np]).sum()
        ratio = np.where(s <= self.PRIMAL_TOL, mult / self.rho, 0.0)
        np.maximum(dg.max_multiplier_ratio, ratio, out=dg.max_multiplier_ratio)

    # ------------------------------------------------------------------ inspection
    def full_qp(self) -> dict[str, np.ndarray]:
        """The complete QP of the last step in the unshifted variables x = [z; s] (copies).

        ``0.5 x' H x + f' x`` subject to ``lower <= [x; A x] <= upper``, rows [inputs;
        upper output rows; lower output rows] (n Nu + 2 n Np), the output rows ordered
        (p, joint). Valid after a step that was not injected to fail.
        """
        n, Np, nU, nY = self.n, self.Np, self.nU, self.nY
        nx = nU + n
        z0 = self._wz
        c = self._wehi + self.hi_c  # row values at z0
        base = c - self.Cc @ z0
        ut, yfree = base[nU : 2 * nU], base[2 * nU :]
        H = np.zeros((nx, nx))
        H[:nU, :nU] = self.Huu
        H[nU:, nU:] = self._hs * np.eye(n)
        E = np.kron(np.ones((Np, 1)), np.eye(n))
        A = np.zeros((nU + 2 * nY, nx))
        A[:nU, :nU] = self.L
        A[nU : nU + nY, :nU] = self.ThS
        A[nU : nU + nY, nU:] = -E
        A[nU + nY :, :nU] = self.ThS
        A[nU + nY :, nU:] = E
        f = np.concatenate([-self.Huu @ z0, np.full(n, self.rho)])
        lower = np.concatenate([self.lo_c[:nU], np.zeros(n), -1.0 - ut, np.full(nY, -np.inf),
                                self.lo_c[2 * nU :] - yfree])  # fmt: skip
        upper = np.concatenate([self.hi_c[:nU], np.full(n, np.inf), 1.0 - ut, self.hi_c[2 * nU :] - yfree,
                                np.full(nY, np.inf)])  # fmt: skip
        return {"H": H, "A": A, "f": f, "lower": lower, "upper": upper}


class MpcController(Controller):
    """Linear MPC on all six joints (the paper's ``mpc``), or on a subset ``joints``.

    Args:
        dynamics: the dynamics-terms function (read once, for M0, N0, G0, F0 at q0 = 0).
        Ts: control period [s].
        params: MPC tuning (validated here for the joints).
        joints: controlled joints, 0-based (default all six); the others get zero torque.
        diagnostics: record slack and multiplier statistics (:class:`MpcDiagnostics`).

    Fault injection: :meth:`inject_qp_failure`. Parameter changes between steps:
    :meth:`set_params`.
    """

    name = "mpc"
    uses_qp = True

    def __init__(
        self,
        dynamics: MujocoDynamics,
        Ts: float,
        params: MpcParams,
        joints: Iterable[int] | None = None,
        *,
        diagnostics: bool = False,
    ) -> None:
        super().__init__(dynamics, Ts)
        self.joints = tuple(range(NJ)) if joints is None else tuple(int(j) for j in joints)
        self._idx = np.array(self.joints)
        self._full = self.joints == tuple(range(NJ))
        lin = self.linearisation()
        self.M0 = lin.M
        self.bias0 = lin.N + lin.G + lin.F
        self._diag = diagnostics
        self.core: LinearMpc | None = None
        self._q_ref: np.ndarray | None = None
        self.set_params(params)

    @property
    def solver_name(self) -> str:
        return self.core.solver_name

    @property
    def horizon(self) -> int:
        return self.core.Np

    def set_params(self, params: MpcParams) -> None:
        """Replace the tuning (validated as at construction) and rebuild the QP.

        May be called between steps: the previous input, the disturbance estimate, the
        reference and the statistics carry over; the previous plan (used by a fallback)
        is dropped. A larger ``Np`` reads the reference further ahead; beyond the samples
        given to :meth:`reset` the last one is held.

        Raises:
            ParameterError: if a value is out of range (the controller is unchanged).
        """
        params = params.validated(self.joints, self.name)
        self.core = _rebuild(self.core, self.M0, self.bias0, self.Ts, params, self._idx, self._diag, self._q_ref)
        self.params = params

    def inject_qp_failure(self, steps: Iterable[int]) -> None:
        """Treat the QP solves of the given control steps as failed (for fault tests).

        At each listed step ``k`` (the ``k`` passed to :meth:`compute`, counted from the
        last :meth:`reset`) no QP solution is used, whether or not a solve was needed: the
        controller falls back to its previous plan shifted by one step, clipped to the
        bounds, counts ``stats.qp_fallbacks`` and records ``"injected failure"`` in
        ``stats.fallback_reasons``. Replaces earlier injections; kept across
        :meth:`reset` and :meth:`set_params`. ``inject_qp_failure(())`` clears them.
        """
        self.core.inject.clear()
        self.core.inject.update(int(k) for k in steps)

    def reset(self, ref: TrajectoryPoint, q: np.ndarray, qd: np.ndarray, u_prev: np.ndarray | None = None) -> None:
        super().reset(ref, q, qd, u_prev)
        u_prev = self.dynamics.gravity(q) if u_prev is None else np.asarray(u_prev, float)
        self._q_ref = np.asarray(ref.q, float)[:, self._idx]
        self.core.set_reference(self._q_ref)
        self.core.stats = self.stats
        self.core.reset_state(u_prev[self._idx], None)

    def compute(self, k: int, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        u = self.core.step(k, q, qd)
        if self._full:
            return u
        tau = np.zeros(NJ)
        tau[self._idx] = u
        return tau

    @property
    def diagnostics(self) -> MpcDiagnostics:
        return self.core.diagnostics


def _rebuild(
    old: LinearMpc | None,
    M0: np.ndarray,
    bias0: np.ndarray,
    Ts: float,
    params: MpcParams,
    idx: np.ndarray,
    diagnostics: bool,
    q_ref: np.ndarray | None,
) -> LinearMpc:
    """A new :class:`LinearMpc` for joints ``idx`` (of six) that carries over the state of
    ``old`` (previous input, disturbance estimate, statistics, injected failures)."""
    core = LinearMpc(
        M0[np.ix_(idx, idx)], bias0[idx], Ts, params, PAPER.torque_limit[idx], PAPER.q_min[idx],
        PAPER.q_max[idx], joints=idx, n_full=NJ, diagnostics=diagnostics,
    )  # fmt: skip
    if old is not None:
        core.reset_state(old.u_prev, old.qd_prev, old.d)
        core.stats, core.inject = old.stats, old.inject
    if q_ref is not None:
        core.set_reference(q_ref)
    return core
