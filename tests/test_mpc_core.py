"""The MPC's shared core (:mod:`irp6_mj.control.mpc.core`) and its linearisation
(:mod:`irp6_mj.control.mpc.linearisation`): an engine's state before its first step, the
default and the padded reference in the successive linearisation, what accepting a plan
records, the fallback's increment, and the fixed model at rest."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from irp6_mj.control.base import ControllerStats
from irp6_mj.control.hybrid import HybridController
from irp6_mj.control.mpc import (
    FixedModelMpc,
    Linearisation,
    LinearMpc,
    MpcController,
    VaryingModelMpc,
    build_mpc,
    solve_exact,
)
from irp6_mj.control.mpc.soft_limits import SoftSolution
from irp6_mj.control.params import HybridParams, MpcParams, PdGains
from irp6_mj.control.reference import TrajectoryPoint
from irp6_mj.model.dynamics import MujocoDynamics
from irp6_mj.model.params import PAPER

J = (3, 4)
"""The engines here drive joints 4 and 5; the other four enter only their models."""


@pytest.fixture(scope="module")
def dyn(model) -> MujocoDynamics:
    return MujocoDynamics(model)


def _params(**kw: object) -> MpcParams:
    base = {"Np": 8, "Nu": 3, "psi": (1000.0, 1000.0), "lam": (1e-4, 1e-4), "T_ref": 0.0}
    return MpcParams(**{**base, **kw}).validated(J)


def _state() -> tuple[np.ndarray, np.ndarray]:
    """Every joint away from zero and moving (the outside joints' velocities load N)."""
    return np.array([0.3, -0.6, 0.4, 0.2, -0.3, 0.1]), np.array([1.5, -2.0, 1.0, 0.5, -0.4, 0.2])


# ----------------------------------------------------------------------------- a fresh engine
@pytest.mark.parametrize(
    ("kw", "engine"),
    [
        ({}, FixedModelMpc),
        ({"linearisation": "current"}, VaryingModelMpc),
        ({"soft_limits": "penalty"}, VaryingModelMpc),
    ],
)
def test_fresh_engine_state_and_a_step_without_a_controller(dyn, kw: dict, engine: type):
    """Built by build_mpc, before any step: zero statistics and diagnostics of its own, no
    status, no solution, a zero plan. Stepped directly (no controller around it), it counts
    into those statistics and records the solve's status."""
    mpc = build_mpc(dyn, 0.01, _params(**kw), J)
    assert type(mpc) is engine
    assert isinstance(mpc.stats, ControllerStats) and mpc.stats == ControllerStats()
    dg = mpc.diagnostics
    np.testing.assert_array_equal(dg.max_slack, np.zeros(2))
    np.testing.assert_array_equal(dg.max_multiplier_ratio, np.zeros(2))
    assert (dg.least_violation_steps, dg.backend_solves) == (0, 0)  # row_sets: what the engine set up when built
    assert mpc.last_status == "" and mpc.last_solution is None
    np.testing.assert_array_equal(mpc.plan, np.zeros(6))
    q, qd = np.zeros(6), np.zeros(6)
    q[3], qd[3] = PAPER.q_max[3] - 0.05, 1.0  # toward the upper limit: a QP with active rows
    goal = q.copy()
    goal[3] = PAPER.q_max[3] + 0.5
    mpc.set_reference(np.tile(goal, (20, 1)))
    mpc.reset_state(dyn.gravity(q)[list(J)])
    mpc.step(0, q, qd)
    assert mpc.stats.qp_solves == 1 and mpc.stats.qp_skipped == 0 and len(mpc.stats.qp_iterations) == 1
    assert mpc.last_status == "optimal" and mpc.last_solution is not None and mpc.last_solution.ok


@pytest.mark.parametrize("kw", [{}, {"linearisation": "current"}, {"soft_limits": "penalty"}])
@pytest.mark.parametrize("du_max", [(5.0, 7.0), None])
def test_increment_bound_is_du_max(dyn, kw: dict, du_max: tuple[float, float] | None):
    """Every engine bounds the scaled increments by du_max / tau_max (tau_max / tau_max = 1
    when du_max is not given); a step toward a far goal takes the bound on joint 4."""
    mpc = build_mpc(dyn, 0.01, _params(du_max=du_max, **kw), J)
    tau = mpc.tau_max
    bound = tau if du_max is None else np.array(du_max)
    np.testing.assert_array_equal(mpc.du_max, bound)
    q = np.zeros(6)
    goal = q.copy()
    goal[3], goal[4] = 1.0, -0.2
    mpc.set_reference(np.tile(goal, (20, 1)))
    u_prev = dyn.gravity(q)[list(J)]
    mpc.reset_state(u_prev)
    du = mpc.step(0, q, np.zeros(6)) - u_prev
    qp = mpc.step_qp()
    np.testing.assert_allclose(qp.upper[:6], np.tile(bound / tau, 3), rtol=1e-15)
    np.testing.assert_allclose(qp.lower[:6], -np.tile(bound / tau, 3), rtol=1e-15)
    assert np.all(np.abs(du) <= bound * (1 + 1e-9))
    np.testing.assert_allclose(du[0], bound[0], rtol=1e-9)


# ----------------------------------------------------------------------------- the reference
def test_default_reference_is_rest_at_zero(dyn):
    """Before set_reference an engine tracks q_d = 0 with qd_d = 0 held: its steps (the
    successive linearisation reading the outside joints' reference past its end) equal
    those of an engine given that one-sample reference."""
    q, qd = _state()
    p = _params(linearisation="predicted", linearisation_points=8)
    plain, given = build_mpc(dyn, 0.01, p, J), build_mpc(dyn, 0.01, p, J)
    given.set_reference(np.zeros((1, 6)))
    for mpc in (plain, given):
        mpc.reset_state(np.zeros(2))
    for k in range(6):
        np.testing.assert_array_equal(plain.desired_window(k), np.zeros((9, 2)))
        np.testing.assert_allclose(plain.step(k, q, qd), given.step(k, q, qd), rtol=0, atol=1e-12)


@pytest.mark.parametrize("with_velocity", [True, False])
def test_outside_joints_linearise_along_their_reference(dyn, with_velocity: bool):
    """Successive linearisation on joints 4-5: at each later evaluation point k + s the
    other joints sit at their reference q_d(k + s), qd_d(k + s) (zero when no velocities are
    given), joints 4-5 at the last plan's prediction; M and N + G + F are evaluated there."""
    rng = np.random.default_rng(5)
    T = 30
    q_d = np.cumsum(0.02 * rng.standard_normal((T, 6)), axis=0)
    qd_d = rng.uniform(-2.0, 2.0, (T, 6))
    mpc = build_mpc(dyn, 0.01, _params(linearisation="predicted", linearisation_points=4), J)
    mpc.set_reference(q_d, qd_d if with_velocity else None)
    q, qd = _state()
    mpc.reset_state(dyn.gravity(q)[list(J)])
    mpc.step(0, q, qd)
    planned = mpc.predicted_states  # (Np, 2, n), row r: step 1 + r
    mpc.step(1, q, qd)
    model = mpc.last_model
    steps = mpc.linearisation.steps
    np.testing.assert_array_equal(steps, [0, 2, 4, 6])
    ix = np.ix_(J, J)
    for i, s in enumerate(steps):
        if s == 0:
            qs, qds = q, qd
        else:
            qs, qds = q_d[1 + s].copy(), (qd_d[1 + s] if with_velocity else np.zeros(6)).copy()
            qs[list(J)], qds[list(J)] = planned[s, 0], planned[s, 1]
        M, b = dyn.mass_and_bias(qs, qds)
        np.testing.assert_allclose(model.M_s[i], M[ix], rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(model.bias_s[i], b[list(J)], rtol=1e-12, atol=1e-12)


# ----------------------------------------------------------------------------- accept, fallback
def test_accepting_a_plan_records_it_and_clips_to_eq_5(dyn):
    """accept_plan (the engines' shared acceptance): the first input u(k-1) + tau_max z_1 clipped
    to +-tau_max on both sides, the plan, status, solution and iterations kept; max_slack
    the running per-joint maximum, least_violation_steps a count of such plans."""
    mpc = LinearMpc(dyn, 0.01, _params(), J)
    tau = mpc.tau_max
    z = np.zeros(6)

    def plan(z1: list[float], slack: list[float], stage: str, status: str, its: int) -> SoftSolution:
        zz = z.copy()
        zz[:2] = z1
        zz[2:] = [0.1, -0.1, 0.0, 0.2]
        return SoftSolution(zz, np.array(slack), True, status, its, stage, np.zeros(0))

    cases = [  # (plan, u_prev, expected u, max_slack, least_violation_steps)
        (plan([1.5, -1.5], [0.3, 0.0], "least violation", "optimal", 4), [0.0, 0.0], tau * [1, -1], [0.3, 0.0], 1),
        (plan([0.1, -0.2], [0.0, 0.0], "hard", "soft optimal", 2), [10.0, -5.0],
         [10.0 + 0.1 * tau[0], -5.0 - 0.2 * tau[1]], [0.3, 0.0], 1),
        (plan([0.0, 0.0], [0.1, 0.2], "least violation", "optimal", 3), [-1.0, 2.0], [-1.0, 2.0], [0.3, 0.2], 2),
    ]  # fmt: skip
    for i, (sol, u_prev, u, max_slack, lv) in enumerate(cases):
        got = mpc.accept_plan(sol, np.array(u_prev))
        np.testing.assert_allclose(got, u, rtol=1e-15, atol=1e-12)
        assert mpc.last_status == sol.status and mpc.last_solution is sol
        np.testing.assert_array_equal(mpc.plan, sol.z)
        assert mpc.stats.qp_iterations == [c[0].iterations for c in cases[: i + 1]]
        np.testing.assert_array_equal(mpc.diagnostics.max_slack, max_slack)
        assert mpc.diagnostics.least_violation_steps == lv


def test_fallback_applies_the_next_planned_increment(dyn):
    """A failed step within the bounds: u = u(k-1) + tau_max z_1 of the shifted plan (no
    clip binds), and the plan shifted by one block."""
    p = MpcParams(Np=8, Nu=3, psi=(1000.0, 1000.0), lam=(1e-4, 1e-4), T_ref=0.0)
    ctrl = MpcController(dyn, 0.01, p, joints=J)
    q0 = np.zeros(6)
    T = 5 + ctrl.horizon
    ctrl.reset(TrajectoryPoint(np.tile(q0, (T, 1)), np.zeros((T, 6)), np.zeros((T, 6))), q0, np.zeros(6),
               u_prev=np.array([0, 0, 0, 20.0, -10.0, 0]))  # fmt: skip
    mpc = ctrl.mpc
    tau = mpc.tau_max
    mpc.plan[:] = [0.3, -0.2, 0.01, -0.02, 0.05, 0.04]
    ctrl.inject_qp_failure({0})
    u = ctrl.compute(0, q0, np.zeros(6))[list(J)]
    np.testing.assert_allclose(u, [20.0 + 0.01 * tau[0], -10.0 - 0.02 * tau[1]], rtol=0, atol=1e-12)
    np.testing.assert_allclose(mpc.plan, [0.01, -0.02, 0.05, 0.04, 0.0, 0.0], rtol=0, atol=1e-15)


# ----------------------------------------------------------------------------- linearisation
def test_fixed_model_is_the_rest_state_on_one_segment(dyn):
    """The "initial" model: M and N + G + F at q = qd = 0, one segment from step 0 held over
    the horizon; at() returns it whatever states it is given. "current" evaluates at() at
    the given state instead."""
    Np = 8
    M0, b0 = dyn.mass_and_bias(np.zeros(6), np.zeros(6))
    ix = np.ix_(J, J)
    lin = Linearisation(dyn, np.array(J), Np, "initial", 1)
    m = lin.initial
    np.testing.assert_array_equal(m.starts, [0])
    np.testing.assert_array_equal(m.segment_of_step, np.zeros(Np, dtype=int))
    np.testing.assert_allclose(m.M, np.broadcast_to(M0[ix], (Np, 2, 2)), rtol=1e-14)
    np.testing.assert_allclose(m.bias, np.broadcast_to(b0[list(J)], (Np, 2)), rtol=1e-14, atol=1e-14)
    np.testing.assert_allclose(m.Minv_s[0] @ m.M_s[0], np.eye(2), atol=1e-12)
    q, qd = _state()
    assert lin.at(None) is m and lin.at(np.array([[q, qd]])) is m
    cur = Linearisation(dyn, np.array(J), Np, "current", 1).at(np.array([[q, qd]]))
    M, b = dyn.mass_and_bias(q, qd)
    np.testing.assert_allclose(cur.M_s[0], M[ix], rtol=1e-14)
    np.testing.assert_allclose(cur.bias_s[0], b[list(J)], rtol=1e-14, atol=1e-14)
    assert not np.allclose(cur.bias_s[0], m.bias_s[0])


def test_mpc_params_split_into_problem_and_strategy():
    """Every field of MpcParams is the problem's or the strategy's, never both, and the two
    parts rebuild the record."""
    from dataclasses import fields

    from irp6_mj.control.params import MpcProblemParams, MpcStrategy

    p = MpcParams(Np=12, Nu=3, psi=(1.0, 2.0), lam=(1e-4, 2e-4), T_ref=0.3, solver="osqp", linearisation="current")
    a = {f.name for f in fields(MpcProblemParams)}
    b = {f.name for f in fields(MpcStrategy)}
    assert not a & b and a | b == {f.name for f in fields(MpcParams)}
    assert p.problem.Np == 12 and p.strategy.solver == "osqp" and p.strategy.linearisation == "current"
    assert MpcParams.of(p.problem, p.strategy) == p


def test_the_solver_registry_lists_what_is_installed_and_params_check_against_it():
    """available_solvers names the registry's backends whose package imports (both are
    dependencies here); MpcParams accepts exactly the registry's names."""
    from irp6_mj.control.mpc import BACKENDS, available_solvers
    from irp6_mj.errors import ParameterError

    assert available_solvers() == list(BACKENDS) == ["active-set", "osqp"]
    for name in BACKENDS:
        assert MpcParams(solver=name).validated(tuple(range(6))).solver == name
    with pytest.raises(ParameterError, match=r"mpc\.solver must be one of \['active-set', 'osqp'\]"):
        MpcParams(solver="qpoases").validated(tuple(range(6)))


# ----------------------------------------------------------------------------- the clipped reference
@pytest.mark.parametrize("linearisation", ["initial", "current", "predicted"])
def test_a_clipped_reference_is_the_desired_reference_projected_onto_table_1(dyn, linearisation: str):
    """With reference = "clipped" an engine given a reference beyond its joints' ranges
    plans exactly as the same engine with reference = "desired" given that reference
    clipped to Table 1; the unclipped reference plans
    differently (the property is not vacuous)."""
    q, qd = _state()
    q[3], q[4], qd[3:5] = PAPER.q_max[3] - 0.01, PAPER.q_min[4] + 0.01, 0.0  # near the limits, at rest
    T = 12
    q_d = np.tile(q, (T, 1))
    q_d[:, 3] = np.linspace(q[3], PAPER.q_max[3] + 0.02, T)  # joint 4's reference leaves its range
    q_d[:, 4] = np.linspace(q[4], PAPER.q_min[4] - 0.02, T)  # joint 5's, below its range
    q_d[:, 0] = 9.0  # a joint the engine does not drive is not clipped (it enters the model only)
    qd_d = np.full((T, 6), 0.7)
    inside = np.clip(q_d, PAPER.q_min, PAPER.q_max)
    inside[:, 0] = q_d[:, 0]
    plans = []
    for reference, (ref_q, ref_qd) in (("clipped", (q_d, qd_d)), ("desired", (inside, qd_d)),
                                       ("desired", (q_d, qd_d))):  # fmt: skip
        mpc = build_mpc(dyn, 0.01, _params(linearisation=linearisation, reference=reference), J)
        mpc.set_reference(ref_q, ref_qd)
        mpc.reset_state(np.zeros(2))
        plans.append([mpc.step(k, q, qd).copy() for k in range(3)])
    np.testing.assert_allclose(plans[0], plans[1], rtol=0, atol=1e-9)
    assert np.abs(np.subtract(plans[0], plans[2])).max() > 1e-3


@pytest.mark.parametrize("linearisation", ["initial", "current", "predicted"])
def test_a_clipped_reference_starts_its_filter_from_the_measured_position_projected_onto_table_1(dyn, linearisation):
    """q_ref(k+p) = q_d(k+p) - alpha^p (q_d(k) - clip(q(k))) with reference = "clipped"
    (T_ref > 0, joint 4 outside its range, joint 5 inside): the same first plan as the
    "desired" engine given the clipped q_d with q_d(k) moved by q - clip(q), which makes
    its filter read clip(q); and another plan than the filter started at q (not vacuous)."""
    q, qd = _state()
    q[3], q[4], qd[3:5] = PAPER.q_max[3] + 0.002, 0.2, 0.0  # joint 4 just outside above, at rest
    T = 12
    q_d = np.tile(q, (T, 1))
    q_d[:, 3] = np.linspace(PAPER.q_max[3] - 0.002, PAPER.q_max[3] - 0.001, T)
    q_d[:, 4] = 0.2
    J_ = list(J)
    start = np.clip(q[J_], PAPER.q_min[J_], PAPER.q_max[J_])
    np.testing.assert_array_equal(start, [PAPER.q_max[3], 0.2])
    moved = q_d.copy()
    moved[0, J_] += q[J_] - start  # the "desired" filter then reads q_d(k) - q = q_d(k) - clip(q)
    plans = []
    for reference, ref_q in (("clipped", q_d), ("desired", moved), ("desired", q_d)):
        mpc = build_mpc(dyn, 0.01, _params(linearisation=linearisation, reference=reference, T_ref=0.05), J)
        mpc.set_reference(ref_q, np.zeros((T, 6)))
        mpc.reset_state(np.zeros(2))
        mpc.step(0, q, qd)
        plans.append(mpc.plan.copy())  # the whole plan (its first input may sit on eq. 5)
        if reference == "clipped":
            np.testing.assert_array_equal(mpc.filter_start(q[J_]), start)
    np.testing.assert_allclose(plans[0], plans[1], rtol=0, atol=1e-9)
    assert np.abs(plans[0] - plans[2]).max() > 1e-3, np.abs(plans[0] - plans[2]).max()


@pytest.mark.parametrize("linearisation", ["initial", "current"])
def test_the_tolerance_goes_only_to_a_joint_that_has_not_been_inside_its_range(dyn, linearisation):
    """tolerance_joints: outside now and not inside since the run began. Joint 4 starts
    outside (granted), enters, then lies outside again (not granted); joint 5 is inside
    throughout (never granted); reset_state starts a new run (granted again)."""
    q, qd = _state()
    mpc = build_mpc(dyn, 0.01, _params(linearisation=linearisation), J)
    T = 12
    mpc.set_reference(np.tile(q, (T, 1)), np.zeros((T, 6)))
    mpc.reset_state(np.zeros(2))
    out, inside = PAPER.q_max[3] + 0.01, PAPER.q_max[3] - 0.01
    seen = []
    for k, q4 in enumerate((out, out, inside, out)):
        q[3] = q4
        mpc.step(k, q, qd)
        seen.append(mpc.tolerance_joints.tolist())
    assert seen == [[True, False], [True, False], [False, False], [False, False]]
    mpc.reset_state(np.zeros(2))
    q[3] = out
    mpc.step(0, q, qd)
    assert mpc.tolerance_joints.tolist() == [True, False]


@pytest.mark.parametrize("linearisation", ["initial", "current"])
def test_an_engine_holds_a_joint_that_entered_its_range_to_its_least_violation(dyn, linearisation):
    """violation_tol = 1e-3, q_d beyond joint 4's upper limit (reference = "desired", so the
    tracking spends any tolerance, at psi 1e5): joint 4 inside at step 0, then 1 mrad outside
    and moving out at 0.3 rad/s, faster than it can stop (hard and relaxed QPs infeasible). Its plan is
    the least violation without the tolerance (the engine's tolerance_joints), and differs
    from the plan that grants it (the property is not vacuous)."""
    p = _params(linearisation=linearisation, reference="desired", violation_tol=1e-3, psi=(1e5, 1e3))
    q, qd = _state()
    T = 12
    goal = q.copy()
    goal[3] = PAPER.q_max[3] + 0.5
    mpc = build_mpc(dyn, 0.01, p, J)
    mpc.set_reference(np.tile(goal, (T, 1)), np.zeros((T, 6)))
    mpc.reset_state(np.zeros(2))
    q[3], qd[3] = PAPER.q_max[3] - 0.2, 0.0
    mpc.step(0, q, qd)
    q[3], qd[3] = PAPER.q_max[3] + 1e-3, 0.3
    mpc.step(1, q, qd)
    sol, qp = mpc.last_solution, mpc.step_qp()
    assert sol.stage == "least violation" and mpc.tolerance_joints.tolist() == [False, False]
    kw = {"penalty": mpc.slack_cost.penalty, "quadratic": mpc.slack_cost.quadratic, "tolerance": 1e-3}
    held = solve_exact(qp, relax=mpc.last_relaxation, granted=mpc.tolerance_joints, **kw)
    granted = solve_exact(qp, relax=mpc.last_relaxation, granted=np.array([True, False]), **kw)
    np.testing.assert_allclose(sol.slack, held.slack, atol=1e-7)
    assert granted.slack[0] > held.slack[0] + 5e-4


def test_the_record_of_entering_a_range_survives_an_engine_switch_and_a_change_of_the_hybrids_split(dyn):
    """Joint 4 enters its range, then lies outside again: it is not granted the tolerance,
    also after MpcController.set_params switches the engine (initial -> current) and after
    the hybrid's split hands joint 3 to its MPC (pd_joints (0, 1, 2) -> (0, 1)); joint 3,
    new to that MPC and outside its range since the start, is granted it."""
    q, qd = np.zeros(6), np.zeros(6)
    T = 12
    goal = np.tile(q, (T, 1))
    out, inside = PAPER.q_max[3] + 0.01, PAPER.q_max[3] - 0.01
    ctrl = MpcController(dyn, 0.01, _params(), joints=J)
    ctrl.reset(TrajectoryPoint(goal, np.zeros((T, 6)), np.zeros((T, 6))), q, qd)
    for k, q4 in enumerate((out, inside)):
        q[3] = q4
        ctrl.compute(k, q, qd)
    ctrl.set_params(_params(linearisation="current"))
    assert isinstance(ctrl.mpc, VaryingModelMpc)
    q[3] = out
    ctrl.compute(2, q, qd)
    assert ctrl.mpc.tolerance_joints.tolist() == [False, False]

    hyb = HybridController(dyn, 0.01, HybridParams())
    q, qd = np.zeros(6), np.zeros(6)
    q[2] = PAPER.q_min[2] - 0.01  # joint 3 outside from the start (under PD at first)
    hyb.reset(TrajectoryPoint(goal, np.zeros((T, 6)), np.zeros((T, 6))), q, qd)
    for k, q4 in enumerate((out, inside)):
        q[3] = q4
        hyb.compute(k, q, qd)
    hyb.set_params(replace(HybridParams(), pd_joints=(0, 1), gains=PdGains(kp=(1700.0, 1700.0), kv=(48.0, 48.0)),
                           mpc=MpcParams(psi=(700.0, 800.0, 700.0, 1000.0), lam=(30e-6, 100e-6, 200e-6, 500e-6))))  # fmt: skip
    assert hyb.mpc.joints.tolist() == [2, 3, 4, 5]
    q[3] = out
    hyb.compute(2, q, qd)
    assert hyb.mpc.tolerance_joints.tolist() == [True, False, False, False]


def test_the_reference_field_names_its_choices():
    """MpcParams.reference accepts "desired" and "clipped" and refuses anything else in one line naming the key."""
    assert _params(reference="clipped").reference == "clipped"
    with pytest.raises(Exception, match=r"mpc\.reference must be one of \['desired', 'clipped'\]"):
        _params(reference="projected")


def test_a_relaxed_plan_counts_as_a_step_whose_limits_could_not_all_be_kept(dyn):
    """accept_plan counts a plan of the relaxed stage (the hard QP infeasible) in
    least_violation_steps, as it counts a least-violation plan; a hard plan it does not."""
    mpc = LinearMpc(dyn, 0.01, _params(), J)
    for stage, counted in (("relaxed", 1), ("hard", 1), ("least violation", 2)):
        sol = SoftSolution(np.zeros(6), np.zeros(2), True, "optimal", 1, stage, np.zeros(0))
        mpc.accept_plan(sol, np.zeros(2))
        assert mpc.diagnostics.least_violation_steps == counted, stage


def test_the_desired_window_is_read_only(dyn):
    """desired_window hands out the reference's q_d of steps k..k+Np, read-only (a caller
    cannot change the reference through it)."""
    mpc = LinearMpc(dyn, 0.01, _params(reference="desired"), J)  # q_d as given (beyond Table 1 here)
    q_d = np.tile(np.arange(6.0), (20, 1))
    mpc.set_reference(q_d)
    w = mpc.desired_window(2)
    np.testing.assert_array_equal(w, q_d[2:11, list(J)])
    assert not w.flags.writeable
    with pytest.raises(ValueError):
        w[0, 0] = 1.0


def test_last_relaxation_is_zero_before_any_step(dyn):
    """Before its first step an engine has measured no joint outside its range."""
    np.testing.assert_array_equal(build_mpc(dyn, 0.01, _params(), J).last_relaxation, np.zeros((2, 2)))


def test_a_problem_handed_over_as_itself_is_the_one_solved(dyn):
    """problem= takes an MpcProblem as it is (a function of the default problem is called)."""
    own = LinearMpc(dyn, 0.01, _params(), J).default_problem()
    assert LinearMpc(dyn, 0.01, _params(), J, problem=own).problem is own


def test_the_desired_window_takes_joints_that_are_not_side_by_side(dyn):
    """An MPC of joints 2 and 4 (the hybrid's pd_joints need not be the first ones): its
    window holds those two joints' q_d, not a run of neighbouring columns."""
    p = MpcParams(Np=8, Nu=3, psi=(1000.0, 1000.0), lam=(1e-4, 1e-4), T_ref=0.0, reference="desired")  # q_d as given
    mpc = LinearMpc(dyn, 0.01, p.validated((1, 3)), (1, 3))
    q_d = np.tile(np.arange(6.0), (20, 1))
    mpc.set_reference(q_d)
    np.testing.assert_array_equal(mpc.desired_window(0), q_d[0:9, [1, 3]])
    assert not mpc.desired_window(0).flags.writeable  # a gathered copy is read-only too


def test_the_reference_is_read_only_before_and_after_it_is_set(dyn):
    """The reference (q and qd of every joint) cannot be written through the property, at
    rest before set_reference and as set_reference leaves it."""
    mpc = LinearMpc(dyn, 0.01, _params(), J)
    for _ in range(2):
        ref = mpc.reference
        assert not ref.q.flags.writeable and not ref.qd.flags.writeable
        np.testing.assert_array_equal(ref.q, np.zeros_like(ref.q))
        mpc.set_reference(np.zeros((5, 6)))


def test_an_integer_reference_is_its_values_as_floats(dyn):
    """A reference given as integers (whole radians, beyond Table 1 for both joints, so the
    default clipped reference projects them onto pi / 2 and pi) is the reference of the same
    values as floats: nothing is truncated to an integer on the way."""
    T = 5
    whole = np.zeros((T, 6), dtype=int)
    whole[:, 3], whole[:, 4] = 2, 4  # beyond the limits, which are not whole numbers of radians
    mpcs = []
    for given in (whole, whole.astype(float)):
        mpc = build_mpc(dyn, 0.01, _params(), J)
        mpc.set_reference(given)
        mpcs.append(mpc)
    a, b = mpcs[0].reference, mpcs[1].reference
    assert a.q.dtype == float
    np.testing.assert_array_equal(a.q, b.q)
    np.testing.assert_array_equal(a.q[0, 3:5], PAPER.q_max[3:5])
