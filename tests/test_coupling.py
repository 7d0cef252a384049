"""The hybrid's coupling prediction and the MPC's known torque (``hybrid.coupling``)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from irp6_mj.control.coupling import CouplingPredictor
from irp6_mj.control.hybrid import HybridController
from irp6_mj.control.mpc import build_mpc
from irp6_mj.control.mpc.model import KnownTorque
from irp6_mj.control.overrides import with_overrides
from irp6_mj.control.sets import parameter_set
from irp6_mj.errors import ParameterError
from irp6_mj.model.dynamics import MujocoDynamics
from irp6_mj.model.params import PAPER
from irp6_mj.simulation.runner import run
from irp6_mj.simulation.scenarios import get_scenario

WRIST = np.array([3, 4, 5])
ARM = np.array([0, 1, 2])


@pytest.fixture(scope="module")
def dyn(model):
    return MujocoDynamics(model)


def _wrist_mpc(dyn, linearisation: str, **kw):
    ps = parameter_set("paper")
    p = replace(ps.hybrid.mpc, linearisation=linearisation, **kw).validated(tuple(WRIST), "hybrid.mpc")
    mpc = build_mpc(dyn, ps.Ts, p, WRIST, known_torque=True)
    sc = get_scenario("limits")
    ref = sc.trajectory()(ps.Ts * np.arange(200))
    mpc.set_reference(ref.q, ref.qd)
    return mpc


@pytest.mark.parametrize("linearisation", ["initial", "current", "predicted"])
def test_a_constant_known_torque_acts_as_a_disturbance(dyn, linearisation):
    """A known torque c (over the last period and the horizon) predicts what the
    disturbance estimate d + c does: the same plans, to round-off, over two steps (the
    second step's ``"predicted"`` model lies along the first plan's prediction)."""
    rng = np.random.default_rng(3)
    q = get_scenario("limits").q_start + 0.05 * rng.standard_normal(6)
    qd = 0.3 * rng.standard_normal(6)
    u0 = 20.0 * rng.standard_normal(3)
    d0 = 5.0 * rng.standard_normal(3)
    c = 15.0 * rng.standard_normal(3)
    a, b = _wrist_mpc(dyn, linearisation), _wrist_mpc(dyn, linearisation)
    a.reset_state(u0, d=d0)
    b.reset_state(u0, d=d0 + c)
    for k, known in enumerate([KnownTorque(None, np.tile(c, (a.Np, 1))), KnownTorque(c, np.tile(c, (a.Np, 1)))]):
        ua = a.step(k, q, qd, known)
        ub = b.step(k, q, qd)
        np.testing.assert_allclose(ua, ub, rtol=0, atol=1e-9 * PAPER.torque_limit[WRIST].max())
        np.testing.assert_allclose(a.plan, b.plan, rtol=0, atol=1e-9)
        np.testing.assert_allclose(a.d + c, b.d, rtol=0, atol=1e-9)
        q, qd = q + 0.01 * qd, qd + 0.05


def test_the_previous_known_torque_enters_the_disturbance_update(dyn):
    """d <- d + g (M (qd - qd_prev) / Ts - (u_prev + c_prev - b + d)), with the model of the
    previous step (the fixed one here)."""
    mpc = _wrist_mpc(dyn, "initial", disturbance_gain=0.7)
    rng = np.random.default_rng(4)
    q, qd0, qd1 = np.zeros(6), 0.2 * rng.standard_normal(6), 0.2 * rng.standard_normal(6)
    u0, d0, c_prev = 10.0 * rng.standard_normal(3), 3.0 * rng.standard_normal(3), 8.0 * rng.standard_normal(3)
    mpc.reset_state(u0, qd_prev=qd0, d=d0)
    zero = np.zeros((mpc.Np, 3))
    mpc.step(0, q, qd1, KnownTorque(previous=c_prev, horizon=zero))
    terms = dyn(np.zeros(6), np.zeros(6))
    M0 = terms.M[np.ix_(WRIST, WRIST)]
    b0 = (terms.N + terms.G + terms.F)[WRIST]
    Ts = parameter_set("paper").Ts
    expected = d0 + 0.7 * (M0 @ (qd1[WRIST] - qd0[WRIST]) / Ts - (u0 + c_prev - b0 + d0))
    np.testing.assert_allclose(mpc.d, expected, rtol=1e-12, atol=1e-9)


def test_known_torque_shape_is_checked_and_the_fixed_engine_refuses_it(dyn):
    mpc = _wrist_mpc(dyn, "current")
    with pytest.raises(ValueError, match="Np, n"):
        mpc.step(0, np.zeros(6), np.zeros(6), KnownTorque(previous=None, horizon=np.zeros((3, 3))))
    ps = parameter_set("paper")
    fixed = build_mpc(dyn, ps.Ts, ps.hybrid.mpc.validated((3, 4, 5), "hybrid.mpc"), WRIST)
    with pytest.raises(ValueError, match="known_torque=True"):
        fixed.step(0, np.zeros(6), np.zeros(6), KnownTorque(previous=None, horizon=np.zeros((fixed.Np, 3))))


def test_planned_inputs_are_the_last_plan_from_the_next_step(dyn):
    """u(k+1+i) = u(k) + tau_max * sum_{l=1..i+1} z_l (z_0 was applied at k), held beyond Nu."""
    mpc = _wrist_mpc(dyn, "current")
    rng = np.random.default_rng(5)
    mpc.reset_state(10.0 * rng.standard_normal(3))
    mpc.step(0, get_scenario("limits").q_start, np.zeros(6))
    Z = mpc.plan.reshape(mpc.Nu, 3)
    u_k = mpc.u_prev
    expected = np.empty((mpc.Np, 3))
    for i in range(mpc.Np):
        expected[i] = u_k + mpc.tau_max * Z[1 : min(i + 1, mpc.Nu - 1) + 1].sum(axis=0)
    np.testing.assert_allclose(mpc.planned_inputs(), expected, rtol=0, atol=1e-9)


def _rollout(inertia_and_bias, law, q, qd, u_w, Ts: float, Np: int):
    """The whole arm's rollout written out: the PD law clipped to eq. 5, the wrist inputs
    given, qdd = M^-1 (tau - b) by numpy's solve, its ZOH, c_i = -M_wa(x_i) qdd_a(i)."""
    x, v = q.copy(), qd.copy()
    horizon, states = np.empty((Np, 3)), np.empty((Np, 2, 6))
    for i in range(Np):
        M, b = inertia_and_bias(x, v)
        tau = np.zeros(6)
        tau[ARM] = np.clip(law(i, x, v), -PAPER.torque_limit[ARM], PAPER.torque_limit[ARM])
        tau[WRIST] = u_w[i]
        qdd = np.linalg.solve(M, tau - b)
        horizon[i], states[i] = -M[np.ix_(WRIST, ARM)] @ qdd[ARM], [x, v]
        x, v = x + Ts * v + 0.5 * Ts**2 * qdd, v + Ts * qdd
    return horizon, states


class IndefiniteInertia(MujocoDynamics):
    """The arm's model with the last joint's diagonal inertia negated: M is then not
    positive definite (it has no Cholesky factor) but still invertible."""

    def mass_and_bias_into(self, q: np.ndarray, qd: np.ndarray, M: np.ndarray, b: np.ndarray) -> None:
        super().mass_and_bias_into(q, qd, M, b)
        M[-1, -1] = -M[-1, -1]


def test_coupling_rollout_is_the_whole_arm_under_the_pd_law(dyn, model):
    """Against the rollout written out here from the dynamics terms M, N + G + F: the PD law
    clipped to eq. 5, the wrist inputs given, the ZOH of qdd = M^-1 (tau - b), and
    c_i = -M_wa(x_i) qdd_a(i); the previous period's c from the measured velocities. A
    model whose inertia has no Cholesky factor is solved all the same (by LU): the rollout
    written out with that inertia."""
    Ts, Np = 0.01, 12
    pred = CouplingPredictor(dyn, ARM, WRIST, Ts, Np, PAPER.torque_limit)
    rng = np.random.default_rng(6)
    K = 400.0 * rng.standard_normal((3, 12))  # a PD law that saturates some steps

    def law(k: int, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        return K @ np.concatenate([q, qd]) + 5.0 * k

    def terms(x: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        t = dyn(x, v)
        return t.M, t.N + t.G + t.F

    q = 0.3 * rng.standard_normal(6)
    qd = 0.5 * rng.standard_normal(6)
    u_w = 30.0 * rng.standard_normal((Np, 3))
    first = pred.predict(0, q, qd, law, u_w)
    assert first.previous is None
    horizon, states = _rollout(terms, law, q, qd, u_w, Ts, Np)
    np.testing.assert_allclose(first.horizon, horizon, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(first.states, states, rtol=0, atol=1e-12)
    qd2 = qd + 0.1 * rng.standard_normal(6)
    second = pred.predict(1, q, qd2, law, u_w)
    M = dyn(q, qd).M
    np.testing.assert_allclose(second.previous, -M[np.ix_(WRIST, ARM)] @ (qd2[ARM] - qd[ARM]) / Ts, rtol=1e-12)
    pred.reset()
    assert pred.predict(0, q, qd, law, u_w).previous is None

    def indefinite_terms(x: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        M, b = terms(x, v)
        M = M.copy()
        M[-1, -1] = -M[-1, -1]
        return M, b

    with pytest.raises(np.linalg.LinAlgError):
        np.linalg.cholesky(indefinite_terms(q, qd)[0])  # no factor: the predictor must take the LU solve
    lu = CouplingPredictor(IndefiniteInertia(model), ARM, WRIST, Ts, Np, PAPER.torque_limit)
    again = lu.predict(0, q, qd, law, u_w)
    horizon, states = _rollout(indefinite_terms, law, q, qd, u_w, Ts, Np)
    np.testing.assert_allclose(again.horizon, horizon, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(again.states, states, rtol=0, atol=1e-12)


def test_hybrid_hands_the_mpc_the_predicted_coupling(dyn):
    """With coupling "predicted" the wrist's torque is the MPC's step on the known torque of
    the rollout (the PD law and the MPC's planned inputs)."""
    ps = with_overrides(parameter_set("paper"), {"hybrid.coupling": "predicted", "hybrid.mpc.linearisation": "current"})
    hyb = HybridController(dyn, ps.Ts, ps.hybrid)
    twin = _wrist_mpc(dyn, "current")
    pred = CouplingPredictor(dyn, ARM, WRIST, ps.Ts, twin.Np, PAPER.torque_limit)
    sc = get_scenario("limits")
    ref = sc.trajectory()(ps.Ts * np.arange(200))
    hyb.reset(ref, sc.q_start, np.zeros(6))
    twin.reset_state(dyn.gravity(sc.q_start)[WRIST])
    rng = np.random.default_rng(7)
    q, qd = sc.q_start.copy(), np.zeros(6)
    for k in range(3):
        tau = hyb.compute(k, q, qd)
        known = pred.predict(k, q, qd, hyb.pd_torque, twin.planned_inputs())
        np.testing.assert_allclose(tau[WRIST], twin.step(k, q, qd, known), rtol=0, atol=1e-9)
        q, qd = q + 0.01 * rng.standard_normal(6), qd + 0.1 * rng.standard_normal(6)


def test_bad_coupling_is_refused():
    with pytest.raises(ParameterError, match=r"hybrid.coupling must be one of \['estimated', 'predicted'\]"):
        with_overrides(parameter_set("paper"), {"hybrid.coupling": "exact"}).hybrid.validated()


@pytest.mark.parametrize(("linearisation", "T_ref", "psi_scale"), [("current", 0.2, 1.0), ("current", 0.05, 10.0)])
def test_predicted_coupling_keeps_the_wrist_within_table_1(linearisation, T_ref, psi_scale):
    """On ``limits`` (joint 4's goal 71 mrad inside its limit), where the paper's hybrid lets
    the PD joints' coupling push joint 4 through its limit, the predicted coupling keeps
    every wrist joint within Table 1 after entry to 1e-3 rad, with no fallback."""
    ps = parameter_set("paper")
    ov = {"hybrid.coupling": "predicted", "hybrid.mpc.linearisation": linearisation, "hybrid.mpc.T_ref": T_ref,
          "hybrid.mpc.psi": (psi_scale * np.asarray(ps.hybrid.mpc.psi)).tolist()}  # fmt: skip
    m = run("hybrid", "limits", with_overrides(ps, ov)).metrics
    assert m["status"] == "ok" and m["qp_fallbacks"] == 0
    after = m["limit_violation_after_entry_rad"]
    assert max(after[3:]) <= 1e-3, after
