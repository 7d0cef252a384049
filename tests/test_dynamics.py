"""Dynamics terms from MuJoCo against the independent Newton-Euler model, and their math."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from irp6_mj.cli import main
from irp6_mj.errors import StateError
from irp6_mj.model.check import cross_check
from irp6_mj.model.dynamics import MujocoDynamics
from irp6_mj.model.mjcf import load_model
from irp6_mj.model.params import PAPER
from irp6_mj.model.rne import AnalyticDynamics


@pytest.fixture()
def dyn(model):  # per test: each test is then seen to build one (mutation testing)
    return MujocoDynamics(model)


def _states(n: int, seed: int):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        yield rng.uniform(-np.pi, np.pi, 6), rng.uniform(-3, 3, 6)


def test_cross_check_agrees_to_1e9():
    rows = cross_check(samples=300, seed=3)
    assert [r.term for r in rows] == ["M", "N", "G", "F"]
    for r in rows:
        assert r.ok and r.max_rel < 1e-9, r


def test_check_dynamics_cli(capsys):
    assert main(["check-dynamics", "--samples", "50", "--seed", "1"]) == 0
    out = capsys.readouterr().out
    assert "agree to 1e-09" in out and out.count(" ok") == 4


def test_mass_matrix_symmetric_positive_definite(dyn):
    for q, qd in _states(50, 0):
        M = dyn(q, qd).M
        np.testing.assert_allclose(M, M.T, atol=1e-12)
        assert np.min(np.linalg.eigvalsh(M)) > 0.5 * np.min(PAPER.armature)


@pytest.fixture(scope="module")
def energy_model():
    m = load_model()
    m.opt.enableflags |= mujoco.mjtEnableBit.mjENBL_ENERGY
    return m


def test_gravity_is_gradient_of_potential(energy_model, dyn):
    d = mujoco.MjData(energy_model)

    def potential(q):
        d.qpos[:] = q
        mujoco.mj_forward(energy_model, d)
        return d.energy[0]

    for q, _ in _states(10, 1):
        h = 1e-6
        grad = np.array([(potential(q + h * e) - potential(q - h * e)) / (2 * h) for e in np.eye(6)])
        np.testing.assert_allclose(dyn.gravity(q), grad, atol=1e-6, rtol=1e-7)


def test_mass_matrix_is_kinetic_energy_hessian(energy_model, dyn):
    d = mujoco.MjData(energy_model)
    for q, qd in _states(10, 2):
        d.qpos[:], d.qvel[:] = q, qd
        mujoco.mj_forward(energy_model, d)
        np.testing.assert_allclose(d.energy[1], 0.5 * qd @ dyn(q, qd).M @ qd, rtol=1e-10)


def test_coriolis_is_quadratic_in_velocity_and_friction_linear(dyn):
    for q, qd in _states(10, 4):
        t1, t2 = dyn(q, qd), dyn(q, 2 * qd)
        np.testing.assert_allclose(t2.N, 4 * t1.N, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(t1.F, PAPER.viscous * qd, rtol=1e-12)
        np.testing.assert_allclose(t2.G, t1.G, rtol=1e-12)


def test_coriolis_matches_mass_matrix_derivative(dyn):
    # N(q, qd) = Mdot qd - 1/2 d/dq (qd' M qd), both from finite differences of M.
    for q, qd in _states(5, 5):
        h = 1e-6
        Mdot = (dyn(q + h * qd, qd).M - dyn(q - h * qd, qd).M) / (2 * h)
        dT = np.array([(qd @ dyn(q + h * e, qd).M @ qd - qd @ dyn(q - h * e, qd).M @ qd) / (2 * h) for e in np.eye(6)])
        np.testing.assert_allclose(dyn(q, qd).N, Mdot @ qd - 0.5 * dT, atol=1e-5)


def test_inverse_dynamics_matches_mujoco_forward(model):
    an = AnalyticDynamics()
    d = mujoco.MjData(model)
    rng = np.random.default_rng(6)
    for q, qd in _states(10, 6):
        tau = rng.uniform(-50, 50, 6)
        d.qpos[:], d.qvel[:], d.qfrc_applied[:] = q, qd, tau
        mujoco.mj_forward(model, d)
        np.testing.assert_allclose(an.inverse_dynamics(q, qd, d.qacc), tau, atol=1e-8)


def test_scratch_data_leaves_simulation_untouched(model, dyn):
    d = mujoco.MjData(model)
    d.qpos[:] = [0.1, 0.2, 0.3, 0.4, 0.5, 0.6]
    mujoco.mj_forward(model, d)
    before = (d.qpos.copy(), d.qvel.copy(), d.qfrc_bias.copy())
    dyn(np.ones(6), np.ones(6))
    for a, b in zip(before, (d.qpos, d.qvel, d.qfrc_bias), strict=True):
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize(
    ("q", "qd", "message"),
    [
        (np.zeros(5), np.zeros(6), r"q must have shape \(6,\), got shape \(5,\)"),
        (np.zeros(6), np.zeros(7), r"qd must have shape \(6,\)"),
        (np.array([0, 0, np.nan, 0, 0, 0]), np.zeros(6), "q must be finite"),
        (np.zeros(6), np.array([0, np.inf, 0, 0, 0, 0]), "qd must be finite"),
        ("abc", np.zeros(6), "q must be a sequence of 6 numbers"),
    ],
)
def test_bad_states_are_rejected(dyn, q, qd, message):
    with pytest.raises(StateError, match=message):
        dyn(q, qd)
    with pytest.raises(StateError, match=message):
        dyn.mass_and_bias(q, qd)
    with pytest.raises(StateError, match=message):
        AnalyticDynamics()(q, qd)


def test_mass_and_bias_are_the_terms_of_eq_1(dyn):
    """M and b = N + G + F in one pass equal the analytic model's (and MuJoCo's separate terms)."""
    an = AnalyticDynamics()
    for q, qd in _states(8, 3):
        M, b = dyn.mass_and_bias(q, qd)
        t = an(q, qd)
        np.testing.assert_allclose(M, t.M, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(b, t.N + t.G + t.F, rtol=1e-9, atol=1e-8)
    fast = MujocoDynamics(dyn.model, validate=False)
    M, b = fast.mass_and_bias(q, qd)
    np.testing.assert_allclose(b, an(q, qd).N + an(q, qd).G + an(q, qd).F, rtol=1e-9, atol=1e-8)
    M_s, b_s = np.zeros((3, 6, 6)), np.zeros((3, 6))  # into views of larger arrays
    fast.mass_and_bias_into(q, qd, M_s[1], b_s[1])
    np.testing.assert_array_equal(M_s[1], M)
    np.testing.assert_array_equal(b_s[1], b)
    assert not M_s[[0, 2]].any() and not b_s[[0, 2]].any()
