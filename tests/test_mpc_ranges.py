"""The controlled joints' ranges (irp6_mj/control/mpc/ranges.py): the projection onto
Table 1 and the record of which joints have entered their range since a run began."""

from __future__ import annotations

import numpy as np

from irp6_mj.control.mpc.ranges import JointRanges


def test_the_projection_is_the_nearest_point_of_the_ranges():
    """P(q) = min(max(q, q_min), q_max) joint by joint, for one state and for rows of
    states; inside the ranges q itself (a new array)."""
    r = JointRanges([-1.0, 0.0, -2.0], [1.0, 0.5, 2.0])
    q = np.array([1.5, -0.25, 0.3])
    np.testing.assert_array_equal(r.project(q), [1.0, 0.0, 0.3])
    rows = np.array([[1.5, -0.25, 0.3], [-3.0, 0.5, 2.5]])
    np.testing.assert_array_equal(r.project(rows), [[1.0, 0.0, 0.3], [-1.0, 0.5, 2.0]])
    inside = np.array([0.2, 0.1, -1.0])
    out = r.project(inside)
    np.testing.assert_array_equal(out, inside)
    assert out is not inside


def test_a_joint_has_entered_once_it_is_inside_at_a_step_until_the_run_restarts():
    """pending: every joint until noted inside its range (the bounds count as inside),
    then not again whatever it does; restart makes every joint pending."""
    r = JointRanges([-1.0, -1.0], [1.0, 1.0])
    assert r.pending.tolist() == [True, True]
    r.note(np.array([1.2, 1.0]))  # joint 2 on its bound: inside
    assert r.pending.tolist() == [True, False]
    r.note(np.array([1.1, 3.0]))  # joint 2 outside again: it has entered
    assert r.pending.tolist() == [True, False]
    r.note(np.array([-0.5, 0.0]))
    assert r.pending.tolist() == [False, False]
    r.note(np.array([5.0, 5.0]))
    assert r.pending.tolist() == [False, False]
    r.restart()
    assert r.pending.tolist() == [True, True]
    r.note(np.array([5.0, 0.0]))
    assert r.pending.tolist() == [True, False]
    r.note(np.array([-1.0, 0.0]))  # joint 1 on its lower bound: inside
    assert r.pending.tolist() == [False, False]


def test_the_record_is_taken_over_joint_by_joint():
    """take_from maps by the arm's joint numbers: a joint both records hold takes the old
    record's entry, a joint the old one did not hold keeps its own."""
    old = JointRanges([-1.0] * 3, [1.0] * 3)
    old.note(np.array([0.0, 2.0, 0.0]))  # arm joints 3, 4, 5: 3 and 5 entered, 4 pending
    new = JointRanges([-1.0] * 4, [1.0] * 4)  # arm joints 2, 3, 4, 5
    new.take_from(old, np.array([2, 3, 4, 5]), np.array([3, 4, 5]))
    assert new.pending.tolist() == [True, False, True, False]
    new.note(np.array([2.0, 2.0, 0.0, 2.0]))  # the per-step check still runs: joint 4 enters
    assert new.pending.tolist() == [True, False, False, False]
