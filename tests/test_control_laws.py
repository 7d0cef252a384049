"""Each PD control law against its equation at random states, with the dynamics terms
computed independently (the analytic Newton-Euler of irp6_mj.model.rne, not MuJoCo)."""

from __future__ import annotations

import numpy as np
import pytest
from arms import two_link_xml, write

from irp6_mj.control.computed_torque import ComputedTorqueController
from irp6_mj.control.ctc_pd import CtcPdController
from irp6_mj.control.params import PdGains
from irp6_mj.control.reference import TrajectoryPoint
from irp6_mj.control.sets import parameter_set
from irp6_mj.model.dynamics import MujocoDynamics
from irp6_mj.model.rne import AnalyticDynamics
from irp6_mj.model.robots import load_robot


@pytest.fixture()
def dyn(model):
    return MujocoDynamics(model)


@pytest.fixture(scope="module")
def analytic():
    return AnalyticDynamics()


def _random_reference(rng: np.random.Generator, K: int) -> TrajectoryPoint:
    return TrajectoryPoint(rng.uniform(-2, 2, (K, 6)), rng.uniform(-1, 1, (K, 6)), rng.uniform(-3, 3, (K, 6)))


def _gains(rng: np.random.Generator) -> PdGains:
    return PdGains(kp=rng.uniform(100, 2000, 6), kv=rng.uniform(5, 60, 6))


def test_ctc_pd_is_eq_7(dyn, analytic):
    """tau = M(q0) (Kp e + Kv e_dot) + N(q0, 0) + F(q0, 0) + G(q0), q0 = 0, no feed-forward."""
    rng = np.random.default_rng(7)
    terms0 = analytic(np.zeros(6), np.zeros(6))
    assert np.abs(terms0.G).max() > 10.0  # gravity loads joints 2-3 at q0: the term matters
    for _ in range(3):
        gains = _gains(rng)
        ctrl = CtcPdController(dyn, 0.01, gains)
        assert ctrl.Ts == 0.01 and ctrl.name == "ctc-pd"
        ref = _random_reference(rng, 5)
        ctrl.reset(ref, ref.q[0], ref.qd[0])
        for k in range(5):
            q, qd = rng.uniform(-2, 2, 6), rng.uniform(-2, 2, 6)
            e, ed = ref.q[k] - q, ref.qd[k] - qd
            expected = terms0.M @ (gains.kp * e + gains.kv * ed) + terms0.N + terms0.F + terms0.G
            np.testing.assert_allclose(ctrl.compute(k, q, qd), expected, rtol=1e-9, atol=1e-9)


def test_computed_torque_is_its_equation(dyn, analytic):
    """tau = M(q) (qdd_d + Kp e + Kv e_dot) + N(q, qd) + G(q) + F(q, qd)."""
    rng = np.random.default_rng(8)
    gains = _gains(rng)
    ctrl = ComputedTorqueController(dyn, 0.01, gains)
    ref = _random_reference(rng, 6)
    ctrl.reset(ref, ref.q[0], ref.qd[0])
    for k in range(6):
        q, qd = rng.uniform(-2, 2, 6), rng.uniform(-3, 3, 6)
        t = analytic(q, qd)
        assert np.abs(t.N).max() > 1.0  # Coriolis and centrifugal torques are not negligible here
        e, ed = ref.q[k] - q, ref.qd[k] - qd
        expected = t.M @ (ref.qdd[k] + gains.kp * e + gains.kv * ed) + t.N + t.G + t.F
        np.testing.assert_allclose(ctrl.compute(k, q, qd), expected, rtol=1e-9, atol=1e-8)


def test_computed_torque_inverts_the_dynamics(dyn, analytic):
    """With zero error the command is the inverse dynamics of the desired acceleration."""
    rng = np.random.default_rng(9)
    ctrl = ComputedTorqueController(dyn, 0.01, parameter_set("paper").computed_torque)
    ref = _random_reference(rng, 3)
    ctrl.reset(ref, ref.q[0], ref.qd[0])
    for k in range(3):
        tau = ctrl.compute(k, ref.q[k], ref.qd[k])
        np.testing.assert_allclose(tau, analytic.inverse_dynamics(ref.q[k], ref.qd[k], ref.qdd[k]), rtol=1e-9,
                                   atol=1e-8)  # fmt: skip


def test_the_f_term_of_both_laws_is_the_joint_springs_torque(tmp_path):
    """On an arm with joint springs F(q, 0) = k (q - q_ref) is not zero at rest: eq. 7 adds
    F(q0 = 0, 0) = -k q_ref, computed torque F(q, qd) = k (q - q_ref), each with its sign
    (the two-link arm with and without springs on both joints: M, N, G cancel out)."""
    k, ref_deg = np.array([30.0, 12.0]), np.array([20.0, -35.0])  # MJCF angles in degrees
    sprung = two_link_xml()
    for joint, kj, rj in zip(("shoulder", "elbow"), k, ref_deg, strict=True):
        sprung = sprung.replace(f'<joint name="{joint}" axis="0 -1 0"/>',
                                f'<joint name="{joint}" axis="0 -1 0" stiffness="{kj}" springref="{rj}"/>')  # fmt: skip
    assert sprung.count("springref") == 2
    q_ref = np.radians(ref_deg)
    q, qd = np.array([0.4, -0.9]), np.array([0.7, -1.3])
    point = TrajectoryPoint(q=np.array([[0.5, -0.6]]), qd=np.array([[0.2, 0.1]]), qdd=np.array([[1.5, -2.0]]))
    gains = PdGains(kp=(90.0, 160.0), kv=(19.0, 25.0))
    tau = {}
    for name, xml in (("plain", two_link_xml()), ("sprung", sprung)):
        robot = load_robot(str(write(tmp_path, f"{name}.xml", xml)))
        dyn = MujocoDynamics(robot.plant, limits=robot.limits)
        for cls in (CtcPdController, ComputedTorqueController):
            ctrl = cls(dyn, 0.01, gains)
            ctrl.reset(point, q, qd)
            tau[name, cls] = ctrl.compute(0, q, qd)
    assert np.abs(k * q_ref).max() > 10.0  # N m at rest: the term matters
    np.testing.assert_allclose(tau["sprung", CtcPdController] - tau["plain", CtcPdController], k * (0.0 - q_ref),
                               rtol=1e-9, atol=1e-9)  # fmt: skip
    np.testing.assert_allclose(tau["sprung", ComputedTorqueController] - tau["plain", ComputedTorqueController],
                               k * (q - q_ref), rtol=1e-9, atol=1e-9)  # fmt: skip
