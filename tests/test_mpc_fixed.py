"""The fixed-model engine (control/mpc/fixed.py): every step of both scenarios, for the
mpc and the hybrid, against a cold solve of the step's QP as the problem defines it; and
the time-varying engine on the same fixed model gives the same run."""

from __future__ import annotations

import numpy as np
import pytest
from mpc_reference import SLACK_COST, check_steps_at_slack_cost, moving_out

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
        ValueError, match="the fixed-model engine takes no known torque: build the MPC with known_torque"
    ):
        mpc.step(0, np.zeros(6), np.zeros(6), KnownTorque(horizon=np.zeros((mpc.Np, 6)), previous=None))
