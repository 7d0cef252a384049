"""The time-varying engine (control/mpc/varying.py): every step against a cold solve of
the step's QP, that QP against eq. 8-12 written out, its working-set shortcut, its paths
and records."""

from __future__ import annotations

import numpy as np
import pytest
from mpc_reference import (
    SLACK_COST,
    ConcaveTerm,
    check_steps_at_slack_cost,
    free_response_by_hand,
    moving_out,
    record_steps,
    step_qp_by_hand,
    working_set_kkt,
)
from qp_cases import input_rows

from irp6_mj.control import make_controller
from irp6_mj.control.mpc import (
    HARD_INFEASIBLE,
    INJECTED_FAILURE,
    KnownTorque,
    MpcController,
    VaryingModelMpc,
    build_mpc,
    kernels,
    solve_exact,
)
from irp6_mj.control.mpc.model import SegmentedHorizon
from irp6_mj.control.mpc.soft_limits import PRIMAL_TOL, StageSolvers, solve_relaxed
from irp6_mj.control.mpc.varying import DUAL_TOL
from irp6_mj.control.overrides import with_overrides
from irp6_mj.control.params import MpcParams
from irp6_mj.control.reference import TrajectoryPoint
from irp6_mj.control.sets import parameter_set
from irp6_mj.model.dynamics import MujocoDynamics
from irp6_mj.model.params import PAPER
from irp6_mj.simulation.closed_loop import ClosedLoop
from irp6_mj.simulation.scenarios import get_scenario


@pytest.fixture(scope="module")
def dyn(model):
    return MujocoDynamics(model)


@pytest.mark.parametrize(
    ("controller", "scenario", "mode"),
    [("mpc", "paper", "predicted"), ("mpc", "limits", "current"), ("hybrid", "paper", "current"),
     ("hybrid", "limits", "predicted")],
)  # fmt: skip
def test_varying_engine_equals_the_plain_qp_at_every_step(model, dyn, controller, scenario, mode):
    """Every step of the varying-model engine (last active set, unconstrained, row-set and
    least-violation steps alike) is a cold solve of the plain QP of that step."""
    section = "mpc" if controller == "mpc" else "hybrid.mpc"
    ps = with_overrides(parameter_set("paper"), {f"{section}.linearisation": mode})
    ctrl = make_controller(controller, dyn, ps)
    assert isinstance(ctrl.mpc, VaryingModelMpc)
    seen = record_steps(ctrl.mpc)
    sc = get_scenario(scenario)
    loop = ClosedLoop(model, ctrl, sc.trajectory(), sc.duration)
    kinds = set()
    while not loop.done:
        solves = ctrl.mpc.diagnostics.backend_solves
        loop.step()
        qp, sol = ctrl.mpc.step_qp(), ctrl.mpc.last_solution
        by_hand = step_qp_by_hand(ctrl.mpc, seen[-1])  # the step's QP written out from eq. 8-12
        for a, b in zip(qp[:5], by_hand, strict=True):
            np.testing.assert_allclose(a, b, rtol=1e-10, atol=1e-10 * np.abs(b).max())
        ref = solve_exact(qp, relax=ctrl.mpc.last_relaxation)
        assert ref.ok and ref.stage == sol.stage
        backend = ctrl.mpc.diagnostics.backend_solves > solves
        kinds.add(sol.stage if backend else ("active set" if sol.iterations else "skipped"))
        if sol.stage == "relaxed":
            np.testing.assert_allclose(sol.z, ref.z, atol=1e-7, rtol=0, err_msg=f"step {loop.k - 1}")
        elif sol.stage == "hard":
            np.testing.assert_allclose(sol.z, ref.z, atol=1e-7, rtol=0, err_msg=f"step {loop.k - 1}")
            res = sol.residuals(qp)  # its own multipliers
            scale = np.abs(qp.H).max()
            assert res["primal"] < 1e-8 and res["stationarity"] < 1e-7 * scale, res
            assert res["dual"] == 0.0 and res["complementarity"] < 1e-7 * scale, res
        else:
            np.testing.assert_allclose(sol.slack, ref.slack, atol=1e-6)
            assert abs(qp.cost(sol.z) - qp.cost(ref.z)) <= 1e-6 * (1 + abs(qp.cost(ref.z)))
    assert {"active set", "hard"} <= kinds, kinds  # the shortcut ran, and so did the solver
    assert ("relaxed" if scenario == "paper" else "skipped") in kinds, kinds


def test_a_hard_qp_out_of_reach_goes_to_the_relaxed_limits_without_its_solve(model, dyn):
    """The paper's start (joint 4 at -pi, 1.57 rad below its range, which no increment
    brings back within a step): each of the first steps is a relaxed plan from one backend
    solve, the relaxed QP's (the hard QP's infeasibility is certain, kernels.out_of_reach),
    and it is the cold solve of the step's relaxed QP. The iterations it reports (its plan's
    and the run's record) are that solve's alone: those of the same relaxed QPs solved in
    turn on stages of our own, warm-started from step to step as the engine's are."""
    ps = with_overrides(parameter_set("paper"), {"mpc.linearisation": "current"})
    ctrl = make_controller("mpc", dyn, ps)
    sc = get_scenario("paper")
    loop = ClosedLoop(model, ctrl, sc.trajectory(), sc.duration)
    ours = StageSolvers(ctrl.mpc.solver)  # H and A change every step, as the varying engine's stages know
    nU = ctrl.mpc.nU
    for _ in range(5):
        solves = ctrl.mpc.diagnostics.backend_solves
        loop.step()
        sol, qp = ctrl.mpc.last_solution, ctrl.mpc.step_qp()
        assert sol.stage == "relaxed" and ctrl.mpc.diagnostics.backend_solves == solves + 1
        assert kernels.out_of_reach(qp.A[nU:], qp.lower, qp.upper, nU, PRIMAL_TOL)  # certified: no hard solve
        ref = solve_exact(qp, relax=ctrl.mpc.last_relaxation)
        assert ref.stage == "relaxed"
        np.testing.assert_allclose(sol.z, ref.z, atol=1e-7, rtol=0)
        warm = solve_relaxed(qp, ctrl.mpc.last_relaxation, stages=ours)
        assert warm.stage == "relaxed" and warm.iterations >= 1
        assert sol.iterations == warm.iterations == ctrl.mpc.stats.qp_iterations[-1]


def test_varying_engine_rejects_a_stale_active_set(dyn):
    """The optimum's working set gives the optimum in one step; a working set with a wrong
    side, a row missing or a row too many is refused (the step then goes to the solver)."""
    p = MpcParams(Np=8, Nu=3, psi=(1000.0, 1000.0), lam=(1e-4, 1e-4), T_ref=0.0, linearisation="current")
    ctrl = MpcController(dyn, 0.01, p, joints=(3, 4))
    assert isinstance(ctrl.mpc, VaryingModelMpc)
    q0, qd0 = np.zeros(6), np.zeros(6)
    q0[3], qd0[3] = PAPER.q_max[3] - 0.05, 1.0
    goal = q0.copy()
    goal[3], goal[4] = PAPER.q_max[3] + 0.5, 1.0
    T = 5 + ctrl.horizon + 1
    ctrl.reset(TrajectoryPoint(np.tile(goal, (T, 1)), np.zeros((T, 6)), np.zeros((T, 6))), q0, np.zeros(6))
    ctrl.compute(0, q0, qd0)  # a solver step (no working set yet)
    mpc = ctrl.mpc
    qp, sol = mpc.step_qp(), mpc.last_solution
    rows = np.flatnonzero(sol.lam)
    sides = np.sign(sol.lam[rows])
    assert rows.size >= 3
    nU = mpc.nU

    def try_set(rows, sides):  # the kernel's working-set step on the step's QP
        z, lam = np.empty(nU), np.empty(nU)
        ok = kernels.try_working_set(np.linalg.cholesky(qp.H), np.linalg.solve(qp.H, -qp.f), input_rows(qp.A[:nU]), qp.A[nU:],
                                     qp.lower, qp.upper, np.asarray(rows, np.int64), np.asarray(sides, float), 1e-9,
                                     1e-10, z, lam)  # fmt: skip
        return (z, lam[: len(rows)]) if ok else None

    good = try_set(rows, sides)
    assert good is not None
    np.testing.assert_allclose(good[0], sol.z, atol=1e-9)
    np.testing.assert_allclose(good[1], sol.lam[rows], atol=1e-6 * np.abs(sol.lam).max())
    assert try_set(rows, -sides) is None  # wrong sides
    assert try_set(rows[1:], sides[1:]) is None  # a row missing: it is then violated
    inactive = np.setdiff1d(np.flatnonzero(np.abs(qp.violation(sol.z)) == 0.0), rows)
    extra = inactive[inactive >= 2 * mpc.nU][:1]  # an output row with room to spare
    both = np.sort(np.concatenate([rows, extra]))
    both_sides = np.where(np.isin(both, rows), 0.0, 1.0)
    both_sides[np.isin(both, rows)] = sides
    assert try_set(both, both_sides) is None  # a row too many: a multiplier of the wrong sign


J = [3, 4]  # wrist joints 4-5
TS = 0.01


def _engine(dyn: MujocoDynamics, mode: str = "current", known_torque: bool = False) -> VaryingModelMpc:
    """A freshly built engine on joints 4-5 (Np = 8, Nu = 3), no reset_state called, that
    tracks q_d as given (the goals here lie beyond the range, to press on the limit rows)."""
    p = MpcParams(Np=8, Nu=3, psi=(1000.0, 1000.0), lam=(1e-4, 1e-4), T_ref=0.0, linearisation=mode,
                  reference="desired")  # fmt: skip
    mpc = build_mpc(dyn, TS, p.validated(tuple(J), "mpc"), J, known_torque=known_torque)
    assert isinstance(mpc, VaryingModelMpc)
    return mpc


def _approach() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Joint 4 0.05 rad below its upper limit, moving up at 1 rad/s, the goal beyond it: (q0, qd0, goal)."""
    q0, qd0 = np.zeros(6), np.zeros(6)
    q0[3], qd0[3] = PAPER.q_max[3] - 0.05, 1.0
    goal = q0.copy()
    goal[3], goal[4] = PAPER.q_max[3] + 0.5, 1.0
    return q0, qd0, goal


def _approaching(dyn: MujocoDynamics) -> tuple[VaryingModelMpc, np.ndarray, np.ndarray, np.ndarray]:
    """An engine (current model) tracking :func:`_approach`'s goal, reset at rest under
    gravity: (mpc, q0, qd0, tau), tau the whole arm's gravity torque at q0 [N m]."""
    mpc = _engine(dyn)
    q, qd, goal = _approach()
    mpc.set_reference(np.tile(goal, (40, 1)))
    tau = dyn.gravity(q)
    mpc.reset_state(tau[J])
    return mpc, q, qd, tau


def _plant(dyn: MujocoDynamics, q: np.ndarray, qd: np.ndarray, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One period of the arm under tau held (the exact hold of the acceleration at k)."""
    M, b = dyn.mass_and_bias(q, qd)
    qdd = np.linalg.solve(M, tau - b)
    return q + TS * qd + 0.5 * TS**2 * qdd, qd + TS * qdd


# ----------------------------------------------------------------------------- the engine's paths
def test_a_freshly_built_engine_steps_from_zero_input(dyn: MujocoDynamics) -> None:
    """A freshly built engine (no reset_state) plans from u(k-1) = 0: the cold solve of its step's QP."""
    mpc = _engine(dyn)
    q0, qd0, goal = _approach()
    mpc.set_reference(np.tile(goal, (20, 1)))
    u = mpc.step(0, q0, qd0)
    qp, sol = mpc.step_qp(), mpc.last_solution
    ref = solve_exact(qp, relax=mpc.last_relaxation)
    assert ref.ok and ref.stage == "hard" == sol.stage
    np.testing.assert_allclose(sol.z, ref.z, atol=1e-8, rtol=0)
    np.testing.assert_allclose(u, np.clip(mpc.tau_max * ref.z[:2], -mpc.tau_max, mpc.tau_max), atol=1e-6, rtol=0)


def test_working_set_steps_are_the_optimum_and_counted_as_solves(dyn: MujocoDynamics) -> None:
    """A step takes the last active set exactly when its KKT check passes; then optimal, 1 iteration, 1 solve."""
    mpc, q, qd, tau = _approaching(dyn)
    prev = None  # (rows, sides) of the last hard plan's nonzero multipliers
    taken, runs, steps = [], 0, 20
    for k in range(steps):
        backend, solves = mpc.diagnostics.backend_solves, mpc.stats.qp_solves
        tau[J] = mpc.step(k, q, qd)
        qp, sol = mpc.step_qp(), mpc.last_solution
        expected = False
        if prev is not None and prev[0].size:
            z, mu = working_set_kkt(qp, *prev)
            viol = qp.violation(z).max()
            assert not PRIMAL_TOL / 3 < viol < 3 * PRIMAL_TOL, f"step {k}: too close to call"
            expected = viol <= PRIMAL_TOL and bool(np.all(mu * prev[1] >= -DUAL_TOL))
        took = mpc.diagnostics.backend_solves == backend
        assert took == expected, f"step {k}"
        assert mpc.stats.qp_solves == solves + 1  # no step here is skipped
        if took:
            taken.append(k)
            runs += bool(taken[:-1] and taken[-2] == k - 1)
            assert sol.ok is True and mpc.last_status == "optimal" and sol.iterations == 1
            assert mpc.stats.qp_iterations[-1] == 1
            lam = np.zeros(qp.H.shape[0] + qp.A.shape[0])
            lam[prev[0]] = mu
            np.testing.assert_allclose(sol.lam, lam, atol=1e-6 * np.abs(mu).max(), rtol=0)
        ref = solve_exact(qp, relax=mpc.last_relaxation)
        assert ref.stage == sol.stage == "hard"
        np.testing.assert_allclose(sol.z, ref.z, atol=1e-6, rtol=0, err_msg=f"step {k}")  # near-degenerate steps
        res = sol.residuals(qp)  # its own multipliers
        scale = np.abs(qp.H).max()
        assert res["primal"] < 1e-8 and res["stationarity"] < 1e-7 * scale, (k, res)
        assert res["dual"] == 0.0 and res["complementarity"] < 1e-7 * scale, (k, res)
        rows = np.flatnonzero(sol.lam)
        prev = (rows, np.sign(sol.lam[rows]))
        q, qd = _plant(dyn, q, qd, tau)
    assert len(taken) >= 3 and runs >= 2, taken  # taken, and taken again right after
    assert mpc.stats.qp_solves == steps and mpc.stats.qp_skipped == 0


def test_skipped_steps_are_counted_optimal_and_leave_no_row_in_play(dyn: MujocoDynamics) -> None:
    """Steps whose unconstrained optimum meets every row are skipped: counted, optimal, no row left in play."""
    mpc = _engine(dyn)
    rest = np.zeros(6)
    mpc.set_reference(np.tile(rest, (20, 1)))
    mpc.reset_state(dyn.gravity(rest)[J])
    for k in range(3):
        mpc.step(k, rest, np.zeros(6))
        qp, sol = mpc.step_qp(), mpc.last_solution
        z0 = np.linalg.solve(qp.H, -qp.f)
        assert qp.violation(z0).max() <= 0.0
        np.testing.assert_allclose(sol.z, z0, atol=1e-12, rtol=0)
        assert sol.ok is True and mpc.last_status == "optimal" and sol.iterations == 0
        np.testing.assert_array_equal(sol.lam, np.zeros(2 * mpc.nU + mpc.nY))
    assert (mpc.stats.qp_skipped, mpc.stats.qp_solves) == (3, 0)


def test_the_state_it_keeps_is_floats_whatever_it_is_given(dyn: MujocoDynamics) -> None:
    """reset_state and step keep u(k-1), d and qd(k-1) as float arrays, their values those given."""
    mpc = _engine(dyn)
    mpc.set_reference(np.zeros((10, 6)))
    mpc.reset_state(np.array([3, -2]), qd_prev=np.arange(6), d=np.array([1, 4]))
    for got, want in ((mpc.u_prev, [3.0, -2.0]), (mpc.qd_prev, np.arange(6.0)), (mpc.d, [1.0, 4.0])):
        assert got.dtype == np.float64
        np.testing.assert_array_equal(got, want)
    mpc.step(0, np.zeros(6), np.array([0, 0, 0, 1, 0, 0]))
    assert mpc.qd_prev.dtype == np.float64 and mpc.u_prev.dtype == np.float64
    np.testing.assert_array_equal(mpc.qd_prev, [0.0, 0.0, 0.0, 1.0, 0.0, 0.0])


def test_step_qp_needs_a_step_since_the_last_reset(dyn: MujocoDynamics) -> None:
    """step_qp() before any step, and again after reset_state, is refused by name; after a step it is that step's QP."""
    mpc = _engine(dyn)
    mpc.set_reference(np.zeros((10, 6)))
    with pytest.raises(RuntimeError, match=r"^step_qp\(\) needs a step first: call step\(\)$"):
        mpc.step_qp()
    mpc.step(0, np.zeros(6), np.zeros(6))
    assert mpc.step_qp().H.shape == (mpc.nU, mpc.nU)
    mpc.reset_state(np.zeros(2))
    with pytest.raises(RuntimeError, match=r"^step_qp\(\) needs a step first: call step\(\)$"):
        mpc.step_qp()


def test_a_hard_plan_reports_no_slack(dyn: MujocoDynamics) -> None:
    """A plan that keeps every limit (skipped, working set or solved) reports a slack of zero for each of its joints."""
    mpc, q, qd, tau = _approaching(dyn)
    kinds = set()
    for k in range(12):
        skipped, backend = mpc.stats.qp_skipped, mpc.diagnostics.backend_solves
        tau[J] = mpc.step(k, q, qd)
        sol = mpc.last_solution
        assert sol.stage == "hard"
        assert isinstance(sol.slack, np.ndarray) and sol.slack.shape == (2,)
        np.testing.assert_array_equal(sol.slack, 0.0)
        kinds.add("skipped" if mpc.stats.qp_skipped > skipped else
                  "working set" if mpc.diagnostics.backend_solves == backend else "solved")  # fmt: skip
        q, qd = _plant(dyn, q, qd, tau)
    rest = np.zeros(6)
    mpc.set_reference(np.tile(rest, (10, 1)))
    mpc.reset_state(dyn.gravity(rest)[J])
    skipped = mpc.stats.qp_skipped
    mpc.step(0, rest, np.zeros(6))
    assert mpc.stats.qp_skipped == skipped + 1  # at rest on its goal: the unconstrained optimum, no QP
    np.testing.assert_array_equal(mpc.last_solution.slack, np.zeros(2))
    assert {"working set", "solved"} <= kinds, kinds


def test_an_injected_failure_records_no_iteration(dyn: MujocoDynamics) -> None:
    """A step failed on purpose counts as a fallback with 0 iterations of the solver."""
    mpc = _engine(dyn)
    mpc.set_reference(np.zeros((10, 6)))
    mpc.inject = {0}
    mpc.step(0, np.zeros(6), np.zeros(6))
    assert mpc.last_status == INJECTED_FAILURE
    assert mpc.stats.qp_iterations == [0] and mpc.stats.qp_fallbacks == 1


def test_known_states_set_the_other_joints_of_the_predicted_model(dyn: MujocoDynamics) -> None:
    """With ``"predicted"`` and a KnownTorque carrying states, the joints the MPC does not drive
    enter each evaluation point at those states (the hybrid's predicted coupling), the driven
    ones at the last plan's prediction, step 0 at the measured state."""
    mpc = _engine(dyn, "predicted", known_torque=True)
    q, qd = np.array([0.1, -0.4, 0.3, 0.2, -0.1, 0.0]), np.zeros(6)
    mpc.set_reference(np.tile(q, (20, 1)))
    mpc.reset_state(dyn.gravity(q)[J])
    rng = np.random.default_rng(7)
    zero = np.zeros((mpc.Np, 2))
    mpc.step(0, q, qd, KnownTorque(previous=None, horizon=zero))
    predicted = mpc.predicted_states  # (Np, 2, n): this step's k + r at row r
    states = np.empty((mpc.Np, 2, 6))
    states[:, 0] = q + rng.uniform(-0.5, 0.5, (mpc.Np, 6))
    states[:, 1] = rng.uniform(-1.0, 1.0, (mpc.Np, 6))
    mpc.step(1, q, qd, KnownTorque(previous=np.zeros(2), horizon=zero, states=states))
    model = mpc.last_model
    steps = model.starts
    assert steps.size > 2 and steps[0] == 0
    for i, s in enumerate(steps):
        x = states[s].copy()
        x[:, J] = predicted[s]
        if s == 0:
            x[0], x[1] = q, qd
        M, b = dyn.mass_and_bias(x[0], x[1])
        np.testing.assert_allclose(model.M_s[i], M[np.ix_(J, J)], rtol=1e-12, atol=1e-12, err_msg=f"point {i}")
        np.testing.assert_allclose(model.bias_s[i], b[J], rtol=1e-12, atol=1e-12, err_msg=f"point {i}")


@pytest.mark.parametrize("mode", ["current", "predicted"])
def test_hard_output_rows_no_plan_keeps_say_why(dyn: MujocoDynamics, mode: str) -> None:
    """Hard output rows (soft_limits = "hard") that no plan keeps fail the step, and its status says
    why: "out of reach" for a joint outside its range whose next rows no increment can meet, the
    solver's verdict for a joint inside that cannot stop in time."""
    p = MpcParams(Np=8, Nu=3, psi=(1000.0, 1000.0), lam=(1e-4, 1e-4), T_ref=0.0, linearisation=mode,
                  soft_limits="hard")  # fmt: skip
    for where, want in (("outside", "out of reach"), ("inside", "infeasible or the solver failed")):
        mpc = build_mpc(dyn, TS, p.validated(tuple(J), "mpc"), J)
        q, qd = np.zeros(6), np.zeros(6)
        q[3], qd[3] = (PAPER.q_max[3] + 0.1, 0.0) if where == "outside" else (PAPER.q_max[3] - 0.01, 6.0)
        mpc.set_reference(np.tile(np.zeros(6), (20, 1)))
        mpc.reset_state(dyn.gravity(q)[J])
        mpc.step(0, q, qd)
        assert mpc.stats.qp_fallbacks == 1 and mpc.last_solution is None
        assert mpc.last_status == f"{HARD_INFEASIBLE} ({want})", (where, mpc.last_status)


def test_a_hessian_without_a_cholesky_factor_is_left_to_the_solver(dyn: MujocoDynamics) -> None:
    """A step whose H has no Cholesky factor (here indefinite, through a term added to the
    problem) is not planned on its stationary point: the solver decides, refuses it, and the
    MPC falls back; the same problem with the term's sign turned is planned as usual."""
    p = MpcParams(Np=8, Nu=3, psi=(1000.0, 1000.0), lam=(1e-4, 1e-4), T_ref=0.0, linearisation="current")
    rest = np.array([0.0, 0.0, 0.0, 0.2, -0.1, 0.0])
    for c, planned in ((1e9, False), (-1e9, True)):
        mpc = build_mpc(dyn, TS, p.validated(tuple(J), "mpc"), J, problem=lambda pr, c=c: pr.with_term(ConcaveTerm(c)))
        mpc.set_reference(np.tile(rest, (10, 1)))
        mpc.reset_state(dyn.gravity(rest)[J])
        mpc.step(0, rest, np.zeros(6))
        H = mpc.step_qp().H
        assert (np.linalg.eigvalsh(H).min() < 0.0) != planned
        z0 = np.linalg.solve(H, -mpc.step_qp().f)
        assert mpc.step_qp().violation(z0).max() == 0.0  # the stationary point meets every row
        assert (mpc.last_solution is not None) == planned and mpc.stats.qp_fallbacks == (not planned), mpc.last_status
        assert mpc.last_status.startswith("setup failed") != planned, mpc.last_status  # the solver refused it
        if planned:
            np.testing.assert_allclose(mpc.last_solution.z, z0, rtol=0, atol=1e-12)


def test_a_working_set_a_few_rows_off_is_repaired_without_the_solver(model) -> None:
    """On ``limits`` with the current linearisation, a step whose last working set fails the
    KKT conditions of its new QP is planned without the backend where a few rows added or
    dropped give the optimum (:func:`~irp6_mj.control.mpc.active_set.repair_working_set`),
    and each such plan is the cold solve's."""
    params = with_overrides(parameter_set("paper"), {"mpc.linearisation": "current"})
    ctrl = make_controller("mpc", MujocoDynamics(model, validate=False), params)
    loop = ClosedLoop(model, ctrl, get_scenario("limits").trajectory(), 1.0)
    loop.step(1)
    repaired, prev = 0, None
    while not loop.done:
        sol = ctrl.mpc.last_solution
        if sol is not None and sol.stage == "hard":
            rows = np.flatnonzero(sol.lam)
            prev = (rows, np.sign(sol.lam[rows]))
        else:
            prev = None
        solves, backend = ctrl.stats.qp_solves, ctrl.diagnostics.backend_solves
        loop.step(1)
        mpc = ctrl.mpc
        if prev is None or ctrl.stats.qp_solves != solves + 1 or ctrl.diagnostics.backend_solves != backend:
            continue  # skipped, or the backend solved it
        qp = mpc.step_qp()
        if prev[0].size:
            z, mu = working_set_kkt(qp, *prev)
            viol = qp.violation(z).max()
            if viol <= 3 * PRIMAL_TOL and np.all(mu * prev[1] >= -DUAL_TOL):
                continue  # the last working set itself (or too close to call)
        repaired += 1
        ref = solve_exact(qp, relax=mpc.last_relaxation)
        assert ref.ok and ref.stage == "hard" == mpc.last_solution.stage
        np.testing.assert_allclose(mpc.last_solution.z, ref.z, atol=1e-6, rtol=0, err_msg=f"step {loop.k - 1}")
    assert repaired >= 5, repaired


# ----------------------------------------------------------------------------- after an injected failure
def _inject_second_step(dyn: MujocoDynamics, mpc: VaryingModelMpc) -> list:
    """A skipped step at rest (the reference held), then an injected failure away from it."""
    rest = np.array([0.0, 0.0, 0.0, 0.2, -0.1, 0.0])
    mpc.set_reference(np.tile(rest, (20, 1)))
    mpc.reset_state(dyn.gravity(rest)[J])
    mpc.inject = {1}
    seen = record_steps(mpc)
    mpc.step(0, rest, np.zeros(6))
    assert mpc.stats.qp_skipped == 1
    q1, qd1 = rest.copy(), np.zeros(6)
    q1[3], q1[4], qd1[3] = 0.3, -0.3, 0.5
    mpc.step(1, q1, qd1)
    assert mpc.last_status == INJECTED_FAILURE
    return seen


def _assert_plain_build(mpc: VaryingModelMpc, seen: list) -> None:
    qp, plain = mpc.step_qp(), step_qp_by_hand(mpc, seen[-1])
    for name, a, b in zip(("H", "f", "A", "lower", "upper"), qp[:5], plain[:5], strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-10, atol=1e-10 * np.abs(b).max(), err_msg=name)


def test_step_qp_after_an_injected_failure_is_the_plain_build(dyn: MujocoDynamics) -> None:
    """A step that did not plan (injected failure) reports its own QP, as the plain engine builds it."""
    mpc = _engine(dyn, "current")
    _assert_plain_build(mpc, _inject_second_step(dyn, mpc))


def test_step_qp_after_an_injected_failure_with_the_fixed_model(dyn: MujocoDynamics) -> None:
    """As above for the fixed model with a known torque (the varying engine then runs it)."""
    mpc = _engine(dyn, "initial", known_torque=True)
    _assert_plain_build(mpc, _inject_second_step(dyn, mpc))


def test_predicted_states_after_injected_failures(dyn: MujocoDynamics) -> None:
    """With the predicted model, an injected step predicts the shifted plan's response through its own model."""
    mpc = _engine(dyn, "predicted")
    q, qd, goal = _approach()
    mpc.set_reference(np.tile(goal, (20, 1)))
    mpc.inject = {0, 2}
    seen = record_steps(mpc)
    for k in range(3):
        tau = dyn.gravity(q)
        tau[J] = mpc.step(k, q, qd)
        if k in mpc.inject:
            model, free = mpc.last_model, free_response_by_hand(mpc, seen[-1])
            hz = SegmentedHorizon(mpc.Np, mpc.Nu, TS, model.starts)
            dU = (mpc.tau_max * mpc.plan.reshape(mpc.Nu, 2)).ravel()
            pred = mpc.predicted_states
            np.testing.assert_allclose(pred[:, 0], free.q + (hz.theta(model.Minv_s) @ dU).reshape(-1, 2),
                                       rtol=0, atol=1e-12)  # fmt: skip
            np.testing.assert_allclose(pred[:, 1], free.qd + (hz.theta(model.Minv_s, True) @ dU).reshape(-1, 2),
                                       rtol=0, atol=1e-10)  # fmt: skip
        q, qd = _plant(dyn, q, qd, tau)
    assert mpc.stats.qp_fallbacks == 2


def test_penalty_steps_are_counted_kept_warm_and_their_multipliers_read_at_either_limit(dyn: MujocoDynamics) -> None:
    """``soft_limits = "penalty"`` on the varying engine: every step is one QP solve on one
    backend kept from step to step (set up once), and a joint held at its LOWER limit
    (zero slack) shows a positive limit-multiplier ratio below 1, as one at its upper limit does."""
    ratios = {}
    for side in ("upper", "lower"):
        p = MpcParams(Np=8, Nu=3, psi=(1000.0, 1000.0), lam=(1e-4, 1e-4), T_ref=0.0, linearisation="current",
                      soft_limits="penalty")  # fmt: skip
        mpc = build_mpc(dyn, TS, p.validated(tuple(J), "mpc"), J)
        assert isinstance(mpc, VaryingModelMpc)
        q, qd = np.zeros(6), np.zeros(6)
        goal = q.copy()
        if side == "upper":
            q[3], qd[3], goal[3] = PAPER.q_max[3] - 0.05, 0.5, PAPER.q_max[3] + 0.5
        else:
            q[3], qd[3], goal[3] = PAPER.q_min[3] + 0.05, -0.5, PAPER.q_min[3] - 0.5
        mpc.set_reference(np.tile(goal, (40, 1)))
        tau = dyn.gravity(q)
        mpc.reset_state(tau[J])
        steps = 12
        for k in range(steps):
            tau[J] = mpc.step(k, q, qd)
            q, qd = _plant(dyn, q, qd, tau)
        assert mpc.stats.qp_solves == steps and mpc.stats.qp_fallbacks == 0
        assert mpc.diagnostics.backend_solves == steps and mpc.diagnostics.row_sets == 1
        ratios[side] = mpc.diagnostics.max_multiplier_ratio[0]
        assert mpc.diagnostics.max_multiplier_ratio[1] == 0.0  # joint 5 stays inside: no multiplier of its own
    assert 0.0 < ratios["upper"] < 1.0 and 0.0 < ratios["lower"] < 1.0, ratios


@pytest.mark.parametrize("mode", ["current", "predicted"])
def test_least_violation_steps_at_a_non_default_slack_cost_are_cold_solves(dyn: MujocoDynamics, mode: str) -> None:
    """The case of :func:`mpc_reference.moving_out` at slack_penalty 3e5, slack_quadratic
    1e8 and violation_tol 1e-3, on the time-varying engine: every step the cold solve of
    its own QP at that slack cost and tolerance, the first a least-violation step, blind to
    none of the three (:func:`mpc_reference.check_steps_at_slack_cost`)."""
    mpc, state = moving_out(dyn, mode, SLACK_COST)
    assert isinstance(mpc, VaryingModelMpc)
    stages = check_steps_at_slack_cost(dyn, mpc, state)
    assert stages[0] == "least violation", stages


@pytest.mark.parametrize("quadratic", [0.0, 1e-5])
def test_every_accepted_slack_quadratic_solves_the_least_violation(dyn: MujocoDynamics, quadratic: float) -> None:
    """slack_quadratic 0 (accepted: >= 0) or near it, on the case of :func:`mpc_reference.moving_out`:
    the least-violation step is solved, no fallback (a slack cost this flat once made the
    dual solver report stage 2 infeasible), and its plan is within 1e-6 of the plan at
    slack_quadratic 1 (a quadratic of 1 per rad^2 on a slack of a few mrad weighs nothing
    against the penalty's 1e5 per rad)."""
    plans = []
    for quad in (quadratic, 1.0):
        mpc, (q, qd, _) = moving_out(dyn, "current", {"penalty": 1e5, "quadratic": quad, "tolerance": 1e-3})
        mpc.step(0, q, qd)
        sol = mpc.last_solution
        assert sol is not None and sol.ok and sol.stage == "least violation", mpc.last_status
        assert mpc.stats.qp_fallbacks == 0
        plans.append(sol.z)
    np.testing.assert_allclose(plans[0], plans[1], atol=1e-6, rtol=0)


def test_an_osqp_plan_naming_more_rows_than_variables_is_no_working_set_to_repair(model):
    """OSQP's multipliers are inexact: a hard plan may carry more nonzero ones than the QP
    has variables, which no working set can (at most nU independent rows). On ``limits``
    with the current linearisation that happened at step 93 and the repair step crashed
    (a buffer of nU rows); now such a plan is no working set, the solver decides, and
    the run ends as any other."""
    from irp6_mj.simulation.runner import run

    params = with_overrides(parameter_set("paper"), {"mpc.linearisation": "current", "mpc.solver": "osqp"})
    result = run("mpc", get_scenario("limits").with_duration(1.0), params)
    assert result.metrics["status"] == "ok" and result.log.t.size == 100
    assert np.all(np.isfinite(result.log.tau_cmd))


@pytest.mark.parametrize("mode", ["initial", "current", "predicted"])
def test_predicted_states_exist_only_after_a_predicted_step(dyn: MujocoDynamics, mode: str) -> None:
    """``predicted_states`` is None before the first step, after ``reset_state`` and for a
    model that is not linearised along the plan; with ``"predicted"`` it is the last
    plan's (Np, 2, n) states, whose rows at the linearisation points the next step's model
    reads."""
    mpc = _engine(dyn, mode, known_torque=mode == "initial")  # the fixed model runs here with a known torque
    q, qd, goal = _approach()
    mpc.set_reference(np.tile(goal, (20, 1)))
    assert mpc.predicted_states is None
    known = KnownTorque(None, np.zeros((mpc.Np, 2))) if mode == "initial" else None
    mpc.step(0, q, qd, known)
    if mode != "predicted":
        assert mpc.predicted_states is None
        return
    first = mpc.predicted_states
    assert first.shape == (mpc.Np, 2, 2) and np.isfinite(first).all()
    assert mpc.predicted_states is not first  # a copy each time, the same numbers
    np.testing.assert_array_equal(mpc.predicted_states, first)
    mpc.reset_state(dyn.gravity(q)[J])
    assert mpc.predicted_states is None


def test_a_known_torque_of_the_wrong_shape_is_refused_before_the_step_changes_anything(dyn: MujocoDynamics) -> None:
    """A known torque whose horizon is not (Np, n) raises ValueError before the step
    touches the engine's state: the estimate, the last input and the prediction stay as
    they were, and the next step gives what it gives without the refused one."""
    runs = []
    for refused in (False, True):
        mpc = _engine(dyn, "predicted", known_torque=True)
        q, qd, goal = _approach()
        mpc.set_reference(np.tile(goal, (20, 1)))
        none = KnownTorque(None, np.zeros((mpc.Np, 2)))
        mpc.step(0, q, qd, none)
        before = (mpc.d, mpc.u_prev, mpc.qd_prev, mpc.predicted_states)
        if refused:
            with pytest.raises(ValueError, match=r"known.horizon must be \(Np, n\)"):
                mpc.step(1, q + 0.01, qd, KnownTorque(None, np.zeros((mpc.Np - 1, 2))))
            for was, now in zip(before, (mpc.d, mpc.u_prev, mpc.qd_prev, mpc.predicted_states), strict=True):
                np.testing.assert_array_equal(now, was)
        runs.append((mpc.step(1, q, qd, none), mpc.predicted_states))
    np.testing.assert_array_equal(runs[1][0], runs[0][0])
    np.testing.assert_array_equal(runs[1][1], runs[0][1])


def test_a_carried_prediction_is_the_old_engines_and_its_own(dyn: MujocoDynamics) -> None:
    """``carry_state_from``: the new engine's ``predicted_states`` are the old engine's last
    plan's, and stay so when the old engine steps on (nothing is shared)."""
    old = _engine(dyn, "predicted")
    q, qd, goal = _approach()
    old.set_reference(np.tile(goal, (20, 1)))
    old.step(0, q, qd)
    new = _engine(dyn, "predicted")
    new.carry_state_from(old)
    carried = old.predicted_states
    np.testing.assert_array_equal(new.predicted_states, carried)
    old.step(1, q + 0.02, qd + 0.5)
    assert not np.array_equal(old.predicted_states, carried)
    np.testing.assert_array_equal(new.predicted_states, carried)
