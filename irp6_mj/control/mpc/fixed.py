"""The engine of the fixed model (``linearisation = "initial"``, exact soft limits or hard ones).

Its matrices are compiled once (:func:`~irp6_mj.control.mpc.fixed_maps.compile_maps`) from
the problem's parametric QP (:meth:`~irp6_mj.control.mpc.problem.MpcProblem.parametric`)
with theta the engine's state vector and reference window, the maps from theta taken from
the functions the time-varying engine evaluates; the tests check every step of both
scenarios against a cold solve of the step's QP:

* A step is affine in xi = [q; qd; u(k-1); d - b0; qd(k-1)] plus a reference term known
  at reset, so one matrix-vector product w = W xi + pre_k yields the unconstrained
  optimum z0, its input, the disturbance update and the violation of every row at z0
  (``pre_k`` is precomputed for :attr:`FixedModelMpc.CHUNK` steps at a time). If no row
  is violated z0 is the QP's solution and no solver runs.
* Otherwise the last plan's working set, with up to three rows added or dropped, in one
  compiled call with the product above (:func:`~irp6_mj.control.mpc.active_set.fixed_step`,
  S = C H^-1 C' precomputed), accepted where the full QP's KKT conditions hold.
* Where that does not finish, the hard QP is solved in the shifted variables delta = z - z0 (its linear
  term is then zero, only bounds change) with the output rows of the (joint, side)
  pairs in play; rows left out are checked at the solution and added if violated. Each
  row set keeps its own warm-started backend, set up on first use.
* If the hard QP is infeasible the step goes to the relaxed limits and, if need be, the
  least-violation stages (:func:`~irp6_mj.control.mpc.soft_limits.solve_relaxed`) on the
  step's QP (:meth:`FixedModelMpc.step_qp`); the relaxed QP's backend (the hard QP's
  matrices) is set up with the engine, so no step in the loop pays for it. Hard output
  rows (``OutputBounds(soft=False)``) have no relaxed limits: such a step fails
  (:data:`~irp6_mj.control.mpc.records.HARD_INFEASIBLE`) and the MPC falls back.

The work vector ``w`` holds, in this order (offsets in :class:`~irp6_mj.control.mpc.row_sets.WorkLayout`): the input if z0
is the answer (n), z0 (nU), the violations ``c - hi`` of rows [box; inputs; outputs]
(nc), the violations ``lo - c`` of rows [outputs; box; inputs] (nc), the updated
disturbance (n), then ``hi - c`` (nc, filled on the solve path) and the constants
0, +inf, -inf that unbounded sides gather.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from irp6_mj.control.mpc.condensed import CondensedQp
from irp6_mj.control.mpc.core import LinearMpc
from irp6_mj.control.mpc.fixed_maps import compile_maps
from irp6_mj.control.mpc.model import KnownTorque
from irp6_mj.control.mpc.problem import MpcProblem
from irp6_mj.control.mpc.records import HARD_INFEASIBLE, INJECTED_FAILURE
from irp6_mj.control.mpc.row_sets import FlagRows, RowSetQp, WorkLayout
from irp6_mj.control.mpc.soft_limits import PRIMAL_TOL, SoftSolution, solve_relaxed
from irp6_mj.control.mpc.stages import DUAL_TOL
from irp6_mj.control.params import MpcParams
from irp6_mj.model.dynamics import MujocoDynamics


class FixedModelMpc(LinearMpc):
    """The MPC of :mod:`~irp6_mj.control.mpc.core` on precomputed matrices.

    Args: as :class:`~irp6_mj.control.mpc.core.LinearMpc`.
    """

    CHUNK = 1024
    """Control steps whose reference terms are precomputed together."""
    MAX_ROW_SETS = 256
    """Row-set QPs kept set up (the cache is emptied when full)."""

    def __init__(self, dynamics: MujocoDynamics, Ts: float, params: MpcParams, joints: Iterable[int],
                 problem: MpcProblem | None = None) -> None:  # fmt: skip
        super().__init__(dynamics, Ts, params, joints, problem)
        n, Np, Nu, nU, nY = self.n, self.Np, self.Nu, self.nU, self.nY
        init = self.linearisation.initial
        self.M0, self.bias0 = init.M[0].copy(), init.bias[0].copy()
        nc = self.nc = 2 * nU + nY
        maps = compile_maps(self.problem, self.joints, self.nv, Np, Nu, Ts, self.tau_max, self.alpha, init.Minv_s,
                            self.M0, self.disturbance_gain)  # fmt: skip
        pqp, x = maps.qp, maps.xi
        self._iu, self._idm, self._iqdp = x.u, x.dm, x.qd_prev
        self.H = H = pqp.H  # (nU, nU)
        self.Cc = Cc = maps.Cc  # rows c = Cc z + E theta in [lo_c, hi_c]
        self.L, self.ThS = Cc[nU : 2 * nU], Cc[2 * nU :]
        self.lo_c, self.hi_c = pqp.lo, pqp.hi
        self._maps, self._perm_lo = maps, maps.perm_lo
        self._W0T, self._WT = maps.W0T, maps.WT  # first step of a run (no previous velocity), then every step
        self._soft_outputs = bool(pqp.rows[2].soft)  # hard output rows: a step no plan keeps falls back
        self._o = o = WorkLayout.of(n, nU, nc)
        nlin = o.hi_minus_c  # the part of w that the product with xi writes
        self._w = np.zeros(o.size)
        self._w[o.zero :] = (0.0, np.inf, -np.inf)
        self._wu = self._w[o.u : o.u + n]
        self._wz = self._w[o.z : o.z + nU]
        self._wehi = self._w[o.e_hi : o.e_hi + nc]
        self._wneg = self._w[o.hi_minus_c : o.hi_minus_c + nc]
        self._wout = self._w[o.e_hi + 2 * nU : o.e_lo + nY].reshape(2, Np, n)  # out rows [hi; lo]
        self._pow2 = 1 << np.arange(2 * n, dtype=np.int64)  # flag bit side * n + joint, side 0: upper
        from irp6_mj.control.mpc.active_set import WorkingSet, fixed_step  # numba, imported with the engine

        dw = np.vstack([self.tau_max[:, None] * np.eye(nU)[:n], np.eye(nU), Cc, -Cc[self._perm_lo]])  # d w / d delta
        self._ws = WorkingSet(H, Cc, dw, o.e_hi, self._perm_lo, PRIMAL_TOL, DUAL_TOL)
        self._fixed_step = fixed_step
        self._ws_z = self._ws.buf[o.z : o.z + nU]  # the plan in the working set's work vector
        self._bits_of_ws = False  # the last plan's active sides are the working set's (not yet as bits)
        self._no_slack = np.zeros(n)
        self._no_slack.flags.writeable = False
        self._no_lam = np.zeros(0)
        self._rowqps: dict[int, RowSetQp] = {}
        self._flags = FlagRows(o, self.ThS, n=n, Np=Np, Nu=Nu)  # each flag's rows, for the row sets
        # The relaxed QP (soft_limits.solve_relaxed) has the hard QP's matrices, fixed: its backend is set up here,
        # so that the first step with a joint outside its range (the paper's start) pays no set-up in the loop.
        self._stages.prepare("relaxed", H, Cc[nU:])
        self._active_bits = 0
        self._xi = np.zeros(x.size)
        self._have_prev = False
        self._pre = np.zeros((1, nlin))
        self._chunk0 = 0
        # A filter start other than q (MpcParams.reference = "clipped", LinearMpc.filter_start) is q_d(k) moved
        # by q - q_start in the window (the reference trajectory reads q_d(k) - q_start): its terms of w, per
        # unit of q - q_start, from the same map as the window's.
        unit = np.eye(n, (Np + 1) * n)  # window row 0, joint by joint
        self._start_terms = np.ascontiguousarray(maps.window_terms(unit, constant=False).T)
        self._reference_changed()
        self.reset_state(np.zeros(n))
        self._row_qp(0)  # the backends for the input rows alone, and for every row
        self._row_qp((1 << 2 * n) - 1)

    @property
    def cond_H(self) -> float:
        """Condition number of the QP's Hessian (2-norm)."""
        return float(np.linalg.cond(self.H))

    # ------------------------------------------------------------------ state
    def _reference_changed(self) -> None:
        self._load_chunk(0)

    def _load_chunk(self, k0: int) -> None:
        """Precompute the reference terms of w for steps k0 .. k0 + CHUNK - 1."""
        n, Np, T = self.n, self.Np, self._ref.T
        k1 = min(k0 + self.CHUNK, T)
        k0 = min(k0, k1 - 1)
        ks = np.arange(k0, k1)
        ref = self._ref.q[:, self.joints]
        win = ref[ks[:, None] + np.arange(Np + 1)].reshape(ks.size, (Np + 1) * n)  # q_d(k..k+Np)
        self._pre = np.ascontiguousarray(self._maps.window_terms(win))
        self._chunk0 = k0

    def reset_state(self, u_prev: np.ndarray, qd_prev: np.ndarray | None = None, d: np.ndarray | None = None) -> None:
        self.ranges.restart()
        xi = self._xi
        u_prev = np.array(u_prev, dtype=float)
        xi[self._iu] = u_prev
        xi[self._idm] = (self.bias0 - u_prev if d is None else np.asarray(d, float)) - self.bias0
        if qd_prev is not None:
            xi[self._iqdp] = qd_prev
        self._have_prev = qd_prev is not None
        self.plan[:] = 0.0
        self._active_bits = 0
        self._bits_of_ws = False
        self._ws.clear(valid=True)
        self._stages.clear_hints()

    @property
    def u_prev(self) -> np.ndarray:
        return self._xi[self._iu].copy()

    @property
    def d(self) -> np.ndarray:
        return self._xi[self._idm] + self.bias0

    @property
    def qd_prev(self) -> np.ndarray | None:
        return self._xi[self._iqdp].copy() if self._have_prev else None

    # ------------------------------------------------------------------ step
    def step(self, k: int, q: np.ndarray, qd: np.ndarray, known: KnownTorque | None = None) -> np.ndarray:
        if known is not None:
            raise ValueError("the fixed-model engine takes no known torque: build the MPC with known_torque=True")
        xi = self._xi
        u_prev = xi[self._iu].copy()
        self._measured(q[self.joints])
        T = self._ref.T
        j = (k if k < T else T - 1) - self._chunk0
        if not 0 <= j < self._pre.shape[0]:
            self._load_chunk(min(k, T - 1))
            j = 0
        ws = self._ws
        pre = self._pre[j]
        if self._clipped_reference:
            moved = self._q_now - self.filter_start(self._q_now)
            if np.count_nonzero(moved):
                pre = pre + self._start_terms @ moved
        # xi takes q, qd, then the updated disturbance and qd as the previous velocity
        code = self._fixed_step(self._WT if self._have_prev else self._W0T, q, qd, xi, pre, self._w, ws.SG,
                                ws.ip, ws.iv, ws.fv, ws.mats)  # fmt: skip
        self._have_prev = True
        if k in self.inject:
            u = self._fallback(INJECTED_FAILURE, 0, u_prev)
        elif code == 0:
            # The unconstrained optimum satisfies every row: it is the QP's solution.
            stats = self.stats
            stats.qp_skipped += 1
            stats.qp_iterations.append(0)
            self.last_status = "optimal"
            self.last_solution = SoftSolution(
                self._wz.copy(), np.zeros(self.n), True, "optimal", 0, "hard", self._no_lam
            )
            self._active_bits = 0
            self._bits_of_ws = False
            self._ws.clear(valid=True)
            self._stages.clear_hints()
            self.plan[:] = self._wz
            u = self._wu.copy()
        else:
            self.stats.qp_solves += 1
            if code > 0:  # the working set, from the last plan's, gives the optimum: no solver
                self._bits_of_ws = True
                sol = SoftSolution(self._ws_z.copy(), self._no_slack, True, "optimal", code, "hard", ws.multipliers())
                u = self.accept_plan(sol, u_prev)
            else:
                u = self._solve(u_prev)
        xi[self._iu] = u
        return u

    def _solve(self, u_prev: np.ndarray) -> np.ndarray:
        """The hard QP on the row sets in play (module docstring), else the least violation."""
        w = self._w
        np.negative(self._wehi, out=self._wneg)
        if self._bits_of_ws:
            self._active_bits = self._bits(self._ws.multipliers())
            self._bits_of_ws = False
        sides_bits = int(self._pow2 @ (self._wout.max(axis=1) > 0.0).ravel()) | self._active_bits
        full = (1 << 2 * self.n) - 1
        its = 0
        while True:
            rq = self._rowqps.get(sides_bits) or self._row_qp(sides_bits)
            w.take(rq.iu, out=rq.bu)
            w.take(rq.il, out=rq.bl)
            sol = rq.backend.solve(None, rq.bl, rq.bu)
            its += sol.iterations
            self.diagnostics.backend_solves += 1
            if not sol.ok:
                break
            delta = sol.x
            if rq.ver_M is None:
                return self._accept_delta(rq, sol.lam, delta, sol.status, its, u_prev)
            ev = rq.ver_M @ delta
            ev += w.take(rq.ver_idx, out=rq.ver_buf)
            if ev.max() <= PRIMAL_TOL or sides_bits == full:
                return self._accept_delta(rq, sol.lam, delta, sol.status, its, u_prev)
            sides_bits |= int(np.bitwise_or.reduce(rq.ver_bits[ev > PRIMAL_TOL]))
        self._active_bits = 0
        self._ws.clear(valid=False)
        if not self._soft_outputs:  # hard output rows: no plan keeps them, the step fails
            return self._fallback(f"{HARD_INFEASIBLE} ({sol.status})", its, u_prev)
        stages, dg = self._stages, self.diagnostics
        solves0, set_up0 = stages.solves, stages.set_up
        lv = solve_relaxed(self.step_qp(), self.last_relaxation, self.solver, its, stages,
                           penalty=self.slack_cost.penalty, quadratic=self.slack_cost.quadratic,
                           tolerance=self.strategy.violation_tol, sides=(sides_bits & self._pow2 != 0).reshape(2, self.n),
                           granted=self.tolerance_joints)  # fmt: skip
        dg.backend_solves += stages.solves - solves0
        dg.row_sets += stages.set_up - set_up0
        return self.accept_plan(lv, u_prev) if lv.ok else self._fallback(lv.status, lv.iterations, u_prev)

    def _accept_delta(self, rq: RowSetQp, lam: np.ndarray, delta: np.ndarray, status: str, its: int,
                      u_prev: np.ndarray) -> np.ndarray:  # fmt: skip
        full = np.zeros(self.nc)  # the multipliers of every row of [z; A z]
        # Both sides of a joint in play list its output rows twice (an upper and a lower row):
        # the sum keeps the active side's multiplier (the other side's is 0).
        np.add.at(full, rq.full_rows, lam)
        self._active_bits = self._bits(full)
        self._ws.keep(full)
        return self.accept_plan(
            SoftSolution(delta + self._wz, np.zeros(self.n), True, status, its, "hard", full), u_prev
        )

    def _bits(self, lam: np.ndarray) -> int:
        """The output sides with a nonzero multiplier in ``lam`` (every row), as bits."""
        r = np.flatnonzero(lam[2 * self.nU :])
        side = (lam[2 * self.nU + r] < 0.0).astype(np.int64)
        return int(np.bitwise_or.reduce(self._pow2[side * self.n + r % self.n], initial=0))

    def _row_qp(self, sides_bits: int) -> RowSetQp:
        rq = self._rowqps.get(sides_bits)
        if rq is None:
            if len(self._rowqps) >= self.MAX_ROW_SETS:
                self._rowqps.clear()
            rq = self._rowqps[sides_bits] = RowSetQp(sides_bits, self._o, self._w, self.H, self.L, self.ThS, n=self.n,
                                                     Np=self.Np, Nu=self.Nu, solver=self.solver, flags=self._flags)  # fmt: skip
            self.diagnostics.row_sets += 1
        return rq

    # ------------------------------------------------------------------ inspection
    def step_qp(self) -> CondensedQp:
        """The hard QP of the last step in the unshifted variables z (copies).

        Its linear term follows from z0 being the unconstrained optimum: f = -H z0.
        """
        z0 = self._wz.copy()
        c = self._wehi + self.hi_c  # row values at z0
        base = c - self.Cc @ z0  # the rows' constant parts: [0; u_prev / tau; y_free]
        return CondensedQp(H=self.H.copy(), f=-self.H @ z0, A=np.vstack([self.L, self.ThS]),
                           lower=self.lo_c - base, upper=self.hi_c - base, n=self.n, Np=self.Np,
                           Nu=self.Nu)  # fmt: skip
