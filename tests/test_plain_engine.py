"""The plain engine (PlainMpc) step by step: its row sets, least-violation starts,
counters and multipliers against the algorithm of its docstring and cold solves, the
"predicted" plan against a rollout, its state after a reset, failures and the penalty."""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np
import pytest

from irp6_mj.control.mpc import INJECTED_FAILURE, DaqpBackend, MpcController, PlainMpc, kkt_residuals, solve_exact
from irp6_mj.control.mpc.backends import QpSolution
from irp6_mj.control.mpc.condensed import CondensedQp
from irp6_mj.control.mpc.model import KnownTorque
from irp6_mj.control.mpc.soft_limits import (
    PRIMAL_TOL,
    SLACK_TOL,
    SoftSolution,
    StageSolvers,
    penalty_qp,
    solve_penalty,
)
from irp6_mj.control.params import MpcParams
from irp6_mj.control.sets import parameter_set
from irp6_mj.model.dynamics import MujocoDynamics
from irp6_mj.model.params import PAPER
from irp6_mj.simulation.closed_loop import ClosedLoop
from irp6_mj.simulation.scenarios import get_scenario

WRIST = (3, 4, 5)


@pytest.fixture(scope="module")
def dyn(model: Any) -> MujocoDynamics:
    return MujocoDynamics(model)


class Recorder(StageSolvers):
    """StageSolvers that records every solve: (key, problem, result)."""

    def __init__(self, solver: str, *, fixed_matrices: bool = False) -> None:
        super().__init__(solver, fixed_matrices=fixed_matrices)
        self.calls: list[tuple[Any, Any, QpSolution]] = []

    def solve(self, key: Any, problem: Any) -> QpSolution:
        res = super().solve(key, problem)
        self.calls.append((key, problem, res))
        return res


def _recorded(mpc: PlainMpc) -> Recorder:
    """Replace the engine's stage solvers by a fresh Recorder (same settings)."""
    rec = Recorder(mpc.solver, fixed_matrices=mpc._stages.fixed_matrices)
    mpc._stages = rec
    return rec


def _wrist_engine(dyn: MujocoDynamics, **change: Any) -> PlainMpc:
    """A PlainMpc on the wrist, Np = 8, Nu = 3, exact soft limits (``change`` overrides)."""
    base = dict(Np=8, Nu=3, psi=(1000.0,) * 3, lam=(1e-4,) * 3, T_ref=0.0)
    p = MpcParams(**{**base, **change}).validated(WRIST)
    return PlainMpc(dyn, 0.01, p, WRIST)


def _pairs(rows: np.ndarray, lower: np.ndarray, upper: np.ndarray, tol: float, Np: int, n: int) -> np.ndarray:
    """(side, joint) flags: upper side where rows exceed upper by more than tol, lower likewise, (2, n)."""
    return np.stack([(rows - upper > tol).reshape(Np, n).any(axis=0), (lower - rows > tol).reshape(Np, n).any(axis=0)])


def _start_key(tag: str, sides: np.ndarray, n: int) -> Any:
    """A stage's key from its output sides in play (2, n): flat indices side * n + joint."""
    return tag if sides.all() else (tag, *np.flatnonzero(sides.ravel()).tolist())


def _sides_of(key: Any, n: int) -> np.ndarray:
    """The output sides (2, n) of a stage's key."""
    out = np.zeros(2 * n, dtype=bool)
    out[list(key[1:]) if isinstance(key, tuple) else slice(None)] = True
    return out.reshape(2, n)


def _is_stage(key: Any) -> bool:
    """A least-violation stage's key (soft_limits: "1", "2", or those with the joints)."""
    return key in ("1", "2") or (isinstance(key, tuple) and key[0] in ("1", "2"))


class Checker:
    """Checks each step of a PlainMpc (exact soft limits) against the algorithm of
    plain.py's docstring, with its own record of the active pairs and crossing joints."""

    def __init__(self, mpc: PlainMpc) -> None:
        self.mpc = mpc
        self.rec = _recorded(mpc)
        self.sticky = np.zeros((2, mpc.n), dtype=bool)
        self.lv = np.zeros((2, mpc.n), dtype=bool)  # the sides the last least-violation plan crossed
        self.hint = np.zeros((2, mpc.n), dtype=bool)  # the sides stage 1 last needed (reset by a hard plan)
        self.seen: set = set()
        self.kinds: list[str] = []

    def step(self, k: int, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        mpc, rec = self.mpc, self.rec
        n, Np, nU = mpc.n, mpc.Np, mpc.nU
        stats, dg = mpc.stats, mpc.diagnostics
        before = (stats.qp_solves, stats.qp_skipped, dg.backend_solves, dg.row_sets, len(rec.calls))
        u_prev = mpc.u_prev
        u = mpc.step(k, q, qd)
        calls = rec.calls[before[4] :]
        qp, sol = mpc.step_qp(), mpc.last_solution
        np.testing.assert_allclose(u, np.clip(u_prev + mpc.tau_max * sol.z[:n], -mpc.tau_max, mpc.tau_max), atol=1e-12)
        assert mpc.last_status == sol.status == "optimal"
        assert stats.qp_iterations[-1] == sol.iterations == sum(c[2].iterations for c in calls)
        assert dg.backend_solves - before[2] == len(calls)
        new = {c[0] for c in calls} - self.seen
        assert dg.row_sets - before[3] == len(new)
        self.seen |= new
        z0 = np.linalg.solve(qp.H, -qp.f)
        if qp.violation(z0).max() <= 0.0:  # skipped: the unconstrained optimum
            assert calls == [] and stats.qp_skipped == before[1] + 1 and stats.qp_solves == before[0]
            assert sol.stage == "hard" and sol.iterations == 0 and isinstance(sol.lam, np.ndarray)
            assert not sol.lam.any() and not sol.slack.any()
            np.testing.assert_array_equal(sol.z, z0)
            self.sticky[:] = False
            self.hint[:] = False
            self.kinds.append("skipped")
            return u
        assert stats.qp_solves == before[0] + 1 and stats.qp_skipped == before[1]
        i = 0
        if self.lv.any():  # the least violation first, from the sides in play and those stage 1 last needed
            out = qp.side_violation(z0) > 0.0
            assert calls[0][0] == _start_key("1", out | self.lv | self.hint, n)
            while i < len(calls) and _is_stage(calls[i][0]):
                i += 1
            if i == len(calls):  # it proved the hard QP infeasible
                assert sol.stage == "least violation" and sol.least.max() > SLACK_TOL
                return self._least(qp, sol, u)
            last1 = [c for c in calls[:i] if c[0] == "1" or c[0][0] == "1"][-1]  # stage 1's last plan
            assert qp.output_violation(last1[2].x[:nU]).max() <= SLACK_TOL
        out = qp.output_rows
        rows0 = qp.rows(z0)[out]
        flags = _pairs(rows0, qp.lower[out], qp.upper[out], 0.0, Np, n) | self.sticky
        while True:
            key, prob, res = calls[i]
            i += 1
            assert not _is_stage(key) and key[1:] == tuple(flags.ravel().tolist())  # a row set's own backend
            sel = np.flatnonzero(np.tile(flags.any(axis=0), Np))
            js = sel % n
            np.testing.assert_array_equal(prob.A, np.vstack([qp.A[:nU], qp.A[nU:][sel]]))
            lo = np.where(flags[1, js], qp.lower[out][sel], -np.inf)
            hi = np.where(flags[0, js], qp.upper[out][sel], np.inf)
            np.testing.assert_array_equal(prob.lower, np.concatenate([qp.lower[: 2 * nU], lo]))
            np.testing.assert_array_equal(prob.upper, np.concatenate([qp.upper[: 2 * nU], hi]))
            if not res.ok:  # the hard QP is infeasible: the least violation from the pairs in play
                assert calls[i][0] == _start_key("1", flags | self.lv | self.hint, n)
                assert sol.stage == "least violation"
                return self._least(qp, sol, u)
            bad = _pairs(qp.A[nU:] @ res.x, qp.lower[out], qp.upper[out], PRIMAL_TOL, Np, n) & ~flags
            if not bad.any():
                break
            flags |= bad
        assert i == len(calls) and sol.stage == "hard"
        np.testing.assert_array_equal(sol.z, res.x)
        full = np.zeros(2 * nU + mpc.nY)
        full[: 2 * nU] = res.lam[: 2 * nU]
        full[2 * nU + sel] = res.lam[2 * nU :]
        np.testing.assert_array_equal(sol.lam, full)
        res_kkt = kkt_residuals(qp.H, qp.A, qp.f, qp.lower, qp.upper, sol.z, sol.lam)
        scale = np.abs(qp.H).max()
        assert res_kkt["primal"] < 1e-8 and res_kkt["stationarity"] < 1e-7 * scale, res_kkt
        assert res_kkt["dual"] == 0.0 and res_kkt["complementarity"] < 1e-7 * scale, res_kkt
        ref = solve_exact(qp)
        assert ref.stage == "hard"
        np.testing.assert_allclose(sol.z, ref.z, atol=1e-7, rtol=0)
        lam_out = sol.lam[2 * nU :].reshape(Np, n)
        self.sticky = np.stack([(lam_out > 0).any(axis=0), (lam_out < 0).any(axis=0)])
        self.lv[:] = False
        self.hint[:] = False
        assert not self.mpc._stages.hints
        self.kinds.append("lv, rows" if any(_is_stage(c[0]) for c in calls) else "rows")
        return u

    def _least(self, qp: CondensedQp, sol: SoftSolution, u: np.ndarray) -> np.ndarray:
        p = self.mpc.params
        ref = solve_exact(qp, penalty=p.slack_penalty, quadratic=p.slack_quadratic, tolerance=p.violation_tol)
        assert ref.stage == "least violation"
        np.testing.assert_allclose(sol.slack, ref.slack, atol=1e-6, rtol=0)
        assert abs(qp.cost(sol.z) - qp.cost(ref.z)) <= 1e-6 * (1.0 + abs(qp.cost(ref.z)))
        self.sticky[:] = False
        self.lv = qp.side_violation(sol.z) > 0.0
        ones = [c[0] for c in self.rec.calls if _is_stage(c[0]) and c[0][0] == "1"]
        self.hint = _sides_of(ones[-1], self.mpc.n)  # the sides stage 1's last solve had
        np.testing.assert_array_equal(self.mpc._stages.hints["1"], self.hint)
        self.kinds.append("least violation")
        return u


def _run_checked(model: Any, dyn: MujocoDynamics, scenario: str, steps: int, **change: Any) -> Checker:
    ps = parameter_set("paper")
    ctrl = MpcController(dyn, ps.Ts, replace(ps.mpc, **change))
    ctrl.mpc = PlainMpc(dyn, ps.Ts, ctrl.params, range(6))
    checker = Checker(ctrl.mpc)
    ctrl.compute = checker.step  # type: ignore[method-assign]
    sc = get_scenario(scenario)
    loop = ClosedLoop(model, ctrl, sc.trajectory(), sc.duration)
    loop.step(steps)
    return checker


@pytest.mark.parametrize(("mode", "steps"), [("initial", 56), ("predicted", 53)])
def test_paper_start_steps_follow_the_documented_row_sets_and_stages(
    model: Any, dyn: MujocoDynamics, mode: str, steps: int
) -> None:
    """Paper start (q4 outside), soft-limit settings off their defaults: the rows fail, the
    least violation starts from the joints in play, later steps run it first, then fall
    through to the hard path; keys, bounds, counters, iterations and plans as the
    docstring and cold solves say (with the fixed model a stage's backend keeps its first
    Hessian, so the moving one also pins what enters the stages' matrices)."""
    chk = _run_checked(model, dyn, "paper", steps, slack_penalty=1e3, slack_quadratic=10.0, violation_tol=1e-3,
                       linearisation=mode)  # fmt: skip
    kinds = chk.kinds
    assert kinds[0] == "least violation" and "lv, rows" in kinds and kinds[-1] == "rows", kinds
    assert kinds.count("least violation") > 10


def test_limits_steps_follow_the_documented_row_sets(model: Any, dyn: MujocoDynamics) -> None:
    """The limits scenario: skipped steps, row sets carried from the last active pairs and
    grown by the rows the plan breaks, as the docstring says, equal to cold solves."""
    chk = _run_checked(model, dyn, "limits", 75)
    assert {"skipped", "rows"} <= set(chk.kinds), chk.kinds
    grown = [c for c in chk.rec.calls if not _is_stage(c[0])]
    assert len({c[0] for c in grown}) >= 3  # several row sets, one of them grown within a step


def _state(**joints: tuple[float, float]) -> tuple[np.ndarray, np.ndarray]:
    """Six-joint (q, qd), zero but for ``j<i>=(q_i, qd_i)`` (0-based joint indices)."""
    q, qd = np.zeros(6), np.zeros(6)
    for name, (qi, qdi) in joints.items():
        q[int(name[1:])], qd[int(name[1:])] = qi, qdi
    return q, qd


QMIN, QMAX = PAPER.q_min, PAPER.q_max
WRIST_SEQUENCE = [
    # joint 4 into its upper limit, joint 6 into its lower one (both feasible)
    (dict(j3=(QMAX[3] - 0.05, 1.0), j5=(QMIN[5] + 0.05, -1.0)), dict(j3=QMAX[3] + 0.5, j5=QMIN[5] - 0.5)),
    # joints 4, 6 at rest inside, joint 5 into its upper limit: the last active pairs stay in play
    (dict(j3=(0.0, 0.0), j5=(0.0, 0.0), j4=(QMAX[4] - 0.05, 1.0)), dict(j4=QMAX[4] + 0.5)),
    # joint 4 outside its upper limit moving out: infeasible
    (dict(j3=(QMAX[3] + 0.2, 2.0)), dict(j3=QMAX[3] + 1.0)),
    # joint 4 back inside, moving up: the least violation first, then the hard path
    (dict(j3=(QMAX[3] - 0.05, 0.5)), dict(j3=QMAX[3] + 0.5)),
    # joint 6 into its lower limit
    (dict(j5=(QMIN[5] + 0.05, -1.0)), dict(j5=QMIN[5] - 0.5)),
    # every joint at rest at its goal: skipped
    (dict(j3=(0.2, 0.0)), dict(j3=0.2)),
]


def _run_wrist_sequence(dyn: MujocoDynamics, sequence: list, **change: Any) -> Checker:
    mpc = _wrist_engine(dyn, disturbance_gain=0.0, **change)
    chk = Checker(mpc)
    for k, (state, goal) in enumerate(sequence):
        q, qd = _state(**state)
        q_d = np.zeros(6)
        for name, v in goal.items():
            q_d[int(name[1:])] = v
        for name, (qi, _) in state.items():
            if name not in goal:
                q_d[int(name[1:])] = qi
        mpc.set_reference(np.tile(q_d, (mpc.Np + 2, 1)))
        if k == 0:
            mpc.reset_state(dyn.gravity(q)[list(WRIST)])
        chk.step(0, q, qd)
    return chk


@pytest.mark.parametrize("scale", [1.0, 1e-4])
def test_wrist_steps_carry_the_active_pairs_and_the_crossing_joints(dyn: MujocoDynamics, scale: float) -> None:
    """Hand-made wrist states: upper and lower pairs active at one step stay in play at the
    next, a crossing leaves only its crossing joints for the next step's least violation,
    which falls through to a hard path started afresh; at the weights scaled by 1e-4 the
    multipliers lie below 1 (only their sign marks a pair active)."""
    chk = _run_wrist_sequence(dyn, WRIST_SEQUENCE, psi=(1000.0 * scale,) * 3, lam=(1e-4 * scale,) * 3)
    assert chk.kinds == ["rows", "rows", "least violation", "lv, rows", "rows", "skipped"], chk.kinds
    lam = chk.rec.calls[0][2].lam[2 * chk.mpc.nU :]
    assert np.all(np.abs(lam[lam != 0]) < 1.0) if scale < 1 else np.all(np.abs(lam[lam != 0]) > 1.0)


# ----------------------------------------------------------------------------- state and failures
_NO_STEP = r"^step_qp\(\) needs a step first: call step\(\)$"


def test_a_new_or_reset_engine_starts_from_its_input_at_rest(dyn: MujocoDynamics) -> None:
    """Built: u_prev = 0, d = the rest estimate b(0, 0) - 0, no velocity, no QP; reset with
    integers: float copies, d = b(0, 0) - u_prev unless given; a reset drops the step's QP."""
    mpc = _wrist_engine(dyn)
    b0 = dyn.mass_and_bias(np.zeros(6), np.zeros(6))[1][list(WRIST)]
    np.testing.assert_array_equal(mpc.u_prev, np.zeros(3))
    np.testing.assert_allclose(mpc.d, b0, rtol=1e-15, atol=0)
    assert mpc.qd_prev is None
    with pytest.raises(RuntimeError, match=_NO_STEP):
        mpc.step_qp()
    mpc.reset_state([1, 2, 3])  # type: ignore[arg-type]
    assert mpc.u_prev.dtype == mpc.d.dtype == np.float64
    np.testing.assert_array_equal(mpc.u_prev, [1.0, 2.0, 3.0])
    np.testing.assert_allclose(mpc.d, b0 - [1.0, 2.0, 3.0], rtol=1e-15, atol=1e-15)
    mpc.reset_state([1, 2, 3], [0, 1, 2, 3, 4, 5], [4, 5, 6])  # type: ignore[arg-type]
    assert mpc.d.dtype == mpc.qd_prev.dtype == np.float64
    np.testing.assert_array_equal(mpc.d, [4.0, 5.0, 6.0])
    np.testing.assert_array_equal(mpc.qd_prev, [0.0, 1.0, 2.0, 3.0, 4.0, 5.0])
    mpc.step(0, np.zeros(6, dtype=int), np.arange(6))
    assert mpc.qd_prev.dtype == np.float64
    np.testing.assert_array_equal(mpc.qd_prev, np.arange(6.0))
    assert mpc.step_qp().H.shape == (mpc.nU, mpc.nU)
    mpc.reset_state(np.zeros(3))
    with pytest.raises(RuntimeError, match=_NO_STEP):
        mpc.step_qp()


def test_an_injected_failure_keeps_the_step_qp_and_counts_no_iteration(dyn: MujocoDynamics) -> None:
    """An injected failure at step 0: step_qp() is the QP the step would have solved (that of
    an engine without the failure), the fallback records 0 iterations and the status."""
    engines = [_wrist_engine(dyn), _wrist_engine(dyn)]
    q, qd = _state(j3=(QMAX[3] - 0.05, 1.0))
    goal = q.copy()
    goal[3] = QMAX[3] + 0.5
    for mpc in engines:
        mpc.set_reference(np.tile(goal, (mpc.Np + 2, 1)))
        mpc.reset_state(dyn.gravity(q)[list(WRIST)])
    engines[1].inject.add(0)
    for mpc in engines:
        mpc.step(0, q, qd)
    ok, failed = engines
    assert failed.stats.qp_iterations == [0] and failed.stats.fallback_reasons == [INJECTED_FAILURE]
    assert failed.last_solution is None and ok.stats.qp_fallbacks == 0
    assert failed.step_qp() is failed.step_qp()
    for a, b in zip(failed.step_qp()[:5], ok.step_qp()[:5], strict=True):
        np.testing.assert_array_equal(a, b)


def test_a_failed_solve_falls_back_with_its_status_and_iterations(dyn: MujocoDynamics, monkeypatch: Any) -> None:
    """Every solve fails (status "iteration limit reached", 7 iterations each): the row set
    and stage 1 ran (14 iterations recorded) and the input is the shifted plan, clipped."""
    mpc = _wrist_engine(dyn, du_max=(5.0,) * 3)
    q, qd = _state(j3=(QMAX[3] - 0.2, 1.0))
    goal = q.copy()
    goal[3] = QMAX[3] + 0.5
    mpc.set_reference(np.tile(goal, (mpc.Np + 2, 1)))
    mpc.reset_state(dyn.gravity(q)[list(WRIST)])
    u0 = mpc.step(0, q, qd)
    plan0 = mpc.plan.copy()
    assert mpc.stats.qp_fallbacks == 0 and mpc.last_solution.stage == "hard" and np.abs(plan0[3:6]).max() > 0.0
    real = DaqpBackend.solve

    def failing(self: DaqpBackend, f: Any, lower: np.ndarray, upper: np.ndarray) -> QpSolution:
        return real(self, f, lower, upper)._replace(ok=False, status="iteration limit reached", iterations=7)

    monkeypatch.setattr(DaqpBackend, "solve", failing)
    u = mpc.step(1, q, qd)
    assert mpc.stats.qp_fallbacks == 1 and mpc.stats.fallback_reasons == ["iteration limit reached"]
    assert mpc.stats.qp_iterations[-1] == 14 and mpc.last_status == "iteration limit reached"
    assert mpc.last_solution is None
    du = np.clip(mpc.tau_max * plan0[3:6], -5.0, 5.0)
    np.testing.assert_allclose(u, np.clip(u0 + du, -mpc.tau_max, mpc.tau_max), rtol=0, atol=1e-12)


def test_the_fixed_model_hands_no_matrices_to_its_backends(dyn: MujocoDynamics, monkeypatch: Any) -> None:
    """With the fixed model H and A never change: the backends get only f and bounds; a model
    evaluated every step replaces them."""
    calls: list[int] = []
    real = DaqpBackend.replace_matrices

    def counting(self: DaqpBackend, H: np.ndarray, A: np.ndarray) -> None:
        calls.append(1)
        real(self, H, A)

    monkeypatch.setattr(DaqpBackend, "replace_matrices", counting)
    counts = {}
    for mode in ("initial", "current"):
        calls.clear()
        chk = _run_wrist_sequence(dyn, WRIST_SEQUENCE[:2] * 2, linearisation=mode)
        assert chk.mpc.diagnostics.backend_solves > chk.mpc.diagnostics.row_sets  # backends were reused
        counts[mode] = len(calls)
    assert counts == {"initial": 0, "current": counts["current"]} and counts["current"] > 0


def test_a_skipped_step_carries_every_rows_multipliers(dyn: MujocoDynamics) -> None:
    """SoftSolution.lam: a hard plan of the plain engine carries the multipliers of every row
    of the hard QP, [z; A z], zero where inactive (the varying engine's skipped steps do)."""
    mpc = _wrist_engine(dyn)
    q = np.r_[0.0, 0.0, 0.0, 0.2, -0.1, 0.3]
    mpc.set_reference(np.tile(q, (mpc.Np + 2, 1)))
    mpc.reset_state(dyn.gravity(q)[list(WRIST)])
    mpc.step(0, q, np.zeros(6))
    assert mpc.stats.qp_skipped == 1
    np.testing.assert_array_equal(mpc.last_solution.lam, np.zeros(2 * mpc.nU + mpc.nY))


# ----------------------------------------------------------------------------- "predicted" and "penalty"
def _rollout(mpc: PlainMpc, q: np.ndarray, qd: np.ndarray, u_prev: np.ndarray) -> np.ndarray:
    """The last plan's states at k+1..k+Np, (Np, 2, n): the step's model stepped one by one
    (exact ZOH of qdd = M^-1 (u - b + d)), u = u(k-1) plus the plan's increments, held."""
    model, n, Ts = mpc.last_model, mpc.n, mpc.Ts
    dU = mpc.tau_max * mpc.plan.reshape(mpc.Nu, n)
    out = np.empty((mpc.Np, 2, n))
    q, qd = q.copy(), qd.copy()
    for i in range(mpc.Np):
        u = u_prev + dU[: min(i, mpc.Nu - 1) + 1].sum(axis=0)
        a = model.Minv[i] @ (u - model.bias[i] + mpc.d)
        q, qd = q + Ts * qd + 0.5 * Ts**2 * a, qd + Ts * a
        out[i] = q, qd
    return out


def test_predicted_mode_plans_along_a_rollout_and_relinearises_along_it(dyn: MujocoDynamics) -> None:
    """With "predicted" (wrist, 4 points) the stored states are a rollout of the plan through the
    step's model; the next step's model is M, b at the measured state, then at those states
    with the other joints on their reference, or on the caller's known states."""
    mpc = _wrist_engine(dyn, linearisation="predicted", linearisation_points=4)
    steps = mpc.linearisation.steps
    np.testing.assert_array_equal(steps, [0, 2, 4, 6])
    q_d = np.r_[0.3, -0.4, 0.2, QMAX[3] + 0.5, 0.4, -0.3]
    qd_d = np.r_[0.5, 0.0, -0.2, 0.0, 0.0, 0.0]
    mpc.set_reference(np.tile(q_d, (mpc.Np + 2, 1)), np.tile(qd_d, (mpc.Np + 2, 1)))
    q, qd = np.r_[0.3, -0.4, 0.2, QMAX[3] - 0.05, 0.1, -0.2], np.r_[0.0, 0.0, 0.0, 1.0, 0.5, 0.0]
    mpc.reset_state(dyn.gravity(q)[list(WRIST)])
    J, ix = list(WRIST), np.ix_(WRIST, WRIST)
    rng = np.random.default_rng(7)
    known_states = rng.uniform(-0.5, 0.5, (mpc.Np, 2, 6))
    for k in range(3):
        planned = mpc.predicted_states
        known = None if k < 2 else KnownTorque(None, np.zeros((mpc.Np, 3)), known_states)
        u_prev = mpc.u_prev
        mpc.step(k, q, qd, known)
        model = mpc.last_model
        for s, p in enumerate(steps):
            if k == 0 or p == 0:
                x = np.stack([q, qd])
            else:
                x = np.stack([q_d, qd_d]) if known is None else known_states[p].copy()
                x[:, J] = planned[p]
            M, b = dyn.mass_and_bias(x[0], x[1])
            np.testing.assert_allclose(model.M_s[s], M[ix], rtol=1e-12, atol=1e-12)
            np.testing.assert_allclose(model.bias_s[s], b[J], rtol=1e-12, atol=1e-12)
        pred = mpc.predicted_states
        assert pred.shape == (mpc.Np, 2, 3)
        np.testing.assert_allclose(pred, _rollout(mpc, q[J], qd[J], u_prev), rtol=1e-9, atol=1e-12)
        assert np.abs(pred[:, 1] - qd[J]).max() > 0.1  # the plan moves the joints
        q, qd = q.copy(), qd.copy()
        q[J], qd[J] = pred[0, 0], pred[0, 1]


def _penalty_ratio(qp: CondensedQp, penalty: float, quadratic: float) -> np.ndarray:
    """Sum over a joint's output rows of |multiplier| / penalty where its slack is zero, from
    a cold solve of the penalty QP, (n,)."""
    problem = penalty_qp(qp, penalty, quadratic)
    cold = DaqpBackend(problem.H, problem.A, problem.f, problem.lower, problem.upper)
    sol = cold.solve(problem.f, problem.lower, problem.upper)
    assert sol.ok
    n, Np, nU, nY = qp.n, qp.Np, qp.n * qp.Nu, qp.n * qp.Np
    lam = sol.lam[nU + n + nU :]
    mult = np.abs(lam[:nY]).reshape(Np, n).sum(axis=0) + np.abs(lam[nY:]).reshape(Np, n).sum(axis=0)
    return np.where(sol.x[nU:] <= PRIMAL_TOL, mult / penalty, 0.0)


def test_penalty_steps_count_every_solve_and_the_multiplier_ratio(dyn: MujocoDynamics) -> None:
    """With "penalty": one solve per step on one kept backend (counted in the statistics and the
    diagnostics), the plan a cold solve's, and the multiplier ratio the running maximum of
    a cold solve's, lower-bound multipliers included."""
    mpc = _wrist_engine(dyn, soft_limits="penalty", disturbance_gain=0.0)
    rec, p = _recorded(mpc), mpc.params
    ratio = np.zeros(3)
    for k, (state, goal) in enumerate(WRIST_SEQUENCE[:3]):
        q, qd = _state(**state)
        q_d = q.copy()
        for name, v in goal.items():
            q_d[int(name[1:])] = v
        mpc.set_reference(np.tile(q_d, (mpc.Np + 2, 1)))
        if k == 0:
            mpc.reset_state(dyn.gravity(q)[list(WRIST)])
        mpc.step(0, q, qd)
        qp, sol = mpc.step_qp(), mpc.last_solution
        ref = solve_penalty(qp, p.slack_penalty, p.slack_quadratic)
        np.testing.assert_allclose(sol.z, ref.z, atol=1e-7, rtol=0)
        ratio = np.maximum(ratio, _penalty_ratio(qp, p.slack_penalty, p.slack_quadratic))
        np.testing.assert_allclose(mpc.diagnostics.max_multiplier_ratio, ratio, rtol=1e-6, atol=1e-12)
        assert mpc.stats.qp_solves == mpc.diagnostics.backend_solves == len(rec.calls) == k + 1
        assert mpc.diagnostics.row_sets == 1 and mpc.stats.qp_skipped == 0
    assert ratio[2] > 0.0 and ratio.max() < 1.0  # joint 6 pressed its lower limit


def test_multiplier_ratio_counts_both_sides_where_the_slack_is_within_primal_tol(dyn: MujocoDynamics) -> None:
    """_record_multipliers on a made-up solution: |upper| + |lower| multipliers over the
    penalty for a slack <= PRIMAL_TOL (exactly PRIMAL_TOL included), 0 above; a running max."""
    mpc = _wrist_engine(dyn, soft_limits="penalty", slack_penalty=100.0)
    n, nU, nY = mpc.n, mpc.nU, mpc.nY
    lam = np.zeros(nU + n + nU + 2 * nY)
    up, lo = lam[nU + n + nU :][:nY].reshape(mpc.Np, n), lam[nU + n + nU :][nY:].reshape(mpc.Np, n)
    up[0] = [10.0, 0.0, 30.0]
    up[3] = [5.0, 0.0, 0.0]
    lo[1] = [-20.0, -40.0, -7.0]
    sol = SoftSolution(np.zeros(nU), np.array([0.0, PRIMAL_TOL, 2 * PRIMAL_TOL]), True, "optimal", 1, "penalty", lam)
    mpc.diagnostics.max_multiplier_ratio[:] = [0.1, 0.9, 0.2]
    mpc._record_multipliers(None, sol)  # type: ignore[arg-type]
    np.testing.assert_allclose(mpc.diagnostics.max_multiplier_ratio, [0.35, 0.9, 0.2], rtol=1e-15)
    mpc.diagnostics.max_multiplier_ratio[:] = 0.0
    mpc._record_multipliers(None, sol)  # type: ignore[arg-type]
    np.testing.assert_allclose(mpc.diagnostics.max_multiplier_ratio, [0.35, 0.4, 0.0], rtol=1e-15)


# ----------------------------------------------------------------------------- thresholds, on a made-up QP
_N, _NP, _NU = 3, 8, 3  # the wrist engine's sizes
_T = np.random.default_rng(0).standard_normal((_N * _NP, _N * _NU))  # made-up output rows
_ROW = 4  # output row (p = 1, joint 5)


def _made_up_qp(z_bound: float = 1.0, rows: dict[int, tuple[float, float]] | None = None) -> CondensedQp:
    """H = I, f = 0 (the plan is z = 0 unless a row forbids it), inputs A = I within +-1,
    |z| <= z_bound, outputs _T z within +-10 but for ``rows`` {row: (lower, upper)}."""
    nU, nY = _N * _NU, _N * _NP
    lower = np.r_[np.full(nU, -z_bound), np.full(nU, -1.0), np.full(nY, -10.0)]
    upper = np.r_[np.full(nU, z_bound), np.full(nU, 1.0), np.full(nY, 10.0)]
    for r, (lo, hi) in (rows or {}).items():
        lower[2 * nU + r], upper[2 * nU + r] = lo, hi
    return CondensedQp(H=np.eye(nU), f=np.zeros(nU), A=np.vstack([np.eye(nU), _T]), lower=lower, upper=upper,
                       n=_N, Np=_NP, Nu=_NU)  # fmt: skip


@pytest.mark.parametrize("side", ["upper", "lower"])
def test_a_row_on_its_bound_at_the_unconstrained_optimum_is_not_in_play(dyn: MujocoDynamics, side: str) -> None:
    """A row exactly on its bound at z0 is met: the first row set leaves its joint out."""
    mpc = _wrist_engine(dyn)
    rec = _recorded(mpc)
    z0 = (1.0 if side == "upper" else -1.0) * 0.01 * np.sign(_T[_ROW])
    at = np.concatenate([z0, _made_up_qp().A @ z0])[2 * _N * _NU + _ROW]  # the row's value as the engine computes it
    qp = _made_up_qp(rows={_ROW: (-10.0, at) if side == "upper" else (at, 10.0)})
    assert qp.violation(z0).max() == 0.0
    sol = mpc._solve_rows(qp, z0)
    assert [c[0][1:] for c in rec.calls] == [(False,) * 6]
    assert sol.ok and sol.stage == "hard" and not sol.z.any()


@pytest.mark.parametrize("side", ["upper", "lower"])
def test_a_dropped_row_broken_by_primal_tol_is_met(dyn: MujocoDynamics, side: str) -> None:
    """A dropped row the plan breaks by exactly PRIMAL_TOL counts as met: one solve, z = 0."""
    mpc = _wrist_engine(dyn)
    rec = _recorded(mpc)
    qp = _made_up_qp(rows={_ROW: (-10.0, -PRIMAL_TOL) if side == "upper" else (PRIMAL_TOL, 10.0)})
    z0 = (-1.0 if side == "upper" else 1.0) * 0.01 * np.sign(_T[_ROW])  # meets every row
    assert qp.violation(z0).max() == 0.0
    sol = mpc._solve_rows(qp, z0)
    assert len(rec.calls) == 1 and sol.ok and sol.stage == "hard"
    np.testing.assert_array_equal(sol.z, np.zeros(_N * _NU))
    assert qp.output_violation(sol.z)[1] == PRIMAL_TOL


def test_a_least_violation_of_slack_tol_does_not_prove_infeasibility(dyn: MujocoDynamics) -> None:
    """After a crossing, a stage 1 whose largest least violation is exactly SLACK_TOL sends the
    step to the hard path (a violation above SLACK_TOL is the proof)."""
    mpc = _wrist_engine(dyn)
    rec = _recorded(mpc)
    mpc._lv_sides[0, 1] = True  # joint 1 crossed its upper limit last step
    qp = _made_up_qp(z_bound=0.0, rows={_ROW: (-10.0, -SLACK_TOL)})  # z = 0 only, the row broken by SLACK_TOL
    sol = mpc._solve_step(qp)
    keys = [c[0] for c in rec.calls]
    assert len(keys) > 1 and keys[0] == ("1", 1) and not _is_stage(keys[1]), keys  # stage 2 skipped: no crossing
    assert sol.stage == "least violation" and sol.least[1] == SLACK_TOL


@pytest.mark.parametrize("mode", ["initial", "current"])
def test_reset_state_and_a_hard_plan_forget_the_stage_hints(dyn: MujocoDynamics, mode: str) -> None:
    """The least-violation stages' starting sides (StageSolvers.hints) belong to one episode of
    crossings: reset_state forgets them (a run starts afresh), and so does a plan that keeps
    every limit. Both engines of the paper's set-up (FastMpc, VaryingMpc)."""
    from irp6_mj.control.mpc import build_mpc

    p = MpcParams(Np=8, Nu=3, psi=(1000.0,) * 3, lam=(1e-4,) * 3, T_ref=0.0, linearisation=mode).validated(WRIST)
    mpc = build_mpc(dyn, 0.01, p, WRIST)
    mpc._stages.hints["1"] = np.ones((2, 3), dtype=bool)
    mpc.reset_state(np.zeros(3))
    assert mpc._stages.hints == {}
    mpc._stages.hints["1"] = np.ones((2, 3), dtype=bool)
    mpc.set_reference(np.zeros((5, 6)))
    mpc.step(0, np.zeros(6), np.zeros(6))  # at rest inside every limit: a hard plan
    assert mpc.last_solution is not None and mpc.last_solution.stage == "hard"
    assert mpc._stages.hints == {}


@pytest.mark.parametrize("side", ["upper", "lower"])
def test_an_unconstrained_optimum_on_a_bound_is_the_plan_without_a_solve(dyn: MujocoDynamics, side: str) -> None:
    """f = 0: z0 = 0, and a row whose bound is exactly its value there (0) is met, so the step
    takes z0 with no solver call, counted as skipped."""
    mpc = _wrist_engine(dyn)
    rec = _recorded(mpc)
    qp = _made_up_qp(rows={_ROW: (-10.0, 0.0) if side == "upper" else (0.0, 10.0)})
    skipped, solves = mpc.stats.qp_skipped, mpc.stats.qp_solves
    sol = mpc._solve_step(qp)
    assert rec.calls == [] and sol.ok and sol.stage == "hard" and not sol.z.any()
    assert mpc.stats.qp_skipped == skipped + 1 and mpc.stats.qp_solves == solves


@pytest.mark.parametrize(("side", "bound", "flagged"), [("upper", 0.0, False), ("upper", -0.5, True),
                                                         ("lower", 0.0, False), ("lower", 0.5, True)])  # fmt: skip
def test_the_stages_run_first_start_from_the_sides_z0_breaks(dyn: MujocoDynamics, side: str, bound: float,
                                                             flagged: bool) -> None:  # fmt: skip
    """After a crossing (the first wrist joint's upper side), the least violation starts from
    that side and those z0 breaks by any amount (0.5 rad here), not those it meets exactly
    (z0 = 0 on the bound of the second wrist joint's row _ROW)."""
    mpc = _wrist_engine(dyn)
    rec = _recorded(mpc)
    mpc._lv_sides[0, 0] = True
    j = _ROW % _N
    broken = _ROW - 1  # the first wrist joint's row at the same step, broken by 0.5: no skip
    assert broken % _N == 0
    qp = _made_up_qp(rows={broken: (-10.0, -0.5), _ROW: (-10.0, bound) if side == "upper" else (bound, 10.0)})
    mpc._solve_step(qp)
    start = np.zeros((2, _N), dtype=bool)
    start[0, 0] = True
    start[0 if side == "upper" else 1, j] = flagged
    assert j != 0 and rec.calls[0][0] == ("1", *np.flatnonzero(start.ravel()).tolist())
