"""The varying-model engine's paths and records, the coupling prediction's inputs, the hybrid's wiring."""

from __future__ import annotations

import numpy as np
import pytest
from mpc_reference import free_response_by_hand, record_steps, step_qp_by_hand

from irp6_mj.control.coupling import CouplingPredictor
from irp6_mj.control.hybrid import HybridController
from irp6_mj.control.mpc import INJECTED_FAILURE, VaryingModelMpc, build_mpc
from irp6_mj.control.mpc.condensed import CondensedQp
from irp6_mj.control.mpc.model import SegmentedHorizon
from irp6_mj.control.mpc.soft_limits import PRIMAL_TOL, solve_exact
from irp6_mj.control.mpc.varying import DUAL_TOL
from irp6_mj.control.params import HybridParams, MpcParams
from irp6_mj.control.reference import TrajectoryPoint
from irp6_mj.model.dynamics import MujocoDynamics
from irp6_mj.model.params import PAPER

J = [3, 4]  # wrist joints 4-5
TS = 0.01


@pytest.fixture(scope="module")
def dyn(model) -> MujocoDynamics:
    return MujocoDynamics(model)


def _engine(dyn: MujocoDynamics, mode: str = "current", known_torque: bool = False) -> VaryingModelMpc:
    """A freshly built engine on joints 4-5 (Np = 8, Nu = 3), no reset_state called."""
    p = MpcParams(Np=8, Nu=3, psi=(1000.0, 1000.0), lam=(1e-4, 1e-4), T_ref=0.0, linearisation=mode)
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


def _plant(dyn: MujocoDynamics, q: np.ndarray, qd: np.ndarray, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One period of the arm under tau held (the exact hold of the acceleration at k)."""
    M, b = dyn.mass_and_bias(q, qd)
    qdd = np.linalg.solve(M, tau - b)
    return q + TS * qd + 0.5 * TS**2 * qdd, qd + TS * qdd


def _working_set_kkt(qp: CondensedQp, rows: np.ndarray, sides: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The equality-constrained optimum on ``rows`` at their sides' bounds (KKT system): (z, mu)."""
    nU = qp.H.shape[0]
    C = np.vstack([np.eye(nU), qp.A])[rows]
    b = np.where(sides > 0, qp.upper[rows], qp.lower[rows])
    m = rows.size
    K = np.block([[qp.H, C.T], [C, np.zeros((m, m))]])
    x = np.linalg.solve(K, np.concatenate([-qp.f, b]))
    return x[:nU], x[nU:]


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
    mpc = _engine(dyn)
    q, qd, goal = _approach()
    mpc.set_reference(np.tile(goal, (40, 1)))
    tau = dyn.gravity(q)
    mpc.reset_state(tau[J])
    prev = None  # (rows, sides) of the last hard plan's nonzero multipliers
    taken, runs, steps = [], 0, 20
    for k in range(steps):
        backend, solves = mpc.diagnostics.backend_solves, mpc.stats.qp_solves
        tau[J] = mpc.step(k, q, qd)
        qp, sol = mpc.step_qp(), mpc.last_solution
        expected = False
        if prev is not None and prev[0].size:
            z, mu = _working_set_kkt(qp, *prev)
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


# ----------------------------------------------------------------------------- the coupling prediction
def test_coupling_takes_indices_and_states_of_any_numeric_type(dyn: MujocoDynamics) -> None:
    """Float or list joint indices and int-array states give the same prediction as int indices and floats."""

    def law(k: int, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        return np.array([10.0, -20.0, 5.0]) - 3.0 * q[:3] - 0.5 * qd[:3] + k

    u = np.full((6, 3), 2.0)
    a = CouplingPredictor(dyn, np.array([0, 1, 2]), np.array([3, 4, 5]), TS, 6, PAPER.torque_limit)
    b = CouplingPredictor(dyn, np.array([0.0, 1.0, 2.0]), [3.0, 4.0, 5.0], TS, 6, list(PAPER.torque_limit))
    ka = [a.predict(k, np.zeros(6), np.full(6, float(k)), law, u) for k in range(2)]
    kb = [b.predict(k, np.zeros(6, dtype=int), np.full(6, k), law, u) for k in range(2)]
    for x, y in zip(ka, kb, strict=True):
        np.testing.assert_array_equal(x.horizon, y.horizon)
        np.testing.assert_array_equal(x.states, y.states)
    np.testing.assert_array_equal(ka[1].previous, kb[1].previous)
    assert kb[1].states.dtype == float and np.abs(kb[1].horizon).max() > 0.0


# ----------------------------------------------------------------------------- the hybrid
def _hybrid_params(mode: str, coupling: str = "estimated") -> HybridParams:
    p = HybridParams()
    mpc = MpcParams(Np=8, Nu=3, psi=p.mpc.psi, lam=p.mpc.lam, linearisation=mode)
    return HybridParams(pd_joints=p.pd_joints, gains=p.gains, mpc=mpc, coupling=coupling).validated()


def _moving_reference(T: int = 20) -> TrajectoryPoint:
    """The arm held at 0.3 rad on every joint, the PD joints' desired velocity 1 rad/s."""
    q = np.full((T, 6), 0.3)
    qd = np.zeros((T, 6))
    qd[:, :3] = 1.0
    return TrajectoryPoint(q, qd, np.zeros((T, 6)))


def test_hybrid_before_a_run(dyn: MujocoDynamics) -> None:
    """Before any reset: the PD torque is the bias hold of eq. 14, and a new split starts from zero input."""
    ctrl = HybridController(dyn, TS, HybridParams())
    t0 = dyn(np.zeros(6), np.zeros(6))
    pd = [0, 1, 2]
    kp, kv = np.asarray(ctrl.params.gains.kp), np.asarray(ctrl.params.gains.kv)
    q, qd = np.linspace(-0.3, 0.3, 6), np.linspace(0.5, -0.5, 6)
    M = t0.M[np.ix_(pd, pd)]
    expected = (t0.N + t0.G + t0.F)[pd] - M @ (kp * q[pd] + kv * qd[pd])
    np.testing.assert_allclose(ctrl.pd_torque(0, q, qd), expected, rtol=1e-12, atol=1e-9)
    p = ctrl.params
    ctrl.set_params(HybridParams(pd_joints=(0, 1), gains=type(p.gains)(kp=p.gains.kp[:2], kv=p.gains.kv[:2]),
                                 mpc=MpcParams(psi=(800.0, 700.0, 1000.0, 900.0),
                                               lam=(1e-4, 1e-4, 1e-4, 1e-4))))  # fmt: skip
    np.testing.assert_array_equal(ctrl.mpc.u_prev, np.zeros(4))


def test_hybrid_reset_records_the_reference(dyn: MujocoDynamics) -> None:
    """reset keeps the run's reference (the controller interface's ``ref``)."""
    ctrl = HybridController(dyn, TS, _hybrid_params("current"))
    ref = _moving_reference()
    ctrl.reset(ref, np.full(6, 0.3), np.zeros(6))
    assert ctrl.ref is ref


def _standalone(dyn: MujocoDynamics, p: HybridParams, ref: TrajectoryPoint, u_prev: np.ndarray,
                carried: bool) -> VaryingModelMpc:  # fmt: skip
    """The wrist MPC built here from the same parameters, reference and input (``carried``: rebuilt once)."""
    mp = list(p.mpc_joints)
    mpc = build_mpc(dyn, TS, p.mpc, mp)
    mpc.reset_state(u_prev[mp])
    if carried:
        new = build_mpc(dyn, TS, p.mpc, mp)
        new.carry_state_from(mpc)
        mpc = new
    mpc.set_reference(ref.q, ref.qd)
    return mpc


@pytest.mark.parametrize("rebuilt", [False, True])
def test_hybrid_mpc_predicts_the_pd_joints_from_their_reference(dyn: MujocoDynamics, rebuilt: bool) -> None:
    """With the predicted model, the wrist MPC's torques are a standalone engine's on the same reference."""
    p = _hybrid_params("predicted")
    ctrl = HybridController(dyn, TS, p)
    ref = _moving_reference()
    q, qd = np.full(6, 0.3), np.zeros(6)
    ctrl.reset(ref, q, qd)
    if rebuilt:
        ctrl.set_mpc_params(ctrl.params.mpc)
    u0 = dyn.gravity(q)
    mine = _standalone(dyn, p, ref, u0, rebuilt)
    still = _standalone(dyn, p, TrajectoryPoint(ref.q, np.zeros_like(ref.qd), ref.qdd), u0, rebuilt)
    mp = list(p.mpc_joints)
    for k in range(3):
        tau = ctrl.compute(k, q, qd)
        expected, at_rest = mine.step(k, q, qd), still.step(k, q, qd)
        np.testing.assert_allclose(tau[mp], expected, rtol=0, atol=1e-9, err_msg=f"step {k}")
    assert np.abs(expected - at_rest).max() > 1e-6  # the velocities matter


def test_hybrid_predicted_coupling_with_the_fixed_model(dyn: MujocoDynamics) -> None:
    """Predicted coupling with the fixed model: the wrist MPC takes the known torque, as a standalone engine."""
    p = _hybrid_params("initial", coupling="predicted")
    ctrl = HybridController(dyn, TS, p)
    ref = _moving_reference()
    q, qd = np.full(6, 0.3), np.full(6, 0.1)
    ctrl.reset(ref, q, qd)
    mp = list(p.mpc_joints)
    mine = build_mpc(dyn, TS, p.mpc, mp, known_torque=True)
    mine.reset_state(dyn.gravity(q)[mp])
    mine.set_reference(ref.q, ref.qd)
    pred = CouplingPredictor(dyn, np.array([0, 1, 2]), np.array(mp), TS, p.mpc.Np, PAPER.torque_limit)
    for k in range(2):
        known = pred.predict(k, q, qd, ctrl.pd_torque, mine.planned_inputs())
        expected = mine.step(k, q, qd, known)
        tau = ctrl.compute(k, q, qd)
        np.testing.assert_allclose(tau[mp], expected, rtol=0, atol=1e-9, err_msg=f"step {k}")
    assert np.abs(known.horizon).max() > 0.0
