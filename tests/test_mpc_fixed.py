"""The fixed-model engine (control/mpc/fixed.py): every step of both scenarios, for the
mpc and the hybrid, against a cold solve of the step's QP as the problem defines it; and
the time-varying engine on the same fixed model gives the same run."""

from __future__ import annotations

import numpy as np
import pytest
from mpc_reference import SLACK_COST, ConcaveTerm, check_steps_at_slack_cost, moving_out, working_set_kkt

from irp6_mj.control import make_controller
from irp6_mj.control.mpc import (
    DaqpBackend,
    FixedModelMpc,
    MpcController,
    VaryingModelMpc,
    solve_exact,
)
from irp6_mj.control.sets import parameter_set
from irp6_mj.model.dynamics import MujocoDynamics
from irp6_mj.simulation.closed_loop import ClosedLoop
from irp6_mj.simulation.scenarios import get_scenario


@pytest.fixture(scope="module")
def dyn(model):
    return MujocoDynamics(model)


@pytest.mark.parametrize("controller", ["mpc", "hybrid"])
@pytest.mark.parametrize("scenario", ["paper", "limits"])
def test_fast_engine_equals_the_plain_qp_at_every_step(model, dyn, controller, scenario):
    """Every step of the fast engine (skipped, row-set and least-violation steps alike) is a
    cold solve of the plain QP of that step, and satisfies its KKT conditions; a hard plan's
    multipliers are those of the full QP (with both sides of a joint in play, too)."""
    ps = parameter_set("paper")
    ctrl = make_controller(controller, dyn, ps)
    assert isinstance(ctrl.mpc, FixedModelMpc)
    sc = get_scenario(scenario)
    loop = ClosedLoop(model, ctrl, sc.trajectory(), sc.duration)
    kinds, solved_with_lam = set(), 0
    while not loop.done:
        loop.step()
        qp, sol = ctrl.mpc.step_qp(), ctrl.mpc.last_solution
        ref = solve_exact(qp, relax=ctrl.mpc.last_relaxation)
        assert ref.ok and ref.stage == sol.stage
        kinds.add(sol.stage if sol.iterations else "skipped")
        if sol.stage == "relaxed":  # the relaxed QP: strictly convex, one optimum
            np.testing.assert_allclose(sol.z, ref.z, atol=1e-7, rtol=0, err_msg=f"step {loop.k - 1}")
        elif sol.stage == "hard":
            np.testing.assert_allclose(sol.z, ref.z, atol=1e-7, rtol=0, err_msg=f"step {loop.k - 1}")
            cold = DaqpBackend(qp.H, qp.A, qp.f, qp.lower, qp.upper).solve(qp.f, qp.lower, qp.upper)
            res = cold._replace(x=sol.z).residuals(qp)
            assert res["primal"] < 1e-8 and res["stationarity"] < 1e-6 * np.abs(qp.H).max(), res
            if sol.lam.size:  # a solved step's own multipliers, every row of [z; A z]: a KKT pair
                own = sol.residuals(qp)
                assert own["stationarity"] < 1e-6 * np.abs(qp.H).max() and own["dual"] < 1e-8, (loop.k - 1, own)
                solved_with_lam += 1
        else:  # the least violation: the same violation, the same cost, to the solver's accuracy
            np.testing.assert_allclose(sol.slack, ref.slack, atol=1e-6)
            assert abs(qp.cost(sol.z) - qp.cost(ref.z)) <= 1e-6 * (1 + abs(qp.cost(ref.z)))
    # The paper's start (q4 outside) needs the least-violation stages; on limits most
    # steps skip the solver.
    assert "hard" in kinds and ("relaxed" if scenario == "paper" else "skipped") in kinds, kinds
    assert solved_with_lam > 0


@pytest.mark.parametrize("scenario", ["paper", "limits"])
def test_the_varying_engine_on_the_fixed_model_equals_the_fixed_engine(model, dyn, scenario):
    """Both engines, compiled from the same problem, give the same run on the fixed model."""
    ps = parameter_set("paper")
    fast = MpcController(dyn, ps.Ts, ps.mpc)
    assert isinstance(fast.mpc, FixedModelMpc)
    plain = MpcController(dyn, ps.Ts, ps.mpc)
    plain.mpc = VaryingModelMpc(dyn, ps.Ts, plain.params, range(6))
    sc = get_scenario(scenario)
    a = ClosedLoop(model, fast, sc.trajectory(), sc.duration).run()
    b = ClosedLoop(model, plain, sc.trajectory(), sc.duration).run()
    np.testing.assert_allclose(a.tau_cmd, b.tau_cmd, atol=1e-5)


@pytest.mark.parametrize("controller", ["mpc", "hybrid"])
def test_the_first_relaxed_step_sets_up_no_stage_backend(model, dyn, controller):
    """The paper's start (joint 4 outside Table 1): the first step is a relaxed plan, and
    the relaxed QP's backend (the hard QP's matrices, fixed) was set up with the engine,
    so the step builds its row set only (one set-up where it took two)."""
    ctrl = make_controller(controller, dyn, parameter_set("paper"))
    assert isinstance(ctrl.mpc, FixedModelMpc)
    sc = get_scenario("paper")
    loop = ClosedLoop(model, ctrl, sc.trajectory(), sc.duration)
    before = ctrl.mpc.diagnostics.row_sets
    loop.step()
    assert ctrl.mpc.last_solution.stage == "relaxed"
    assert ctrl.mpc.diagnostics.row_sets - before == 1


def test_steps_that_only_meet_torque_limits_stay_on_the_row_set_without_output_rows(dyn):
    """Far from every position limit, with the torque limits active at every step, the
    fixed-model engine's plan is a cold solve of the step's QP, it carries multipliers
    (nonzero: the torque rows are active), and no row set with output rows is set up after
    the first step: no output side is in play that neither z0 violates nor the last plan
    had active."""
    from irp6_mj.control.mpc import build_mpc
    from irp6_mj.control.params import MpcParams

    J, Ts = [3, 4], 0.01
    p = MpcParams(Np=8, Nu=3, psi=(1000.0, 1000.0), lam=(1e-6, 1e-6), T_ref=0.0, linearisation="initial")
    mpc = build_mpc(dyn, Ts, p.validated(tuple(J), "mpc"), J)
    assert isinstance(mpc, FixedModelMpc)
    q, qd = np.zeros(6), np.zeros(6)
    goal = q.copy()
    goal[3], goal[4] = 1.0, -1.0
    mpc.set_reference(np.tile(goal, (40, 1)))
    tau = dyn.gravity(q)
    mpc.reset_state(tau[J])
    for k in range(6):
        tau[J] = mpc.step(k, q, qd)
        if k == 0:
            row_sets = mpc.diagnostics.row_sets
        sol = mpc.last_solution
        assert sol.stage == "hard" and np.allclose(np.abs(tau[J]), mpc.tau_max)
        assert sol.lam is not None and np.count_nonzero(sol.lam) > 0
        np.testing.assert_allclose(sol.z, solve_exact(mpc.step_qp()).z, atol=1e-8, rtol=0)
        M, b = dyn.mass_and_bias(q, qd)
        qdd = np.linalg.solve(M, tau - b)
        q, qd = q + Ts * qd + 0.5 * Ts**2 * qdd, qd + Ts * qdd
    assert mpc.diagnostics.row_sets == row_sets


def test_near_a_limit_each_step_solves_once_on_the_sides_its_free_response_crosses(dyn):
    """Joint 4 approaching its upper limit with the goal beyond: the fixed-model engine
    puts the output sides that the unconstrained optimum z0 crosses (and those the last
    plan held active) in play from the start, so each step is at most one backend solve (none
    where the last plan's working set already gives the optimum), and its plan is a cold
    solve of the step's QP."""
    from irp6_mj.control.mpc import build_mpc
    from irp6_mj.control.params import MpcParams
    from irp6_mj.model.params import PAPER

    J, Ts = [3, 4], 0.01
    p = MpcParams(Np=8, Nu=3, psi=(1000.0, 1000.0), lam=(1e-4, 1e-4), T_ref=0.0, linearisation="initial")
    mpc = build_mpc(dyn, Ts, p.validated(tuple(J), "mpc"), J)
    assert isinstance(mpc, FixedModelMpc)
    q, qd = np.zeros(6), np.zeros(6)
    q[3], qd[3] = PAPER.q_max[3] - 0.05, 0.5
    goal = q.copy()
    goal[3], goal[4] = PAPER.q_max[3] + 0.5, 0.3
    mpc.set_reference(np.tile(goal, (40, 1)))
    tau = dyn.gravity(q)
    mpc.reset_state(tau[J])
    for k in range(12):
        solves = mpc.diagnostics.backend_solves
        tau[J] = mpc.step(k, q, qd)
        assert mpc.diagnostics.backend_solves <= solves + 1, f"step {k}"
        sol = mpc.last_solution
        assert sol.stage == "hard"
        np.testing.assert_allclose(sol.z, solve_exact(mpc.step_qp()).z, atol=1e-7, rtol=0, err_msg=f"step {k}")
        M, b = dyn.mass_and_bias(q, qd)
        qdd = np.linalg.solve(M, tau - b)
        q, qd = q + Ts * qd + 0.5 * Ts**2 * qdd, qd + Ts * qdd
    assert q[3] > PAPER.q_max[3] - 1e-3  # it reached the limit


def test_a_state_of_the_wrong_length_is_refused_before_the_step_reads_it(dyn):
    """The compiled step reads q and qd by the state vector's layout: a velocity of another
    length than the position (or a position of another length than the model's) is an
    error (IndexError where a controlled joint's index lies beyond the position, else
    ValueError), and the engine's state is left as it was."""
    from irp6_mj.control.mpc import build_mpc
    from irp6_mj.control.params import MpcParams

    J, Ts = [3, 4, 5], 0.01
    p = MpcParams(Np=8, Nu=3, psi=(1000.0,) * 3, lam=(1e-6,) * 3, T_ref=0.0, linearisation="initial")
    mpc = build_mpc(dyn, Ts, p.validated(tuple(J), "mpc"), J)
    mpc.set_reference(np.zeros((40, 6)))
    mpc.reset_state(dyn.gravity(np.zeros(6))[J])
    before = (mpc.u_prev, mpc.d)
    for q, qd in ((np.zeros(6), np.zeros(5)), (np.zeros(5), np.zeros(5)), (np.zeros(7), np.zeros(7))):
        with pytest.raises((ValueError, IndexError)):
            mpc.step(0, q, qd)
        np.testing.assert_array_equal(mpc.u_prev, before[0])
        np.testing.assert_array_equal(mpc.d, before[1])
    u = mpc.step(0, np.zeros(6), np.zeros(6))  # the right lengths still step
    assert u.shape == (3,) and np.all(np.isfinite(u))


def test_least_violation_steps_at_a_non_default_slack_cost_are_cold_solves(dyn):
    """The case of :func:`mpc_reference.moving_out` at slack_penalty 3e5, slack_quadratic
    1e8 and violation_tol 1e-3, on the fixed-model engine: every step the cold solve of its
    own QP at that slack cost and tolerance, the first a least-violation step, blind to
    none of the three (:func:`mpc_reference.check_steps_at_slack_cost`)."""
    mpc, state = moving_out(dyn, "initial", SLACK_COST)
    assert isinstance(mpc, FixedModelMpc)
    stages = check_steps_at_slack_cost(dyn, mpc, state)
    assert stages[0] == "least violation", stages


@pytest.mark.parametrize("scenario", ["paper", "limits"])
def test_each_step_is_counted_once_and_its_plan_is_the_one_it_reports(model, dyn, scenario):
    """The fixed engine's bookkeeping, step by step: each step is either skipped (the
    unconstrained optimum kept every row: 0 iterations, status "optimal", no slack) or
    solved (its iterations logged), never both, and one iteration entry per step; the plan
    it keeps is the solution it reports; backends' solves and set-ups only ever add up, and
    a skipped step hands nothing to a backend; the working set and every solve report
    "optimal" plans with no slack where they keep the limits."""
    ps = parameter_set("paper")
    ctrl = MpcController(dyn, ps.Ts, ps.mpc)
    mpc = ctrl.mpc
    assert isinstance(mpc, FixedModelMpc)
    sc = get_scenario(scenario)
    loop = ClosedLoop(model, ctrl, sc.trajectory(), sc.duration)
    st, dg = ctrl.stats, mpc.diagnostics
    skipped = solved = 0
    while not loop.done:
        before = (st.qp_skipped, st.qp_solves, len(st.qp_iterations), dg.backend_solves, dg.row_sets)
        loop.step()
        d_skip, d_solve = st.qp_skipped - before[0], st.qp_solves - before[1]
        assert (d_skip, d_solve) in ((1, 0), (0, 1)) and len(st.qp_iterations) == before[2] + 1
        assert dg.backend_solves >= before[3] and dg.row_sets >= before[4]
        sol = mpc.last_solution
        assert sol.ok is True and mpc.last_status == sol.status
        np.testing.assert_array_equal(mpc.plan, sol.z)
        if d_skip:
            skipped += 1
            assert st.qp_iterations[-1] == 0 and sol.iterations == 0 and sol.status == "optimal"
            assert sol.stage == "hard" and dg.backend_solves == before[3]
            np.testing.assert_array_equal(sol.slack, np.zeros(6))
        else:
            solved += 1
            assert st.qp_iterations[-1] == sol.iterations >= 1
            if sol.stage == "hard":
                assert sol.status == "optimal"
                np.testing.assert_array_equal(sol.slack, np.zeros(6))
    assert skipped > 0 and solved > 0 and st.qp_skipped == skipped and st.qp_solves == solved
    assert dg.backend_solves > 1


@pytest.mark.parametrize("scenario", ["paper", "limits"])
def test_the_reference_terms_precomputed_in_chunks_give_the_run_of_one_chunk(model, dyn, scenario, monkeypatch):
    """The engine precomputes the reference terms CHUNK steps at a time: with chunks of 7
    steps (a new chunk every 7 steps, and the last ones past the reference's end, where its
    last sample is held) the run is the run of one chunk, to the round-off that the products
    over other chunks leave and the least-violation stages' tolerance carries on."""
    ps = parameter_set("paper")
    sc = get_scenario(scenario).with_duration(1.5)
    logs = []
    for chunk in (FixedModelMpc.CHUNK, 7):
        monkeypatch.setattr(FixedModelMpc, "CHUNK", chunk)
        ctrl = MpcController(dyn, ps.Ts, ps.mpc)
        logs.append(ClosedLoop(model, ctrl, sc.trajectory(), sc.duration).run().tau_cmd)
    np.testing.assert_allclose(logs[1], logs[0], rtol=0, atol=1e-6 * np.abs(logs[0]).max())


def test_a_known_torque_is_refused_by_name(dyn):
    """The fixed-model engine has no known-torque input: a step given one says what to
    build instead."""
    from irp6_mj.control.mpc.model import KnownTorque

    ps = parameter_set("paper")
    mpc = MpcController(dyn, ps.Ts, ps.mpc).mpc
    mpc.set_reference(np.zeros((40, 6)))
    with pytest.raises(
        ValueError, match=r"^the fixed-model engine takes no known torque: build the MPC with known_torque=True$"
    ):
        mpc.step(0, np.zeros(6), np.zeros(6), KnownTorque(horizon=np.zeros((mpc.Np, 6)), previous=None))


J, TS = [3, 4], 0.01  # wrist joints 4-5


def _wrist(dyn, known_torque: bool = False, problem=None, joints=J, **kw):
    """An MPC on ``joints`` (Np = 8, Nu = 3) with the fixed model: the fixed-model engine, or
    with ``known_torque`` the time-varying engine running the same model."""
    from irp6_mj.control.mpc import build_mpc
    from irp6_mj.control.params import MpcParams

    n = len(joints)
    args = dict(Np=8, Nu=3, psi=(1000.0,) * n, lam=(1e-4,) * n, T_ref=0.0, linearisation="initial")
    p = MpcParams(**{**args, **kw})
    return build_mpc(dyn, TS, p.validated(tuple(joints), "mpc"), joints, known_torque=known_torque, problem=problem)


def _plant(dyn, q, qd, tau):
    M, b = dyn.mass_and_bias(q, qd)
    qdd = np.linalg.solve(M, tau - b)
    return q + TS * qd + 0.5 * TS**2 * qdd, qd + TS * qdd


def test_reset_state_takes_the_disturbance_estimate_it_is_given(dyn):
    """reset_state(u, d=d) starts from the estimate d; without d, from rest under u: d = b0 - u,
    with b0 the controlled joints' bias N + G + F at the model's linearisation point."""
    mpc = _wrist(dyn)
    mpc.reset_state(np.array([5.0, -3.0]), d=np.array([1.5, -2.5]))
    np.testing.assert_array_equal(mpc.d, [1.5, -2.5])
    mpc.reset_state(np.array([5.0, -3.0]))
    b0 = dyn.mass_and_bias(np.zeros(6), np.zeros(6))[1][J]
    np.testing.assert_allclose(mpc.d, b0 - [5.0, -3.0], rtol=0, atol=1e-12)


def test_a_reference_longer_than_a_chunk_and_steps_past_its_end(dyn):
    """Steps anywhere on a reference longer than CHUNK, and past its end (its last sample
    held), plan as the time-varying engine does on the same fixed model: the chunk holding
    the step is loaded wherever the run jumps to, and the last sample is the last one (T_ref
    > 0, so that the reference filter reads the window's first sample q_d(k))."""
    T = FixedModelMpc.CHUNK + 76
    t = np.arange(T) * TS
    ref = np.zeros((T, 6))
    ref[:, 3], ref[:, 4] = 0.3 * np.sin(0.7 * t), -0.2
    ref[-1, 4] = -0.1  # the last two samples differ
    fixed, varying = _wrist(dyn, T_ref=0.05), _wrist(dyn, known_torque=True, T_ref=0.05)
    assert isinstance(fixed, FixedModelMpc) and isinstance(varying, VaryingModelMpc)
    for mpc in (fixed, varying):
        mpc.set_reference(ref)
        mpc.reset_state(np.zeros(2))
    q, qd = np.zeros(6), np.zeros(6)
    for k in (0, 1, T - 30, T - 29, 5, T + 40, T - 2, T - 1, T, T + 41, FixedModelMpc.CHUNK, T + 3):
        q[3], q[4], qd[3] = 0.3 * np.sin(0.7 * k * TS), -0.2, 0.1
        u = fixed.step(k, q, qd)
        np.testing.assert_allclose(u, varying.step(k, q, qd), rtol=0, atol=1e-6, err_msg=f"step {k}")


@pytest.mark.parametrize("side", ["upper", "lower"])
def test_a_working_set_that_still_holds_is_planned_without_the_backend(dyn, side):
    """Approaching either limit, a step whose last plan's active rows still meet the KKT
    conditions of its QP is planned from them, without the backend (the working set of
    active_set), and every step's plan is the cold solve's."""
    from irp6_mj.control.mpc.soft_limits import PRIMAL_TOL
    from irp6_mj.control.mpc.stages import DUAL_TOL
    from irp6_mj.model.params import PAPER

    mpc = _wrist(dyn, reference="desired")
    q, qd, goal = np.zeros(6), np.zeros(6), np.zeros(6)
    if side == "upper":
        q[3], qd[3], goal[3] = PAPER.q_max[3] - 0.05, 1.0, PAPER.q_max[3] + 0.5
    else:
        q[3], qd[3], goal[3] = PAPER.q_min[3] + 0.05, -1.0, PAPER.q_min[3] - 0.5
    mpc.set_reference(np.tile(goal, (40, 1)))
    tau = dyn.gravity(q)
    mpc.reset_state(tau[J])
    prev, kept = None, 0
    for k in range(25):
        backend = mpc.diagnostics.backend_solves
        tau[J] = mpc.step(k, q, qd)
        qp, sol = mpc.step_qp(), mpc.last_solution
        assert sol is not None and sol.stage == "hard", mpc.last_status
        np.testing.assert_allclose(sol.z, solve_exact(qp).z, atol=1e-6, rtol=0, err_msg=f"step {k}")
        if prev is not None and prev[0].size:
            z, mu = working_set_kkt(qp, *prev)
            viol = qp.violation(z).max()
            if viol <= PRIMAL_TOL / 3 and np.all(mu * prev[1] >= DUAL_TOL):
                assert mpc.diagnostics.backend_solves == backend, f"step {k}"
                kept += 1
        rows = np.flatnonzero(sol.lam)
        prev = (rows, np.sign(sol.lam[rows]))
        q, qd = _plant(dyn, q, qd, tau)
    assert kept >= 3, kept


def test_a_step_with_every_side_in_play_is_solved_on_every_row(dyn, monkeypatch):
    """One joint, its range a band of 40 mrad, a reference that swings above and below it
    within the horizon (the increments' cost low enough for the plan to follow it): the
    unconstrained optimum breaks both sides, so the first row set holds every output row on
    both of its sides, and its solution is the plan (the cold solve's)."""
    from irp6_mj.control.mpc import OutputBounds

    band = (np.array([-0.02]), np.array([0.02]))
    mpc = _wrist(
        dyn, joints=[3], reference="desired", lam=(1e-8,), problem=lambda pr: pr.with_term(OutputBounds(*band))
    )
    assert isinstance(mpc, FixedModelMpc)
    swing = 0.1 * np.sin(np.arange(40) * 2 * np.pi / 8)
    ref = np.zeros((40, 6))
    ref[:, 3] = swing
    mpc.set_reference(ref)
    mpc.reset_state(dyn.gravity(np.zeros(6))[[3]])
    bounds, solve = [], DaqpBackend.solve

    def recorded(self, f, lower, upper):
        bounds.append(np.isfinite(lower).sum() + np.isfinite(upper).sum())
        return solve(self, f, lower, upper)

    monkeypatch.setattr(DaqpBackend, "solve", recorded)
    mpc.step(0, np.zeros(6), np.zeros(6))
    qp, sol = mpc.step_qp(), mpc.last_solution
    # one solve, its finite bounds: the increments' box and the input rows on both sides
    # (4 nU), and each of the Np n output rows on both of its sides (2 Np n)
    assert bounds == [4 * mpc.nU + 2 * mpc.Np * mpc.n], bounds
    z0 = np.linalg.solve(qp.H, -qp.f)
    y0 = (qp.A @ z0)[mpc.nU :]  # the output rows at z0
    assert (y0 > qp.upper[2 * mpc.nU :]).any() and (y0 < qp.lower[2 * mpc.nU :]).any()  # both sides broken
    assert sol is not None and sol.stage == "hard" and mpc.diagnostics.backend_solves == 1
    assert mpc.last_status == "optimal" and sol.status == "optimal"
    assert isinstance(mpc.stats.qp_iterations[-1], int) and mpc.stats.qp_iterations[-1] >= 1
    np.testing.assert_allclose(sol.z, solve_exact(qp).z, atol=1e-8, rtol=0)
    assert np.isfinite(sol.lam).all() and np.count_nonzero(sol.lam[2 * mpc.nU :]) > 0


def test_row_set_qps_are_set_up_once_and_kept(model, dyn):
    """The row-set QPs a run sets up are kept: a second run of the same controller on the
    same case sets up none and plans the same."""
    ps = parameter_set("paper")
    sc = get_scenario("limits").with_duration(1.0)
    ctrl = MpcController(dyn, ps.Ts, ps.mpc)
    counts, logs = [], []
    for _ in range(2):
        logs.append(ClosedLoop(model, ctrl, sc.trajectory(), sc.duration).run().tau_cmd)
        counts.append(ctrl.diagnostics.row_sets)
    assert counts[0] >= 2 and counts[1] == 0, counts
    np.testing.assert_allclose(logs[1], logs[0], rtol=0, atol=1e-6 * np.abs(logs[0]).max())


@pytest.mark.parametrize("scenario", ["paper", "limits"])
def test_every_backend_call_is_counted_with_its_iterations(model, dyn, scenario, monkeypatch):
    """Each step's diagnostics count every backend call it made and every backend it set up
    (row sets, relaxed and least-violation stages), and a step that called the backend
    reports the sum of their iterations (``paper`` starts outside Table 1: relaxed steps; ``limits`` meets its limits).
    Every bound a backend is handed is a number or an open side (+-inf), never NaN."""
    calls, built = [], []
    solve, init = DaqpBackend.solve, DaqpBackend.__init__

    def counted(self, f, lower, upper):
        assert not (np.isnan(lower).any() or np.isnan(upper).any())
        sol = solve(self, f, lower, upper)
        calls.append(sol.iterations)
        return sol

    def counted_init(self, *args, **kwargs):
        built.append(1)
        init(self, *args, **kwargs)

    monkeypatch.setattr(DaqpBackend, "solve", counted)
    monkeypatch.setattr(DaqpBackend, "__init__", counted_init)
    ps = parameter_set("paper")
    ctrl = MpcController(dyn, ps.Ts, ps.mpc)
    assert isinstance(ctrl.mpc, FixedModelMpc)
    loop = ClosedLoop(model, ctrl, get_scenario(scenario).trajectory(), 1.0)
    called = set_ups = 0
    while not loop.done:
        calls.clear()
        built.clear()
        dg = ctrl.diagnostics
        backend, sets, reported = dg.backend_solves, dg.row_sets, len(ctrl.stats.qp_iterations)
        loop.step(1)
        if loop.k == 1:
            continue  # the first step resets the diagnostics
        assert ctrl.diagnostics.backend_solves - backend == len(calls), f"step {loop.k - 1}"
        assert ctrl.diagnostics.row_sets - sets == len(built), f"step {loop.k - 1}"
        set_ups += len(built)
        if calls:
            called += 1
            assert len(ctrl.stats.qp_iterations) == reported + 1
            assert ctrl.stats.qp_iterations[-1] == sum(calls), f"step {loop.k - 1}"
    assert called >= 5 and set_ups >= 1, (called, set_ups)


def test_a_least_violation_step_counts_the_backends_it_sets_up(dyn, monkeypatch):
    """The case of :func:`mpc_reference.moving_out` (hard and relaxed QPs infeasible): its
    least-violation step sets up the stage's backend, and the diagnostics count each
    backend the step set up and each call it made."""
    built, calls = [], []
    solve, init = DaqpBackend.solve, DaqpBackend.__init__

    def counted(self, f, lower, upper):
        calls.append(1)
        return solve(self, f, lower, upper)

    def counted_init(self, *args, **kwargs):
        built.append(1)
        init(self, *args, **kwargs)

    mpc, (q, qd, _) = moving_out(dyn, "initial", SLACK_COST)
    assert isinstance(mpc, FixedModelMpc)
    monkeypatch.setattr(DaqpBackend, "solve", counted)
    monkeypatch.setattr(DaqpBackend, "__init__", counted_init)
    sets, backend = mpc.diagnostics.row_sets, mpc.diagnostics.backend_solves
    mpc.step(0, q, qd)
    assert mpc.last_solution.stage == "least violation", mpc.last_status
    assert len(built) >= 1 and mpc.diagnostics.row_sets - sets == len(built)
    assert mpc.diagnostics.backend_solves - backend == len(calls)


def test_a_hessian_that_is_not_positive_definite_is_refused_when_the_engine_is_built(dyn):
    """The fixed-model engine sets its solver up on H once: a problem whose H is indefinite
    (a term of one's own adding -1e9 I) is refused when it is built, naming the cause; the
    same term with its sign turned builds and plans."""
    with pytest.raises(ValueError, match=r"is H positive definite\?"):
        _wrist(dyn, problem=lambda pr: pr.with_term(ConcaveTerm(1e9)))
    mpc = _wrist(dyn, problem=lambda pr: pr.with_term(ConcaveTerm(-1e9)))
    assert isinstance(mpc, FixedModelMpc)
    mpc.set_reference(np.zeros((10, 6)))
    mpc.reset_state(dyn.gravity(np.zeros(6))[J])
    mpc.step(0, np.zeros(6), np.zeros(6))
    assert mpc.last_solution is not None and mpc.stats.qp_fallbacks == 0
