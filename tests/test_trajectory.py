"""Polynomial trajectories: boundary conditions, continuity, derivatives."""

from __future__ import annotations

import numpy as np
import pytest

from irp6_mj.errors import ParameterError
from irp6_mj.model.params import KEYFRAMES
from irp6_mj.simulation.trajectory import KINDS, JointTrajectory

Q0, QG = KEYFRAMES["q_int"], KEYFRAMES["q_g"]


@pytest.mark.parametrize("kind", KINDS)
def test_boundary_conditions(kind):
    tr = JointTrajectory(Q0, QG, 1.5, kind)
    start, end = tr(0.0), tr(1.5)
    np.testing.assert_allclose(start.q, Q0, atol=1e-12)
    np.testing.assert_allclose(end.q, QG, atol=1e-12)
    np.testing.assert_allclose(start.qd, 0, atol=1e-12)
    np.testing.assert_allclose(end.qd, 0, atol=1e-12)
    if kind != "cubic":  # quintic and septic also start and end at zero acceleration
        eps = 1e-9
        np.testing.assert_allclose(tr(eps).qdd, 0, atol=1e-6)
        np.testing.assert_allclose(tr(1.5 - eps).qdd, 0, atol=1e-6)
    after = tr(np.array([1.5, 2.0, 10.0]))
    np.testing.assert_allclose(after.q, np.tile(QG, (3, 1)), atol=1e-12)
    np.testing.assert_allclose(after.qd, 0)
    np.testing.assert_allclose(after.qdd, 0)


@pytest.mark.parametrize("t_f", [1.0, 2.5])
@pytest.mark.parametrize("kind", KINDS)
def test_derivatives_match_finite_differences(kind, t_f):
    tr = JointTrajectory(Q0, QG, t_f, kind)
    t = np.linspace(0.01, 0.99, 37) * t_f
    h = 1e-6
    np.testing.assert_allclose(tr(t).qd, (tr(t + h).q - tr(t - h).q) / (2 * h), atol=1e-6)
    np.testing.assert_allclose(tr(t).qdd, (tr(t + h).qd - tr(t - h).qd) / (2 * h), atol=1e-5)


@pytest.mark.parametrize("kind", KINDS)
def test_continuity(kind):
    tr = JointTrajectory(Q0, QG, 1.0, kind)
    t = np.linspace(-0.5, 1.5, 4001)
    p = tr(t)
    dt = t[1] - t[0]
    assert np.max(np.abs(np.diff(p.q, axis=0))) < 10 * dt
    assert np.max(np.abs(np.diff(p.qd, axis=0))) < 100 * dt


def test_quintic_is_jtraj_midpoint():
    # jtraj's quintic passes the midpoint at t_f / 2 with peak speed 15/8 * delta / t_f.
    tr = JointTrajectory(Q0, QG, 2.0)
    np.testing.assert_allclose(tr(1.0).q, (Q0 + QG) / 2, atol=1e-12)
    np.testing.assert_allclose(tr(1.0).qd, 15 / 8 * (QG - Q0) / 2.0, atol=1e-12)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"t_f": 0.0}, "t_f must be a positive duration"),
        ({"t_f": -1.0}, "t_f must be a positive duration"),
        ({"kind": "linear"}, "unknown trajectory kind 'linear'"),
        ({"q_goal": np.zeros(3)}, r"q_goal must have shape \(6,\)"),
    ],
)
def test_bad_trajectories(kwargs, message):
    args = {"q_start": Q0, "q_goal": QG, "t_f": 1.0, "kind": "quintic"} | kwargs
    with pytest.raises(ParameterError if "q_goal" not in kwargs else Exception, match=message):
        JointTrajectory(**args)


def test_at_rest_outside_the_move():
    """The cubic's acceleration jumps at the ends of the move; at t = 0 and t_f the arm is
    at rest (zero acceleration), just inside it the jump shows."""
    tr = JointTrajectory(Q0, QG, 2.0, "cubic")
    np.testing.assert_array_equal(tr(0.0).qdd, 0.0)
    np.testing.assert_allclose(tr(1e-9).qdd, 6 * (QG - Q0) / 2.0**2, rtol=1e-6)


def test_endpoints_are_stored_as_float_vectors():
    tr = JointTrajectory(list(Q0), tuple(QG), 1.0)
    assert isinstance(tr.q_start, np.ndarray) and tr.q_start.dtype == float
    assert isinstance(tr.q_goal, np.ndarray) and tr.q_goal.dtype == float
    from irp6_mj.errors import StateError

    with pytest.raises(StateError, match=r"q_goal must have shape \(5,\)"):  # one entry per joint of the start
        JointTrajectory(np.zeros(5), QG, 1.0)
    with pytest.raises(StateError, match=r"q_start must have shape \(2,\)"):
        JointTrajectory(np.zeros((2, 2)), QG, 1.0)
    with pytest.raises(StateError, match="q_goal must be finite"):
        JointTrajectory(Q0, np.full(6, np.nan), 1.0)


def test_any_number_of_joints_from_one_and_a_scalar_is_not_a_vector():
    """A move of one joint is a trajectory like any other (shapes (T, 1)); no joint at all is
    refused in one line, and a bare number is not taken for a one-joint vector."""
    from irp6_mj.errors import StateError

    tr = JointTrajectory([0.5], [1.5], 2.0)
    pt = tr(np.array([0.0, 1.0, 3.0]))
    assert pt.q.shape == pt.qd.shape == pt.qdd.shape == (3, 1)
    np.testing.assert_allclose(pt.q[:, 0], [0.5, 1.0, 1.5], atol=1e-12)  # the quintic's midpoint is halfway
    with pytest.raises(ParameterError, match="^q_start must hold one position per joint, got none$"):
        JointTrajectory([], [], 1.0)
    with pytest.raises(StateError, match=r"q_start must have shape \(1,\), got shape \(\)"):
        JointTrajectory(0.5, 1.5, 1.0)
