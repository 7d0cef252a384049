"""Linear MPC (eq. 8-13): model, QP solution (KKT, independent solves), feasibility from
outside the limits, offset-free tracking, limit compliance, fallbacks, parameter checks."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import scipy.optimize

from irp6_mj.closed_loop import ClosedLoop
from irp6_mj.config import ControllerSet, MpcParams, parameter_set
from irp6_mj.controllers import make_controller
from irp6_mj.controllers.mpc import INJECTED_FAILURE, MpcController, prediction_matrices, zoh
from irp6_mj.controllers.qp import DaqpBackend, OsqpBackend, kkt_residuals
from irp6_mj.dynamics import MujocoDynamics
from irp6_mj.errors import ParameterError
from irp6_mj.params import KEYFRAMES, PAPER
from irp6_mj.runner import run
from irp6_mj.scenarios import get_scenario
from irp6_mj.trajectory import TrajectoryPoint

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


# ----------------------------------------------------------------------------- model
def test_zoh_and_prediction_match_the_double_integrator(dyn):
    M0 = dyn(np.zeros(6), np.zeros(6)).M[np.ix_(WRIST, WRIST)]
    Ts, n = 0.01, 3
    Ad, Bd = zoh(M0, Ts)
    Minv = np.linalg.inv(M0)
    np.testing.assert_allclose(Ad, np.block([[np.eye(n), Ts * np.eye(n)], [np.zeros((n, n)), np.eye(n)]]), atol=1e-14)
    np.testing.assert_allclose(Bd, np.vstack([Ts**2 / 2 * Minv, Ts * Minv]), rtol=1e-12, atol=1e-16)
    Np, Nu = 7, 3
    Phi, Gam, Theta = prediction_matrices(Ad, Bd, Np, Nu)
    rng = np.random.default_rng(0)
    x, u0, du = rng.standard_normal(2 * n), rng.standard_normal(n), rng.standard_normal((Nu, n))
    y, xk, u = [], x.copy(), u0.copy()
    for p in range(Np):
        if p < Nu:
            u = u + du[p]
        xk = Ad @ xk + Bd @ u
        y.append(xk[:n])
    np.testing.assert_allclose(Phi @ x + Gam @ u0 + Theta @ du.ravel(), np.concatenate(y), rtol=1e-12, atol=1e-14)


# ----------------------------------------------------------------------------- the QP
def test_solution_satisfies_kkt_and_matches_independent_solves(dyn):
    ctrl, tau = _small_case(dyn)
    assert ctrl.stats.qp_solves == 1 and ctrl.stats.qp_fallbacks == 0
    qp, x = ctrl.core.full_qp(), ctrl.core.last_x
    H, A, f, lo, hi = qp["H"], qp["A"], qp["f"], qp["lower"], qp["upper"]
    n = H.shape[0]
    C = np.vstack([np.eye(n), A])
    Cx = C @ x
    tight = (np.abs(Cx - hi) < 1e-8) | (np.abs(Cx - lo) < 1e-8)
    nU = ctrl.core.nU
    assert tight[:nU].any(), "no increment bound active"
    assert tight[n : n + nU].any(), "no input bound active"
    assert tight[n + nU :].any(), "no output bound active"
    # A cold DAQP solve of the whole QP (every row, no shift, no warm start).
    cold = DaqpBackend(H, A, f, lo, hi).solve(f, lo, hi)
    assert cold.ok
    np.testing.assert_allclose(x, cold.x, atol=1e-9, rtol=0)
    # The KKT conditions hold at the controller's answer with the cold multipliers.
    res = kkt_residuals(H, A, f, lo, hi, x, cold.lam)
    scale = np.abs(H).max()
    assert res["stationarity"] < 1e-9 * scale and res["primal"] < 1e-9
    assert res["dual"] == 0.0 and res["complementarity"] < 1e-9 * scale
    # An independent interior-point solve (scipy).
    obj = lambda v: 0.5 * v @ H @ v + f @ v  # noqa: E731
    ref = scipy.optimize.minimize(
        obj, np.zeros(n), jac=lambda v: H @ v + f, hess=lambda v: H, method="trust-constr",
        constraints=[scipy.optimize.LinearConstraint(C, lo, hi)], options={"gtol": 1e-12, "xtol": 1e-14, "maxiter": 5000},
    )  # fmt: skip
    assert ref.success
    np.testing.assert_allclose(x, ref.x, atol=1e-7, rtol=0)
    assert obj(x) <= obj(ref.x) + 1e-9 * abs(obj(ref.x))
    # The applied torque is the first increment of the solution, within eq. 5.
    core = ctrl.core
    u_prev = dyn.gravity(np.r_[np.zeros(3), PAPER.q_max[3] - 0.05, 0.0, 0.0])[[3, 4]]
    np.testing.assert_allclose(tau[[3, 4]], u_prev + core.tau * x[:2], rtol=1e-12, atol=1e-9)
    assert np.all(np.abs(tau) <= PAPER.torque_limit)


def test_osqp_backend_agrees_where_it_converges(dyn):
    """OSQP is not the default (it often stops at its iteration limit, NOTES 23); where it
    reports success its answer is near the exact one, to its (loose, on this ill-conditioned
    QP) accuracy: here about 3e-3 of the torque limit."""
    ref_ctrl, ref_tau = _small_case(dyn)
    ctrl, tau = _small_case(dyn, "osqp")
    assert ctrl.solver_name == "osqp" and ref_ctrl.solver_name == "active-set (daqp)"
    if ctrl.stats.qp_fallbacks == 0:
        np.testing.assert_allclose(ctrl.core.last_x, ref_ctrl.core.last_x, atol=1e-2)
    qp = ref_ctrl.core.full_qp()
    sol = OsqpBackend(qp["H"], qp["A"], qp["f"], qp["lower"], qp["upper"]).solve(qp["f"], qp["lower"], qp["upper"])
    assert sol.status  # a status text is always reported
    if sol.ok:
        np.testing.assert_allclose(sol.x, ref_ctrl.core.last_x, atol=1e-2)


def test_closed_loop_solutions_are_the_full_qp_solutions(model, dyn):
    """Skipped steps and row-set solves equal a cold solve of the complete QP."""
    ps = parameter_set("paper")
    ctrl = MpcController(dyn, ps.Ts, ps.mpc)
    sc = get_scenario("limits")
    loop = ClosedLoop(model, ctrl, sc.trajectory(), sc.duration)
    checked = {"skip": 0, "solve": 0}
    while not loop.done:
        loop.step()
        k = loop.k - 1
        if k % 3:
            continue
        qp = ctrl.core.full_qp()
        H, A, f, lo, hi = qp["H"], qp["A"], qp["f"], qp["lower"], qp["upper"]
        cold = DaqpBackend(H, A, f, lo, hi).solve(f, lo, hi)
        assert cold.ok
        if loop.log.qp_iterations[k] == 0:
            x = np.concatenate([ctrl.core._wz, np.zeros(6)])  # the unconstrained optimum
            checked["skip"] += 1
        else:
            x = ctrl.core.last_x
            checked["solve"] += 1
        np.testing.assert_allclose(x, cold.x, atol=1e-8, rtol=0, err_msg=f"step {k}")
    assert checked["skip"] > 5 and checked["solve"] > 5, checked


def test_feasible_from_outside_the_limits(dyn):
    """The paper's start has q4 = -pi, outside [-pi/2, pi/2]: the soft bounds keep the QP
    feasible, the slack takes the violation, the solver succeeds."""
    ps = parameter_set("paper")
    ctrl = MpcController(dyn, ps.Ts, ps.mpc, diagnostics=True)
    q0 = KEYFRAMES["q_int"]
    assert q0[3] < PAPER.q_min[3]
    T = 10 + ctrl.horizon + 1
    ref = get_scenario("paper").trajectory()(ps.Ts * np.arange(T))
    ctrl.reset(ref, q0, np.zeros(6))
    tau = ctrl.compute(0, q0, np.zeros(6))
    assert ctrl.stats.qp_solves == 1 and ctrl.stats.qp_fallbacks == 0
    assert ctrl.core.last_status == "optimal"
    s = ctrl.core.last_x[ctrl.core.nU :]
    assert s[3] > 1.5 and np.all(s[[0, 1, 2, 4, 5]] == 0.0)
    assert np.all(np.abs(tau) <= PAPER.torque_limit)
    assert tau[3] > 0  # pushes joint 4 back toward its limits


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
    assert np.all(its >= 0) and np.any(its > 0)
    assert np.all(np.abs(res.log.tau_cmd[:, list(WRIST)]) <= PAPER.torque_limit[list(WRIST)] + 1e-9)


def test_mpc_respects_torque_and_increment_bounds():
    log = run("mpc", "paper").log
    assert np.all(np.abs(log.tau_cmd) <= PAPER.torque_limit * (1 + 1e-12))
    assert np.all(np.abs(np.diff(log.tau_cmd, axis=0)) <= PAPER.torque_limit * (1 + 1e-9))


def test_offset_free_tracking_ends_at_the_goal():
    """With the disturbance estimate the MPC settles on every goal inside Table 1 (the
    paper's q_g(3) = -pi/2 lies outside: joint 3 stays at its limit instead)."""
    sc = replace(get_scenario("paper"), name="paper-long", duration=8.0)
    res = run("mpc", sc)
    inside = (sc.q_goal >= PAPER.q_min) & (sc.q_goal <= PAPER.q_max)
    np.testing.assert_array_equal(inside, [True, True, False, True, True, True])
    final = np.abs(sc.q_goal - res.log.q_final)
    assert np.all(final[inside] < 1e-3), final
    np.testing.assert_allclose(res.log.q_final[2], PAPER.q_min[2], atol=1e-4)
    # Without the estimate the linear model's constant gravity leaves an offset.
    off = run("mpc", sc, ControllerSet(mpc=MpcParams(disturbance_gain=0.0)))
    assert np.max(np.abs(sc.q_goal - off.log.q_final)[inside]) > 10 * np.max(final[inside])


def test_mpc_keeps_the_limits_once_reachable():
    """Paper scenario: joint 4 starts outside; once inside, no joint leaves Table 1 by more
    than model-mismatch round-off (the soft bounds' penalty is exact, NOTES 24)."""
    res = run("mpc", "paper")
    after = _after_entry(res.log.q)
    assert np.all(after[list(WRIST)] <= 1e-4), after
    assert np.all(after <= 1e-4), after
    assert res.metrics["limit_violation_max_rad"][3] == pytest.approx(np.pi / 2, abs=1e-9)  # the start


def test_slack_penalty_exceeds_the_multipliers(model, dyn):
    ps = parameter_set("paper")
    for scenario in ("paper", "limits"):
        sc = get_scenario(scenario)
        ctrl = MpcController(dyn, ps.Ts, ps.mpc, diagnostics=True)
        ClosedLoop(model, ctrl, sc.trajectory(), sc.duration).run()
        ratio = ctrl.diagnostics.max_multiplier_ratio
        assert np.all(ratio < 1.0), (scenario, ratio)


def test_injected_failure_is_counted_and_the_run_continues(model, dyn):
    ps = parameter_set("paper")
    sc = get_scenario("paper")
    base = MpcController(dyn, ps.Ts, ps.mpc)
    log0 = ClosedLoop(model, base, sc.trajectory(), sc.duration).run()
    ctrl = MpcController(dyn, ps.Ts, ps.mpc)
    ctrl.inject_qp_failure({40, 41, 42})
    loop = ClosedLoop(model, ctrl, sc.trajectory(), sc.duration)
    log = loop.run()
    assert loop.status == "ok" and log.t.size == log0.t.size
    assert ctrl.stats.qp_fallbacks == 3
    assert ctrl.stats.fallback_reasons == [INJECTED_FAILURE] * 3
    np.testing.assert_array_equal(log.tau_cmd[:40], log0.tau_cmd[:40])
    assert not np.array_equal(log.tau_cmd[40:43], log0.tau_cmd[40:43])
    # The fallback replays the shifted previous plan within the bounds.
    assert np.all(np.abs(log.tau_cmd) <= PAPER.torque_limit * (1 + 1e-12))
    assert np.all(log.qp_iterations[40:43] == 0)
    assert np.max(np.abs(log.q[-1] - log0.q[-1])) < 0.05


def test_backend_failure_falls_back(dyn):
    """A solve that reports failure (here: DAQP limited to one iteration) falls back to
    the shifted previous plan and records the solver's status."""
    ctrl, tau0 = _small_case(dyn)
    core = ctrl.core
    plan = core._plan.copy()
    build = core._build_row_qp

    def limited(mask):
        rq = build(mask)
        rq.backend._model.settings = {"iter_limit": 1}
        return rq

    core._build_row_qp = limited
    core._rowqps.clear()
    q, qd = np.zeros(6), np.zeros(6)
    q[3], qd[3] = PAPER.q_max[3] - 0.04, 1.0
    tau = ctrl.compute(1, q, qd)
    assert ctrl.stats.qp_fallbacks == 1 and ctrl.stats.qp_solves == 2
    assert ctrl.stats.fallback_reasons == ["iteration limit reached"]
    # The second planned increment of the previous solve, applied to the previous input.
    expected = np.clip(tau0[[3, 4]] + core.tau * plan[2:4], -core.tau, core.tau)
    np.testing.assert_allclose(tau[[3, 4]], expected, rtol=1e-12, atol=1e-9)
    assert core.last_x is None


# ----------------------------------------------------------------------------- parameters
@pytest.mark.parametrize(
    "change, message",
    [
        ({"psi": (1.0, 2.0)}, r"mpc\.psi must have 6 entries, got 2"),
        ({"psi": (600.0, 0.0, 700.0, 1000.0, 1000.0, 2000.0)}, r"mpc\.psi must be > 0 in every entry"),
        ({"lam": (1e-6, -1e-6, 0.0, 0.0, 0.0, 0.0)}, r"mpc\.lam must be >= 0 in every entry"),
        ({"Nu": 41}, r"mpc\.Nu must be <= mpc\.Np, got Nu=41, Np=40"),
        ({"Np": 0}, r"mpc\.Np must be an integer >= 1, got 0"),
        ({"Np": 2.5}, r"mpc\.Np must be an integer >= 1"),
        ({"T_ref": -1.0}, r"mpc\.T_ref must be a number in \[0\.0, inf\]"),
        ({"solver": "cvx"}, r"mpc\.solver must be 'osqp' or 'active-set'"),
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
    core = ctrl.core
    with pytest.raises(ParameterError, match=message):
        ctrl.set_params(bad)
    assert ctrl.core is core  # unchanged


def test_bad_parameters_in_a_parameter_set():
    with pytest.raises(ParameterError, match=r"hybrid\.mpc\.psi must have 3 entries"):
        run("hybrid", "paper", ControllerSet(hybrid=replace(ControllerSet().hybrid, mpc=MpcParams(psi=(1.0,) * 6))))


def test_set_params_between_steps_keeps_the_state(model, dyn):
    ps = parameter_set("paper")
    sc = get_scenario("paper")
    ctrl = MpcController(dyn, ps.Ts, ps.mpc)
    loop = ClosedLoop(model, ctrl, sc.trajectory(), sc.duration)
    loop.step(50)
    u, d = ctrl.core.u_prev, ctrl.core.d
    ctrl.set_params(replace(ps.mpc, psi=tuple(2 * np.asarray(ps.mpc.psi)), Nu=4))
    assert ctrl.core.Nu == 4
    np.testing.assert_array_equal(ctrl.core.u_prev, u)
    np.testing.assert_array_equal(ctrl.core.d, d)
    loop.step(250)
    assert loop.status == "ok" and ctrl.stats.qp_fallbacks == 0
    assert len(ctrl.stats.qp_iterations) == 300
    assert np.all(np.abs(loop.log.q[-1] - sc.q_goal)[[0, 1, 3, 4, 5]] < 0.05)


def test_make_controller_builds_the_mpc(dyn):
    ctrl = make_controller("mpc", dyn, parameter_set("paper"))
    assert isinstance(ctrl, MpcController) and ctrl.name == "mpc" and ctrl.uses_qp
    assert ctrl.horizon == 40 and ctrl.solver_name == "active-set (daqp)"
    assert 1e5 < ctrl.core.cond_H < 1e8  # NOTES 23: ill-conditioned, hence the active-set default
