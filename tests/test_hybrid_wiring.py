"""The hybrid's wiring: the coupling prediction's inputs, the hybrid before and after a
reset, its MPC's view of the PD joints."""

from __future__ import annotations

import numpy as np
import pytest

from irp6_mj.control.coupling import CouplingPredictor
from irp6_mj.control.hybrid import HybridController
from irp6_mj.control.mpc import VaryingModelMpc, build_mpc
from irp6_mj.control.params import HybridParams, MpcParams
from irp6_mj.control.reference import TrajectoryPoint
from irp6_mj.model.dynamics import MujocoDynamics
from irp6_mj.model.params import PAPER

TS = 0.01


@pytest.fixture(scope="module")
def dyn(model) -> MujocoDynamics:
    return MujocoDynamics(model)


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
    mp = list(p.mpc_joints())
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
    mp = list(p.mpc_joints())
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
    mp = list(p.mpc_joints())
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
