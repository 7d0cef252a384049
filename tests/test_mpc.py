"""The ``mpc`` controller (eq. 8-13) as a whole: its QP's solutions, the exact soft limits,
the linearisations, closed-loop limits, fallbacks, parameters. The model, the reference
trajectory, the terms and the estimator have their own modules (test_mpc_model.py,
test_mpc_condensed.py, test_mpc_terms.py, test_mpc_estimator.py)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import scipy.linalg
import scipy.optimize
from conftest import short_scenario

from irp6_mj.control import QpController, make_controller
from irp6_mj.control.mpc import (
    INJECTED_FAILURE,
    DaqpBackend,
    MpcController,
    OsqpBackend,
    VaryingModelMpc,
)
from irp6_mj.control.mpc.soft_limits import SLACK_TOL, VIOLATION_TOL, StageSolvers, solve_least_violation
from irp6_mj.control.overrides import with_overrides
from irp6_mj.control.params import ControllerSet, MpcParams
from irp6_mj.control.reference import TrajectoryPoint
from irp6_mj.control.sets import parameter_set
from irp6_mj.errors import ParameterError
from irp6_mj.model.dynamics import MujocoDynamics
from irp6_mj.model.params import KEYFRAMES, PAPER
from irp6_mj.simulation.closed_loop import ClosedLoop
from irp6_mj.simulation.runner import run
from irp6_mj.simulation.scenarios import get_scenario

WRIST = (3, 4, 5)


@pytest.fixture(scope="module")
def dyn(model):
    return MujocoDynamics(model)


def _violation(q: np.ndarray) -> np.ndarray:
    """Distance outside Table 1 [rad], (K, 6)."""
    return np.maximum(PAPER.q_min - q, 0.0) + np.maximum(q - PAPER.q_max, 0.0)


def _after_entry(q: np.ndarray) -> np.ndarray:
    """Largest violation of each joint after it first lay inside its limits (6,)."""
    v = _violation(q)
    out = np.zeros(6)
    for j in range(6):
        inside = np.flatnonzero(v[:, j] <= 0.0)
        assert inside.size, f"joint {j + 1} never inside its limits"
        out[j] = v[inside[0] :, j].max()
    return out


def _small_case(dyn, solver: str = "active-set"):
    """Wrist joints 4-5, Np = 8, Nu = 3; joint 4 starts 0.05 rad below its upper limit moving
    up at 1 rad/s toward a goal beyond it: output, increment and input bounds are active."""
    p = MpcParams(Np=8, Nu=3, psi=(1000.0, 1000.0), lam=(1e-4, 1e-4), T_ref=0.0, solver=solver)
    ctrl = MpcController(dyn, 0.01, p, joints=(3, 4))
    q0 = np.zeros(6)
    q0[3] = PAPER.q_max[3] - 0.05
    qd0 = np.zeros(6)
    qd0[3] = 1.0
    goal = q0.copy()
    goal[3], goal[4] = PAPER.q_max[3] + 0.5, 1.0
    T = 5 + ctrl.horizon + 1
    ref = TrajectoryPoint(np.tile(goal, (T, 1)), np.zeros((T, 6)), np.zeros((T, 6)))
    ctrl.reset(ref, q0, np.zeros(6))
    tau = ctrl.compute(0, q0, qd0)
    return ctrl, tau


# ----------------------------------------------------------------------------- QP solutions
def test_solution_satisfies_kkt_and_matches_independent_solves(dyn):
    ctrl, tau = _small_case(dyn)
    assert ctrl.stats.qp_solves == 1 and ctrl.stats.qp_fallbacks == 0
    qp, x = ctrl.mpc.step_qp(), ctrl.mpc.last_solution.z
    H, A, f, lo, hi = qp.H, qp.A, qp.f, qp.lower, qp.upper
    n = H.shape[0]
    C = np.vstack([np.eye(n), A])
    tight = (np.abs(C @ x - hi) < 1e-8) | (np.abs(C @ x - lo) < 1e-8)
    nU = ctrl.mpc.nU
    assert tight[:nU].any(), "no increment bound active"
    assert tight[n : n + nU].any(), "no input bound active"
    assert tight[n + nU :].any(), "no output bound active"
    cold = DaqpBackend(H, A, f, lo, hi).solve(f, lo, hi)
    assert cold.ok
    np.testing.assert_allclose(x, cold.x, atol=1e-9, rtol=0)
    res = cold._replace(x=x).residuals(qp)
    scale = np.abs(H).max()
    assert res["stationarity"] < 1e-9 * scale and res["primal"] < 1e-9
    assert res["dual"] == 0.0 and res["complementarity"] < 1e-9 * scale
    ref = scipy.optimize.minimize(
        qp.cost, np.zeros(n), jac=lambda v: H @ v + f, hess=lambda v: H, method="trust-constr",
        constraints=[scipy.optimize.LinearConstraint(C, lo, hi)], options={"gtol": 1e-12, "xtol": 1e-14, "maxiter": 5000},
    )  # fmt: skip
    assert ref.success
    np.testing.assert_allclose(x, ref.x, atol=1e-5, rtol=0)  # an interior-point method's accuracy
    assert qp.cost(x) <= qp.cost(ref.x) + 1e-9 * abs(qp.cost(ref.x))
    u_prev = dyn.gravity(np.r_[np.zeros(3), PAPER.q_max[3] - 0.05, 0.0, 0.0])[[3, 4]]
    np.testing.assert_allclose(tau[[3, 4]], u_prev + ctrl.mpc.tau_max * x[:2], rtol=1e-12, atol=1e-9)
    assert np.all(np.abs(tau) <= PAPER.torque_limit)


def test_osqp_backend_solves_the_small_case_near_the_exact_answer(dyn):
    """OSQP is not the default (on the paper's QPs it often stops at its iteration limit);
    on this small, better conditioned QP it converges, near the exact answer."""
    ref_ctrl, _ = _small_case(dyn)
    qp = ref_ctrl.mpc.step_qp()
    sol = OsqpBackend(qp.H, qp.A, qp.f, qp.lower, qp.upper, max_iter=20000).solve(qp.f, qp.lower, qp.upper)
    assert sol.ok, sol.status
    np.testing.assert_allclose(sol.x, ref_ctrl.mpc.last_solution.z, atol=2e-3)
    ctrl, _ = _small_case(dyn, "osqp")
    assert ctrl.solver_name == "osqp" and ref_ctrl.solver_name == "active-set (daqp)"


# ----------------------------------------------------------------------------- exact soft limits
def _planted_qp(dyn, q4: float, qd4: float):
    """The wrist MPC's QP at joint 4 = q4 moving at qd4, goal beyond its upper limit."""
    p = MpcParams(Np=10, Nu=3, psi=(1000.0, 1000.0, 1000.0), lam=(1e-4,) * 3, T_ref=0.0)
    ctrl = MpcController(dyn, 0.01, p, joints=WRIST)
    q0, qd0 = np.zeros(6), np.zeros(6)
    q0[3], qd0[3] = q4, qd4
    goal = q0.copy()
    goal[3] = PAPER.q_max[3] + 1.0
    T = 3 + ctrl.horizon
    ref = TrajectoryPoint(np.tile(goal, (T, 1)), np.zeros((T, 6)), np.zeros((T, 6)))
    ctrl.reset(ref, q0, np.zeros(6))
    ctrl.compute(0, q0, qd0)
    return ctrl


def _least_peaks(qp) -> np.ndarray:
    """min sum_j s_j over plans, s_j the largest violation of joint j (scipy's LP)."""
    n, Np, nU = qp.n, qp.Np, qp.n * qp.Nu
    ThS, L, out = qp.A[nU:], qp.A[:nU], qp.output_rows
    E = np.kron(np.ones((Np, 1)), np.eye(n))
    A_ub = np.vstack([np.hstack([ThS, -E]), np.hstack([-ThS, -E]), np.hstack([L, 0 * E[:nU]]),
                      np.hstack([-L, 0 * E[:nU]])])  # fmt: skip
    b_ub = np.concatenate([qp.upper[out], -qp.lower[out], qp.upper[nU : 2 * nU], -qp.lower[nU : 2 * nU]])
    bounds = [(qp.lower[i], qp.upper[i]) for i in range(nU)] + [(0, None)] * n
    res = scipy.optimize.linprog(np.r_[np.zeros(nU), np.ones(n)], A_ub=A_ub, b_ub=b_ub, bounds=bounds, method="highs")
    assert res.status == 0
    return res.x[nU:]


def test_feasible_hard_qp_keeps_the_limits_at_any_weight(dyn):
    """Joint 4 near its limit with the goal beyond: a plan that keeps the limit exists, so
    the plan keeps it (zero slack), however large the tracking weight."""
    for psi in (1e3, 1e6, 1e9):
        ctrl = _planted_qp(dyn, PAPER.q_max[3] - 0.05, 0.5)
        ctrl.set_params(replace(ctrl.params, psi=(psi,) * 3))
        ctrl.reset(ctrl.ref, np.r_[0, 0, 0, PAPER.q_max[3] - 0.05, 0, 0], np.zeros(6))
        ctrl.compute(0, np.r_[0, 0, 0, PAPER.q_max[3] - 0.05, 0, 0], np.r_[0, 0, 0, 0.5, 0, 0])
        qp, sol = ctrl.mpc.step_qp(), ctrl.mpc.last_solution
        assert sol.stage == "hard", (psi, sol.stage)
        assert qp.output_violation(sol.z).max() <= 1e-9
        assert np.all(_least_peaks(qp) <= 1e-9)  # the LP agrees that no violation is needed


def test_infeasible_hard_qp_violates_least(dyn):
    """Joint 4 outside its upper limit and moving outward: no plan keeps it; the plan's
    violation is the least possible (an LP computed independently, to VIOLATION_TOL), and
    every other joint keeps its limits."""
    ctrl = _planted_qp(dyn, PAPER.q_max[3] + 0.2, 2.0)
    qp, sol = ctrl.mpc.step_qp(), ctrl.mpc.last_solution
    assert sol.stage == "least violation" and ctrl.diagnostics.least_violation_steps == 1
    least = _least_peaks(qp)
    assert least[0] > 0.2 and np.all(least[1:] <= 1e-9)
    realised = qp.output_violation(sol.z)
    assert least[0] - 1e-6 <= realised[0] <= least[0] + VIOLATION_TOL + SLACK_TOL
    assert np.all(realised[1:] <= 2 * SLACK_TOL)
    # The same on a cold solve of the plain QP.
    cold = solve_least_violation(qp)
    assert cold.ok and qp.output_violation(cold.z)[0] <= least[0] + VIOLATION_TOL + SLACK_TOL


def test_paper_start_outside_the_limits_takes_the_relaxed_limits(dyn):
    """The paper's start has q4 = -pi, outside [-pi/2, pi/2]: the hard QP is infeasible, the
    relaxed QP is not; its plan keeps every other joint inside Table 1 and joint 4 no
    further out than it is (its lower limit moved to where it stands), within eq. 5."""
    ps = parameter_set("paper")
    ctrl = MpcController(dyn, ps.Ts, ps.mpc)
    q0 = KEYFRAMES["q_int"]
    assert q0[3] < PAPER.q_min[3]
    T = 10 + ctrl.horizon + 1
    ref = get_scenario("paper").trajectory()(ps.Ts * np.arange(T))
    ctrl.reset(ref, q0, np.zeros(6))
    tau = ctrl.compute(0, q0, np.zeros(6))
    sol = ctrl.mpc.last_solution
    assert ctrl.stats.qp_fallbacks == 0 and sol.ok and sol.stage == "relaxed"
    out = PAPER.q_min[3] - q0[3]
    np.testing.assert_allclose(ctrl.mpc.last_relaxation[1], [0, 0, 0, out, 0, 0], rtol=0, atol=1e-15)
    assert sol.slack[3] <= out + 1e-9 and np.all(sol.slack[[0, 1, 2, 4, 5]] <= 1e-9)
    assert np.all(np.abs(tau) <= PAPER.torque_limit)


# ----------------------------------------------------------------------------- engines (shared)
@pytest.mark.parametrize("mode", ["initial", "current", "predicted"])
def test_first_step_at_rest_holds_the_arm(dyn, mode):
    """At rest under the gravity hold with q_d = q, every linearisation's first torque is
    the hold itself (the rest estimate comes from the first step's own model)."""
    ps = with_overrides(parameter_set("paper"), {"mpc.linearisation": mode})
    ctrl = MpcController(dyn, ps.Ts, ps.mpc)
    q = np.array([0.3, -0.5, 0.2, 0.4, -0.3, 0.1])
    T = 2 + ctrl.horizon
    ctrl.reset(TrajectoryPoint(np.tile(q, (T, 1)), np.zeros((T, 6)), np.zeros((T, 6))), q, np.zeros(6))
    tau = ctrl.compute(0, q, np.zeros(6))
    np.testing.assert_allclose(tau, dyn.gravity(q), atol=1e-6)


def test_set_params_with_the_same_values_changes_nothing(model, dyn):
    """The plain engine carries the last step's model and plan across set_params."""
    ps = with_overrides(parameter_set("paper"), {"mpc.linearisation": "predicted"})
    sc = get_scenario("paper")
    ref = ClosedLoop(model, MpcController(dyn, ps.Ts, ps.mpc), sc.trajectory(), 0.6).run()
    ctrl = MpcController(dyn, ps.Ts, ps.mpc)
    loop = ClosedLoop(model, ctrl, sc.trajectory(), 0.6)
    loop.step(30)
    ctrl.set_params(ps.mpc)
    loop.run()
    np.testing.assert_allclose(loop.log.tau_cmd, ref.tau_cmd, atol=1e-6)


# ----------------------------------------------------------------------------- closed loop
@pytest.mark.parametrize("controller", ["mpc", "hybrid"])
@pytest.mark.parametrize("scenario", ["paper", "limits"])
def test_no_fallbacks_every_solve_optimal(controller, scenario):
    res = run(controller, scenario)
    m, its = res.metrics, res.log.qp_iterations
    assert m["status"] == "ok"
    assert m["qp_fallbacks"] == 0, m.get("qp_fallback_reasons")
    assert m["qp_solver"] == "active-set (daqp)"
    assert its.size == round(get_scenario(scenario).duration / 0.01)
    assert np.any(its > 0)
    assert np.all(np.abs(res.log.tau_cmd[:, list(WRIST)]) <= PAPER.torque_limit[list(WRIST)] + 1e-9)


def test_mpc_respects_torque_and_increment_bounds():
    log = run("mpc", "paper").log
    assert np.all(np.abs(log.tau_cmd) <= PAPER.torque_limit * (1 + 1e-12))
    assert np.all(np.abs(np.diff(log.tau_cmd, axis=0)) <= PAPER.torque_limit * (1 + 1e-9))


def test_offset_free_tracking_ends_at_the_goal():
    """With the disturbance estimate the MPC settles on every goal projected onto Table 1
    (the reference it tracks by default): on the goal itself where it lies inside, on the
    limit for the paper's q_g(3) = -pi/2, which lies outside."""
    sc = replace(get_scenario("paper"), name="paper-long", duration=8.0)
    res = run("mpc", sc)
    inside = (sc.q_goal >= PAPER.q_min) & (sc.q_goal <= PAPER.q_max)
    np.testing.assert_array_equal(inside, [True, True, False, True, True, True])
    final = np.abs(np.clip(sc.q_goal, PAPER.q_min, PAPER.q_max) - res.log.q_final)
    assert np.all(final < 1e-3), final
    assert res.log.q_final[2] >= PAPER.q_min[2] - 1e-4  # at its limit from inside
    off = run("mpc", sc, ControllerSet(mpc=MpcParams(disturbance_gain=0.0)))
    assert np.max(np.abs(sc.q_goal - off.log.q_final)[inside]) > 10 * np.max(final[inside])


@pytest.mark.parametrize("scenario", ["paper", "limits"])
def test_limits_hold_after_entry_at_any_tracking_pressure(scenario):
    """T_ref in {0, 0.05, 0.2, 1} s, psi x {1, 10}: every joint whose goal lies inside Table 1
    stays within its limit after first entry to 1e-3 rad, with no fallback."""
    sc = get_scenario(scenario)
    inside = (sc.q_goal >= PAPER.q_min) & (sc.q_goal <= PAPER.q_max)
    base = parameter_set("paper")
    for T_ref in (0.0, 0.05, 0.2, 1.0):
        for k in (1.0, 10.0):
            ps = with_overrides(base, {"mpc.T_ref": T_ref, "mpc.psi": (k * np.asarray(base.mpc.psi)).tolist()})
            res = run("mpc", sc, ps)
            assert res.metrics["qp_fallbacks"] == 0
            after = _after_entry(res.log.q)
            assert np.all(after[inside] <= 1e-3), (T_ref, k, after)


def test_fixed_penalty_crosses_limits_the_exact_form_keeps():
    """The classic soft limits (slack_penalty 1e5) at T_ref = 0 and psi x10: joint 2 leaves
    its range after entry by centimetres; the exact form keeps it to round-off."""
    base = parameter_set("paper")
    psi = (10.0 * np.asarray(base.mpc.psi)).tolist()
    pen = run("mpc", "paper", with_overrides(base, {"mpc.T_ref": 0.0, "mpc.psi": psi, "mpc.soft_limits": "penalty"}))
    exact = run("mpc", "paper", with_overrides(base, {"mpc.T_ref": 0.0, "mpc.psi": psi}))
    assert _after_entry(pen.log.q)[1] > 0.05
    assert _after_entry(exact.log.q)[1] < 1e-3


def test_injected_failure_is_counted_and_the_run_continues(model, dyn):
    ps = parameter_set("paper")
    sc = get_scenario("paper")
    log0 = ClosedLoop(model, MpcController(dyn, ps.Ts, ps.mpc), sc.trajectory(), sc.duration).run()
    ctrl = MpcController(dyn, ps.Ts, ps.mpc)
    ctrl.inject_qp_failure({70, 71, 72})
    loop = ClosedLoop(model, ctrl, sc.trajectory(), sc.duration)
    log = loop.run()
    assert loop.status == "ok" and log.t.size == log0.t.size
    assert ctrl.stats.qp_fallbacks == 3
    assert ctrl.stats.fallback_reasons == [INJECTED_FAILURE] * 3
    np.testing.assert_array_equal(log.tau_cmd[:70], log0.tau_cmd[:70])
    assert not np.array_equal(log.tau_cmd[70:73], log0.tau_cmd[70:73])
    assert np.all(np.abs(log.tau_cmd) <= PAPER.torque_limit * (1 + 1e-12))
    assert np.all(log.qp_iterations[70:73] == 0)
    assert np.max(np.abs(log.q[-1] - log0.q[-1])) < 0.05


@pytest.mark.parametrize("engine", ["initial", "current"])
def test_fallback_is_the_shifted_plan_clipped_to_both_bounds(dyn, engine):
    """A failed step applies u = clip(u(k-1) + clip(tau_max z_1, -du_max, du_max), -tau_max,
    tau_max) with z_1 the old plan's second increment, and keeps the plan shifted by one
    block, the last block zero and the first the increment applied."""
    p = MpcParams(Np=8, Nu=3, psi=(1000.0, 1000.0), lam=(1e-4, 1e-4), T_ref=0.0, du_max=(5.0, 5.0),
                  linearisation=engine)  # fmt: skip
    ctrl = MpcController(dyn, 0.01, p, joints=(3, 4))
    q0 = np.zeros(6)
    T = 5 + ctrl.horizon + 1
    ctrl.reset(TrajectoryPoint(np.tile(q0, (T, 1)), np.zeros((T, 6)), np.zeros((T, 6))), q0, np.zeros(6),
               u_prev=np.array([0, 0, 0, 60.0, -60.0, 0]))  # fmt: skip
    mpc = ctrl.mpc
    tau = mpc.tau_max
    old = np.array([0.0, 0.0, 0.5, -0.5, 0.02, -0.03])  # scaled increments of three blocks
    mpc.plan[:] = old
    ctrl.inject_qp_failure({0})
    u = ctrl.compute(0, q0, np.zeros(6))[[3, 4]]
    du = np.clip(tau * old[2:4], -5.0, 5.0)  # 33.5 -> 5, -33.5 -> -5
    expected = np.clip(np.array([60.0, -60.0]) + du, -tau, tau)  # 65 -> 65, -65 -> -65: within 67
    np.testing.assert_allclose(u, expected, rtol=0, atol=1e-12)
    np.testing.assert_allclose(mpc.plan, [*((expected - [60.0, -60.0]) / tau), 0.02, -0.03, 0.0, 0.0], atol=1e-15)
    assert mpc.last_status == INJECTED_FAILURE and mpc.last_solution is None
    mpc.reset_state(np.array([66.0, -66.0]))  # now the torque bound clips, on both sides
    mpc.plan[:] = old
    ctrl.inject_qp_failure({1})
    u = ctrl.compute(1, q0, np.zeros(6))[[3, 4]]
    np.testing.assert_allclose(u, [67.0, -67.0], rtol=0, atol=1e-12)


def test_reference_is_padded_with_its_last_sample(dyn):
    ps = with_overrides(parameter_set("paper"), {"mpc.linearisation": "predicted", "mpc.reference": "desired"})
    mpc = MpcController(dyn, ps.Ts, ps.mpc).mpc  # q_d as given (the random one leaves Table 1)
    rng = np.random.default_rng(3)
    q_d, qd_d = rng.standard_normal((7, 6)), rng.standard_normal((7, 6))
    mpc.set_reference(q_d, qd_d)
    window = mpc.desired_window(5)  # steps 5 .. 5 + Np: two samples, then the last held
    assert window.shape == (mpc.Np + 1, 6)
    np.testing.assert_array_equal(window[:2], q_d[5:7])
    np.testing.assert_array_equal(window[2:], np.tile(q_d[6], (mpc.Np - 1, 1)))
    np.testing.assert_array_equal(mpc.desired_window(50), np.tile(q_d[6], (mpc.Np + 1, 1)))  # beyond: held
    np.testing.assert_array_equal(mpc.desired_window(0)[:7], q_d)


def test_backend_failure_falls_back(dyn, monkeypatch):
    """A step whose every solve reports failure falls back to the shifted previous plan and
    records the solver's status."""
    ctrl, tau0 = _small_case(dyn)
    mpc = ctrl.mpc
    plan = mpc.plan.copy()
    real = DaqpBackend.solve

    def failing(self, f, lower, upper):
        sol = real(self, f, lower, upper)
        return sol._replace(ok=False, status="iteration limit reached")

    monkeypatch.setattr(DaqpBackend, "solve", failing)
    q, qd = np.zeros(6), np.zeros(6)
    q[3], qd[3] = PAPER.q_max[3] - 0.04, 1.0
    tau = ctrl.compute(1, q, qd)
    assert ctrl.stats.qp_fallbacks == 1
    assert ctrl.stats.fallback_reasons == ["iteration limit reached"]
    expected = np.clip(tau0[[3, 4]] + mpc.tau_max * plan[2:4], -mpc.tau_max, mpc.tau_max)
    np.testing.assert_allclose(tau[[3, 4]], expected, rtol=1e-12, atol=1e-9)
    assert mpc.last_solution is None


def test_matrices_refused_by_the_solver_fall_back(model, dyn, monkeypatch):
    """A model at which the backend refuses the new H and A (DAQP: not positive definite to
    its accuracy) is a failed solve, counted as a fallback; the run goes on."""
    ps = with_overrides(parameter_set("paper"), {"mpc.linearisation": "current"})

    def refuse(self, H, A):
        raise ValueError("DAQP update failed with exit flag -1 (is H positive definite?)")

    monkeypatch.setattr(DaqpBackend, "replace_matrices", refuse)
    ctrl = make_controller("mpc", dyn, ps)
    sc = short_scenario("paper", 0.3)
    log = ClosedLoop(model, ctrl, sc.trajectory(), sc.duration).run()
    assert log.t.size == 30 and ctrl.stats.qp_fallbacks > 0
    assert all(r.startswith("setup failed: DAQP update failed") for r in ctrl.stats.fallback_reasons)


# ----------------------------------------------------------------------------- parameters
@pytest.mark.parametrize(
    "change, message",
    [
        ({"psi": (1.0, 2.0)}, r"mpc\.psi must have 6 entries, got 2"),
        ({"psi": (600.0, 0.0, 700.0, 1000.0, 1000.0, 2000.0)}, r"mpc\.psi must be > 0 in every entry"),
        ({"lam": (1e-6, -1e-6, 0.0, 0.0, 0.0, 0.0)}, r"mpc\.lam must be >= 0 in every entry"),
        ({"Nu": 41}, r"mpc\.Nu must be <= mpc\.Np, got Nu=41, Np=40"),
        ({"Np": 0}, r"mpc\.Np must be an integer in \[1, 400\], got 0"),
        ({"Np": 100000}, r"mpc\.Np must be an integer in \[1, 400\], got 100000"),
        ({"Np": 2.5}, r"mpc\.Np must be an integer in \[1, 400\]"),
        ({"T_ref": -1.0}, r"mpc\.T_ref must be a finite number >= 0, got -1.0"),
        ({"violation_tol": float("inf")}, r"mpc\.violation_tol must be a finite number >= 1e-05, got inf"),
        ({"violation_tol": 0.0}, r"mpc\.violation_tol must be a finite number >= 1e-05, got 0.0"),
        ({"solver": "cvx"}, r"mpc\.solver must be one of \['active-set', 'osqp'\]"),
        ({"linearisation": "every"}, r"mpc\.linearisation must be one of \['initial', 'current', 'predicted'\]"),
        ({"soft_limits": "soft"}, r"mpc\.soft_limits must be one of \['exact', 'penalty', 'hard'\]"),
        ({"linearisation_points": 0}, r"mpc\.linearisation_points must be an integer in \[1, 400\]"),
        ({"du_max": 0.0}, r"mpc\.du_max must be > 0"),
    ],
)
def test_bad_parameters_are_rejected(dyn, change, message):
    bad = replace(MpcParams(), **change)
    with pytest.raises(ParameterError, match=message):
        bad.validated(tuple(range(6)))
    with pytest.raises(ParameterError, match=message):
        MpcController(dyn, 0.01, bad)
    ctrl = MpcController(dyn, 0.01, MpcParams())
    engine = ctrl.mpc
    with pytest.raises(ParameterError, match=message):
        ctrl.set_params(bad)
    assert ctrl.mpc is engine  # unchanged


def test_bad_parameters_in_a_parameter_set():
    with pytest.raises(ParameterError, match=r"hybrid\.mpc\.psi must have 3 entries"):
        run("hybrid", "paper", ControllerSet(hybrid=replace(ControllerSet().hybrid, mpc=MpcParams(psi=(1.0,) * 6))))


def test_set_params_between_steps_keeps_the_state(model, dyn):
    ps = parameter_set("paper")
    sc = get_scenario("paper")
    ctrl = MpcController(dyn, ps.Ts, ps.mpc)
    loop = ClosedLoop(model, ctrl, sc.trajectory(), sc.duration)
    loop.step(50)
    u, d = ctrl.mpc.u_prev, ctrl.mpc.d
    ctrl.set_params(replace(ps.mpc, psi=tuple(2 * np.asarray(ps.mpc.psi)), Nu=4, linearisation="current"))
    assert ctrl.mpc.Nu == 4 and isinstance(ctrl.mpc, VaryingModelMpc)
    np.testing.assert_array_equal(ctrl.mpc.u_prev, u)
    np.testing.assert_array_equal(ctrl.mpc.d, d)
    loop.run()
    assert loop.status == "ok" and ctrl.stats.qp_fallbacks == 0
    assert len(ctrl.stats.qp_iterations) == loop.n_steps
    assert np.all(np.abs(loop.log.q[-1] - sc.q_goal)[[0, 1, 3, 4, 5]] < 0.05)


def test_make_controller_builds_the_mpc(dyn):
    ctrl = make_controller("mpc", dyn, parameter_set("paper"))
    assert isinstance(ctrl, MpcController) and isinstance(ctrl, QpController) and ctrl.name == "mpc"
    assert ctrl.horizon == 40 and ctrl.solver_name == "active-set (daqp)"
    assert 1e5 < ctrl.mpc.cond_H < 1e8  # ill-conditioned, hence the active-set default


def test_the_start_outside_the_limits_costs_no_tracking():
    """At the paper's start (joint 4 far outside) the relaxed limits, not a least violation,
    decide the plan: violation_tol does not change the run, joint 2 tracks as well as with
    the fixed penalty, and every joint stays within 1 mrad of its range after entry."""
    base = parameter_set("paper")
    strict = run("mpc", "paper", base).metrics
    loose = run("mpc", "paper", with_overrides(base, {"mpc.violation_tol": 1e-3})).metrics
    penalty = run("mpc", "paper", with_overrides(base, {"mpc.soft_limits": "penalty"})).metrics
    assert loose["rms_error_rad"] == strict["rms_error_rad"]
    assert strict["rms_error_rad"][1] <= 1.1 * penalty["rms_error_rad"][1]
    for m in (strict, loose):
        assert m["qp_fallbacks"] == 0
        assert max(v for v in m["limit_violation_after_entry_rad"] if v is not None) <= 1e-3


def test_fixed_penalty_multipliers_approach_the_penalty_under_pressure(model, dyn):
    """``"penalty"``: where a joint's slack is zero its limit multipliers stay below the
    penalty (exact-penalty theory), and they climb toward it as T_ref shrinks, the margin
    the exact soft limits no longer depend on."""
    base = parameter_set("paper")
    sc = get_scenario("paper")
    ratios = {}
    for T_ref in (1.0, 0.0):
        ps = with_overrides(base, {"mpc.soft_limits": "penalty", "mpc.T_ref": T_ref})
        ctrl = MpcController(dyn, ps.Ts, ps.mpc)
        ClosedLoop(model, ctrl, sc.trajectory(), sc.duration).run()
        ratios[T_ref] = ctrl.diagnostics.max_multiplier_ratio.max()
    assert 0.0 < ratios[1.0] < ratios[0.0] <= 1.0 + 1e-6, ratios


def test_least_violation_from_the_joints_in_play_is_the_full_one(model, dyn):
    """Started from one joint's rows, the stages add the joints whose dropped rows the plan
    breaks, and end at the full stages' answer (the paper's start: joint 4 outside)."""
    ps = with_overrides(parameter_set("paper"), {"mpc.linearisation": "current"})
    ctrl = make_controller("mpc", dyn, ps)
    sc = get_scenario("paper")
    loop = ClosedLoop(model, ctrl, sc.trajectory(), sc.duration)
    loop.step(3)
    qp = ctrl.mpc.step_qp()
    full = solve_least_violation(qp)
    assert full.ok and full.least[3] > 0.1  # joint 4 far outside its range
    keys = []

    class Keys(StageSolvers):
        def solve(self, key, problem):
            keys.append(key)
            return super().solve(key, problem)

    part = solve_least_violation(qp, stages=Keys("active-set"), joints=np.array([3]))
    assert part.ok and part.stage == "least violation"
    np.testing.assert_allclose(part.least, full.least, rtol=0, atol=1e-7)
    np.testing.assert_allclose(part.slack, full.slack, rtol=0, atol=1e-6)
    assert abs(qp.cost(part.z) - qp.cost(full.z)) <= 1e-6 * (1.0 + abs(qp.cost(full.z)))
    assert keys[0] == ("1", 3, 9) and len(keys) > 2  # it started from joint 4 alone (both sides) and had to grow
    grown = [k for k in keys if k[0] == "1"][-1]
    assert 9 in grown[1:] and len(grown) > 3


def test_reset_and_set_params_hand_the_engine_the_whole_reference(dyn):
    """The reference's velocities reach the engine (the joints outside a subset MPC follow
    them in its model), at reset and after set_params; reset records the reference."""
    ps = parameter_set("paper")
    p = MpcParams(Np=8, Nu=3, psi=(1000.0, 1000.0), lam=(1e-4, 1e-4), linearisation="predicted")
    ctrl = MpcController(dyn, ps.Ts, p, joints=(3, 4))
    ref = get_scenario("paper").trajectory()(ps.Ts * np.arange(60))
    assert np.abs(ref.qd).max() > 0.1
    ctrl.reset(ref, ref.q[0], ref.qd[0])
    assert ctrl.ref is ref
    np.testing.assert_array_equal(ctrl.mpc.reference.qd[:60], ref.qd)
    ctrl.set_params(replace(ctrl.params, Np=20))
    np.testing.assert_array_equal(ctrl.mpc.reference.qd[:60], ref.qd)
