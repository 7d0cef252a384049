"""Hybrid controller of eq. 14: CTC-PD on joints 1-3, MPC on the wrist."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from irp6_mj.control import QpController, make_controller
from irp6_mj.control.hybrid import HybridController
from irp6_mj.control.mpc import INJECTED_FAILURE, MpcController
from irp6_mj.control.params import ControllerSet, HybridParams, MpcParams, PdGains
from irp6_mj.control.sets import parameter_set
from irp6_mj.errors import ParameterError
from irp6_mj.model.dynamics import MujocoDynamics
from irp6_mj.model.params import PAPER
from irp6_mj.simulation.closed_loop import ClosedLoop
from irp6_mj.simulation.runner import run
from irp6_mj.simulation.scenarios import get_scenario

WRIST = [3, 4, 5]
ARM = [0, 1, 2]


@pytest.fixture(scope="module")
def dyn(model):
    return MujocoDynamics(model)


def _after_entry(q: np.ndarray) -> np.ndarray:
    v = np.maximum(PAPER.q_min - q, 0.0) + np.maximum(q - PAPER.q_max, 0.0)
    out = np.zeros(6)
    for j in range(6):
        inside = np.flatnonzero(v[:, j] <= 0.0)
        out[j] = v[inside[0] :, j].max() if inside.size else np.inf
    return out


def test_defaults_are_the_papers():
    hp = parameter_set("paper").hybrid
    assert hp.pd_joints == (0, 1, 2) and hp.mpc_joints() == (3, 4, 5)
    np.testing.assert_array_equal(hp.gains.kp, [1700.0, 1700.0, 20000.0])
    np.testing.assert_array_equal(hp.gains.kv, [48.0, 48.0, 56.0])
    np.testing.assert_array_equal(hp.mpc.psi, [800.0, 700.0, 1000.0])
    np.testing.assert_array_equal(hp.mpc.lam, [100e-6, 200e-6, 500e-6])
    assert (hp.mpc.Np, hp.mpc.Nu, hp.mpc.T_ref) == (40, 6, 1.0)


def test_torque_is_ctc_pd_plus_the_wrist_mpc(dyn):
    """tau[pd] = M0[pd, pd] (kp e + kv e_dot) + (N0 + G0 + F0)[pd]; tau[wrist] is exactly the
    MPC on the wrist's own sub-model."""
    ps = parameter_set("paper")
    hyb = HybridController(dyn, ps.Ts, ps.hybrid)
    mpc = MpcController(dyn, ps.Ts, ps.hybrid.mpc, joints=WRIST)
    sc = get_scenario("paper")
    T = 20 + hyb.horizon + 1
    ref = sc.trajectory()(ps.Ts * np.arange(T))
    rng = np.random.default_rng(1)
    q0 = sc.q_start + 0.01 * rng.standard_normal(6)
    hyb.reset(ref, q0, np.zeros(6))
    mpc.reset(ref, q0, np.zeros(6))
    lin = dyn(np.zeros(6), np.zeros(6))
    M0pd, bias = lin.M[np.ix_(ARM, ARM)], (lin.N + lin.G + lin.F)[ARM]
    kp, kv = np.asarray(ps.hybrid.gains.kp), np.asarray(ps.hybrid.gains.kv)
    for k in range(5):
        q = q0 + 0.02 * rng.standard_normal(6)
        qd = 0.3 * rng.standard_normal(6)
        tau = hyb.compute(k, q, qd)
        expected = M0pd @ (kp * (ref.q[k, ARM] - q[ARM]) + kv * (ref.qd[k, ARM] - qd[ARM])) + bias
        np.testing.assert_allclose(tau[ARM], expected, rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(tau[WRIST], mpc.compute(k, q, qd)[WRIST], rtol=1e-12, atol=1e-9)
    assert hyb.stats.qp_iterations == mpc.stats.qp_iterations


def test_tracks_joints_1_3_closer_than_mpc_and_keeps_the_wrist_inside():
    mpc = run("mpc", "paper")
    hyb = run("hybrid", "paper")
    for r in (mpc, hyb):
        assert r.metrics["status"] == "ok" and r.metrics["qp_fallbacks"] == 0
    e_mpc = np.asarray(mpc.metrics["rms_error_rad"])
    e_hyb = np.asarray(hyb.metrics["rms_error_rad"])
    # With the published kp3 = 20000 joints 2-3 saturate much of the time and
    # joint 2 tracks worse than under MPC, but joints 1-3 together track far closer: the
    # MPC holds joint 3 at its Table 1 limit, short of q_g(3) = -pi/2.
    assert e_hyb[ARM].sum() < 0.5 * e_mpc[ARM].sum()
    assert e_hyb[0] < e_mpc[0] and e_hyb[2] < e_mpc[2]
    # The wrist stays inside Table 1 once joint 4 (starting at -pi) has entered.
    after = _after_entry(hyb.log.q)
    assert np.all(after[WRIST] <= 1e-4), after
    # With kp3 = 2000 every one of joints 1-3 tracks closer than under MPC.
    hp = replace(HybridParams(), gains=PdGains(kp=(1700.0, 1700.0, 2000.0), kv=(48.0, 48.0, 56.0)))
    soft = run("hybrid", "paper", ControllerSet(hybrid=hp))
    e_soft = np.asarray(soft.metrics["rms_error_rad"])
    assert np.all(e_soft[ARM] < e_mpc[ARM]), (e_soft, e_mpc)
    assert np.all(_after_entry(soft.log.q)[WRIST] <= 1e-4)


def test_split_is_a_parameter():
    hp = replace(HybridParams(), pd_joints=(0, 1), gains=PdGains(kp=(1700.0, 1700.0), kv=(48.0, 48.0)),
                 mpc=MpcParams(psi=(700.0, 800.0, 700.0, 1000.0), lam=(30e-6, 100e-6, 200e-6, 500e-6)))  # fmt: skip
    res = run("hybrid", "paper", ControllerSet(hybrid=hp))
    assert res.metrics["status"] == "ok" and res.metrics["qp_fallbacks"] == 0
    # Joint 3 is under MPC now: it ends at its lower limit (its goal -pi/2 lies beyond).
    # On the way it is pushed past it by the PD-driven joint 2 through the coupling its
    # sub-model lacks (the disturbance estimate sees it one step late); the joints whose
    # goal lies inside Table 1 stay inside once they have entered.
    np.testing.assert_allclose(res.log.q_final[2], PAPER.q_min[2], atol=3e-3)
    assert np.all(_after_entry(res.log.q)[WRIST] <= 1e-3)
    assert np.all(np.abs(res.log.tau_cmd[:, 2:]) <= PAPER.torque_limit[2:] + 1e-9)


def test_bad_hybrid_parameters(dyn):
    with pytest.raises(ParameterError, match=r"hybrid\.gains\.kp must have 3 entries"):
        HybridController(dyn, 0.01, replace(HybridParams(), gains=PdGains(kp=(1.0, 2.0), kv=(1.0, 1.0, 1.0))))
    with pytest.raises(ParameterError, match=r"hybrid\.pd_joints must be distinct joint indices"):
        HybridController(dyn, 0.01, replace(HybridParams(), pd_joints=(0, 0, 1)))
    with pytest.raises(ParameterError, match=r"hybrid\.mpc\.lam must be >= 0"):
        HybridController(dyn, 0.01, replace(HybridParams(), mpc=MpcParams(psi=(1.0, 1.0, 1.0), lam=(0.0, -1.0, 0.0))))
    ctrl = HybridController(dyn, 0.01, HybridParams())
    with pytest.raises(ParameterError, match=r"hybrid\.gains\.kv must be >= 0"):
        ctrl.set_gains(PdGains(kp=(1.0, 1.0, 1.0), kv=(1.0, -1.0, 1.0)))
    with pytest.raises(ParameterError, match=r"hybrid\.mpc\.Nu must be <= hybrid\.mpc\.Np"):
        ctrl.set_mpc_params(MpcParams(Np=5, Nu=6, psi=(1.0, 1.0, 1.0), lam=(0.0, 0.0, 0.0)))
    np.testing.assert_array_equal(ctrl.params.gains.kp, [1700.0, 1700.0, 20000.0])  # unchanged


def test_parameter_changes_between_steps(model, dyn):
    ps = parameter_set("paper")
    sc = get_scenario("paper")
    ctrl = HybridController(dyn, ps.Ts, ps.hybrid)
    loop = ClosedLoop(model, ctrl, sc.trajectory(), sc.duration)
    loop.step(60)
    wrist_mpc = ctrl.mpc
    ctrl.set_gains(PdGains(kp=(1700.0, 1700.0, 2000.0), kv=(48.0, 48.0, 56.0)))
    assert ctrl.mpc is wrist_mpc  # the MPC is untouched by a gain change
    np.testing.assert_array_equal(ctrl.params.gains.kp, [1700.0, 1700.0, 2000.0])
    loop.step(60)
    u = ctrl.mpc.u_prev
    ctrl.set_mpc_params(replace(ps.hybrid.mpc, psi=(1600.0, 1400.0, 2000.0)))
    np.testing.assert_array_equal(ctrl.mpc.u_prev, u)
    loop.step(60)
    ctrl.set_params(replace(ctrl.params, pd_joints=(0, 1, 2, 3), gains=PdGains(kp=(1700.0, 1700.0, 2000.0, 1100.0),
                                                                             kv=(48.0, 48.0, 56.0, 22.0)),
                            mpc=MpcParams(psi=(700.0, 1000.0), lam=(100e-6, 500e-6))))  # fmt: skip
    assert tuple(ctrl.mpc.joints) == (4, 5)
    loop.step(120)
    assert loop.status == "ok" and loop.k == 300 and ctrl.stats.qp_fallbacks == 0
    assert len(ctrl.stats.qp_iterations) == 300
    assert np.max(np.abs(loop.log.q[-1] - sc.q_goal)[[0, 1, 3, 4, 5]]) < 0.05


def test_injected_failure_is_counted(model, dyn):
    ps = parameter_set("paper")
    sc = get_scenario("paper")
    ctrl = HybridController(dyn, ps.Ts, ps.hybrid)
    ctrl.inject_qp_failure([10, 11])
    loop = ClosedLoop(model, ctrl, sc.trajectory(), sc.duration)
    loop.run()
    assert loop.status == "ok" and ctrl.stats.qp_fallbacks == 2
    assert ctrl.stats.fallback_reasons == [INJECTED_FAILURE, INJECTED_FAILURE]


def test_make_controller_builds_the_hybrid(dyn):
    ctrl = make_controller("hybrid", dyn, parameter_set("paper"))
    assert isinstance(ctrl, HybridController) and isinstance(ctrl, QpController) and ctrl.name == "hybrid"
    assert ctrl.solver_name == "active-set (daqp)" and ctrl.horizon == 40


def _two_pd_joints(ps: ControllerSet) -> HybridParams:
    """The hybrid with joints 1-2 under PD and 3-6 under the MPC."""
    return replace(ps.hybrid, pd_joints=(0, 1), gains=PdGains(kp=(1700.0, 1700.0), kv=(48.0, 48.0)),
                   mpc=replace(ps.hybrid.mpc, psi=(700.0, 800.0, 700.0, 1000.0), lam=(30e-6, 1e-4, 2e-4, 5e-4)))  # fmt: skip


def test_pd_part_holds_the_last_reference_beyond_its_end(dyn):
    """At steps beyond the sampled reference the PD part tracks its last sample (eq. 14
    with q_d held), exactly as at the last sampled step."""
    ps = parameter_set("paper")
    hyb = HybridController(dyn, ps.Ts, ps.hybrid)
    sc = get_scenario("limits")
    T = 5 + hyb.horizon
    ref = sc.trajectory()(ps.Ts * np.arange(T))
    hyb.reset(ref, sc.q_start, np.zeros(6))
    lin = dyn(np.zeros(6), np.zeros(6))
    M0pd, bias = lin.M[np.ix_(ARM, ARM)], (lin.N + lin.G + lin.F)[ARM]
    kp, kv = np.asarray(ps.hybrid.gains.kp), np.asarray(ps.hybrid.gains.kv)
    q, qd = sc.q_start + 0.01, np.full(6, 0.1)
    expected = M0pd @ (kp * (ref.q[-1, ARM] - q[ARM]) + kv * (ref.qd[-1, ARM] - qd[ARM])) + bias
    for k in (T - 1, T, T + 7):
        np.testing.assert_allclose(hyb.compute(k, q, qd)[ARM], expected, rtol=1e-12, atol=1e-9)


def test_reset_hands_the_previous_torque_to_the_mpc_and_a_new_split(dyn):
    ps = parameter_set("paper")
    hyb = HybridController(dyn, ps.Ts, ps.hybrid)
    sc = get_scenario("limits")
    ref = sc.trajectory()(ps.Ts * np.arange(10 + hyb.horizon))
    u = np.array([10.0, -20.0, 30.0, 4.0, -5.0, 6.0])
    hyb.reset(ref, sc.q_start, np.zeros(6), u_prev=u)
    np.testing.assert_array_equal(hyb.mpc.u_prev, u[list(WRIST)])
    hyb.set_params(_two_pd_joints(ps))
    np.testing.assert_array_equal(hyb.mpc.joints, [2, 3, 4, 5])
    np.testing.assert_array_equal(hyb.mpc.u_prev, u[2:])  # the last total torque, not a gravity hold
    assert hyb.mpc.qd_prev is None  # no step taken yet


def test_a_new_split_mid_run_keeps_the_velocity_estimate(model, dyn):
    ps = parameter_set("paper")
    hyb = HybridController(dyn, ps.Ts, ps.hybrid)
    sc = get_scenario("limits")
    loop = ClosedLoop(model, hyb, sc.trajectory(), 0.3)
    loop.step(10)
    qd_prev = hyb.mpc.qd_prev
    np.testing.assert_array_equal(qd_prev, loop.log.qd[-1])  # the last measurement
    tau = loop.log.tau_cmd[-1].copy()  # the last torque the controller commanded
    hyb.set_params(_two_pd_joints(ps))
    np.testing.assert_array_equal(hyb.mpc.qd_prev, qd_prev)
    np.testing.assert_array_equal(hyb.mpc.u_prev[0], tau[2])  # joint 3 joins from its last PD torque
    np.testing.assert_array_equal(hyb.mpc.u_prev[1:], tau[3:])
    loop.run()
    assert loop.status == "ok"


def test_the_pd_joints_bias_carries_the_joint_springs_torque(tmp_path):
    """The hybrid's PD joints add eq. 7's N0 + G0 + F0 at q0 = 0: on an arm with joint springs
    F(0, 0) = -k q_ref, so the PD joint's torque on the sprung arm exceeds the plain arm's by
    exactly -k q_ref (the two-link arm, CTC-PD on the shoulder, the MPC on the elbow)."""
    from arms import two_link_xml, write

    from irp6_mj.control.defaults import default_parameters
    from irp6_mj.control.reference import TrajectoryPoint
    from irp6_mj.model.robots import load_robot

    k, ref_deg = 30.0, 20.0  # N m/rad, degrees (MJCF)
    sprung = two_link_xml().replace('<joint name="shoulder" axis="0 -1 0"/>',
                                    f'<joint name="shoulder" axis="0 -1 0" stiffness="{k}" springref="{ref_deg}"/>')  # fmt: skip
    assert "springref" in sprung
    q, qd = np.array([0.4, -0.9]), np.array([0.7, -1.3])
    point = TrajectoryPoint(q=np.tile([0.5, -0.6], (60, 1)), qd=np.zeros((60, 2)), qdd=np.zeros((60, 2)))
    tau = {}
    for name, xml in (("plain", two_link_xml()), ("sprung", sprung)):
        robot = load_robot(str(write(tmp_path, f"{name}.xml", xml)))
        dyn = MujocoDynamics(robot.plant, limits=robot.limits)
        ps = default_parameters(robot)
        hyb = HybridController(dyn, ps.Ts, ps.hybrid)
        assert list(ps.hybrid.mpc_joints(2)) == [1]  # CTC-PD on the shoulder alone
        hyb.reset(point, q, qd)
        tau[name] = hyb.compute(0, q, qd)
    np.testing.assert_allclose(tau["sprung"][0] - tau["plain"][0], -k * np.radians(ref_deg), rtol=1e-9, atol=1e-9)
