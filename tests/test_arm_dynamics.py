"""The any-arm Newton-Euler (model.rne_tree): a planar two-link arm against M, C, G written
in closed form here, and MuJoCo's mj_fullM / qfrc_bias on arms of every joint layout."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from arms import MIXED_XML, TWO_LINK, seven_joint_xml, two_link_xml, write

from irp6_mj.model.arm import torque_arm
from irp6_mj.model.arm_check import chain_inertia, cross_check_arm
from irp6_mj.model.dynamics import MujocoDynamics
from irp6_mj.model.rne_tree import ChainDynamics

ROOT = Path(__file__).resolve().parents[1]


def _closed_form(q, qd, p=TWO_LINK):
    """Spong's planar two-link arm (q1 from the horizontal, q2 relative), written out."""
    m1, m2, l1, lc1, lc2, i1, i2, g = (p[k] for k in ("m1", "m2", "l1", "lc1", "lc2", "i1", "i2", "g"))
    c2, s2 = np.cos(q[1]), np.sin(q[1])
    M = np.array([[m1 * lc1**2 + m2 * (l1**2 + lc2**2 + 2 * l1 * lc2 * c2) + i1 + i2, m2 * (lc2**2 + l1 * lc2 * c2) + i2],
                  [m2 * (lc2**2 + l1 * lc2 * c2) + i2, m2 * lc2**2 + i2]])  # fmt: skip
    h = -m2 * l1 * lc2 * s2
    C = np.array([[h * qd[1], h * (qd[0] + qd[1])], [-h * qd[0], 0.0]])
    G = np.array([(m1 * lc1 + m2 * l1) * g * np.cos(q[0]) + m2 * lc2 * g * np.cos(q[0] + q[1]),
                  m2 * lc2 * g * np.cos(q[0] + q[1])])  # fmt: skip
    return M, C, G


@pytest.fixture(scope="module")
def two_link(tmp_path_factory):
    return torque_arm(write(tmp_path_factory.mktemp("two"), "two.xml", two_link_xml()))


def test_two_link_matches_its_closed_form(two_link):
    """M(q), C(q, qd) qd and G(q) of the two-link arm equal the textbook formulas, both as
    the Newton-Euler computes them and as MuJoCo does, at random states."""
    rne, mj = ChainDynamics(chain_inertia(two_link)), MujocoDynamics(two_link.model)
    rng = np.random.default_rng(3)
    for _ in range(20):
        q, qd = rng.uniform(-np.pi, np.pi, 2), rng.uniform(-3, 3, 2)
        M, C, G = _closed_form(q, qd)
        for terms in (rne(q, qd), mj(q, qd)):
            np.testing.assert_allclose(terms.M, M, rtol=1e-12, atol=1e-14)
            np.testing.assert_allclose(terms.N, C @ qd, rtol=1e-12, atol=1e-13)
            np.testing.assert_allclose(terms.G, G, rtol=1e-12, atol=1e-13)


def test_inverse_dynamics_is_m_qdd_plus_bias(two_link):
    """tau = M qdd + N + G + F: the batch and single forms agree with the terms."""
    rne = ChainDynamics(chain_inertia(two_link))
    q, qd, qdd = np.array([0.3, -1.1]), np.array([0.7, 2.0]), np.array([-1.5, 0.4])
    t = rne(q, qd)
    np.testing.assert_allclose(rne.inverse_dynamics(q, qd, qdd), t.M @ qdd + t.N + t.G + t.F, rtol=1e-12)
    batch = rne.rne(q, np.zeros(2), np.eye(2), gravity=False)
    assert batch.shape == (2, 2)
    np.testing.assert_allclose(batch.T, t.M, rtol=1e-12)


@pytest.mark.parametrize("xml", [seven_joint_xml(), MIXED_XML], ids=["seven-joint", "slides-and-two-hinges-in-a-body"])
def test_newton_euler_matches_mujoco(tmp_path, xml):
    """M, N, G agree with mj_fullM and qfrc_bias to 1e-9 relative at random states: a
    seven-joint arm with welded fingers, full inertias, a jointless body mid-chain and an
    actuator armature; and an arm of slides, two hinges in one body, refs and off-axis gravity."""
    arm = torque_arm(write(tmp_path, "arm.xml", xml))
    rows = cross_check_arm(arm, samples=12, seed=1)
    assert [r.term for r in rows] == ["M", "N", "G"]
    assert all(r.ok and r.max_rel <= 1e-9 for r in rows), rows


def test_the_cross_check_can_fail(tmp_path):
    """A chain record with one mass changed disagrees with MuJoCo (the comparison is live)."""
    arm = torque_arm(write(tmp_path, "arm.xml", seven_joint_xml()))
    chain = chain_inertia(arm)
    wrong = ChainDynamics(type(chain)(**{**chain.__dict__, "mass": chain.mass * np.r_[1.0, 1.0, 1.01, np.ones(4)]}))
    q = arm.start
    assert np.max(np.abs(wrong(q, q).G - MujocoDynamics(arm.model)(q, q).G)) > 1e-3


def test_rne_tree_imports_no_mujoco(two_link):
    """The Newton-Euler runs from its plain record alone: MuJoCo is never imported."""
    chain = chain_inertia(two_link)
    fields = {k: (list(v) if isinstance(v, tuple) else np.asarray(v).tolist()) for k, v in chain.__dict__.items()}
    code = ("import sys, numpy as np; from irp6_mj.model.rne_tree import ChainDynamics, ChainInertia; "
            f"f = {fields!r}; c = ChainInertia(**{{k: (tuple(v) if k == 'kinds' else np.array(v)) for k, v in f.items()}}); "
            "ChainDynamics(c)(np.zeros(2), np.ones(2)); "
            "assert 'mujoco' not in sys.modules, sorted(m for m in sys.modules if 'mujoco' in m)")  # fmt: skip
    subprocess.run([sys.executable, "-c", code], check=True, cwd=ROOT)
