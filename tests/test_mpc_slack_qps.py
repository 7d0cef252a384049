"""The slack QPs of the soft-limit stages (:mod:`irp6_mj.control.mpc.slack_qps`): their
blocks against a reference written out here, the sides in play and their rows, and each
stage's QP solved against its optimum worked out by hand."""

from __future__ import annotations

import numpy as np
import pytest
from qp_cases import two_joints

from irp6_mj.control.mpc.backends import DaqpBackend
from irp6_mj.control.mpc.condensed import CondensedQp
from irp6_mj.control.mpc.slack_qps import (
    REGULARISATION,
    SLACK_CURVATURE,
    SLACK_TOL,
    SlackQp,
    bounded_penalty_qp,
    in_play,
    least_violation_qp,
    penalty_qp,
    side_rows,
    sided_slack_qp,
)

INF = np.inf


# ----------------------------------------------------------------------------- the blocks
def slack_qp(qp: CondensedQp, E: np.ndarray, H_s: np.ndarray, f_s: np.ndarray, H_z: np.ndarray) -> SlackQp:
    """The reference slack QP on every output row, written out here: ``Y - E s <= q_max``
    and ``Y + E s >= q_min`` (E (nY, m) of zeros and ones; a zero row keeps that row hard)."""
    nU, nY = qp.n * qp.Nu, qp.n * qp.Np
    m = E.shape[1]
    H = np.zeros((nU + m, nU + m))  # blockdiag(H_z, H_s)
    H[:nU, :nU] = H_z
    H[nU:, nU:] = H_s
    A = np.zeros((nU + 2 * nY, nU + m))  # [[inputs, 0], [outputs, -E], [outputs, E]]
    A[:nU, :nU] = qp.A[:nU]
    A[nU : nU + nY, :nU] = A[nU + nY :, :nU] = qp.A[nU:]
    A[nU : nU + nY, nU:] = -E
    A[nU + nY :, nU:] = E
    inf = np.full(nY, np.inf)
    lower = np.concatenate([qp.lower[:nU], np.zeros(m), qp.lower[nU : 2 * nU], -inf, qp.lower[2 * nU :]])
    upper = np.concatenate([qp.upper[:nU], np.full(m, np.inf), qp.upper[nU : 2 * nU], qp.upper[2 * nU :], inf])
    return SlackQp(H=H, f=np.concatenate([qp.f, f_s]), A=A, lower=lower, upper=upper)


def per_joint(qp: CondensedQp) -> np.ndarray:
    """E of one slack per joint, on every output row of that joint, (nY, n)."""
    return np.kron(np.ones((qp.Np, 1)), np.eye(qp.n))


def test_in_play_forms():
    """in_play: every side by default, both sides of ``joints``, or ``sides`` as given
    (a copy, of shape (2, n) only)."""
    np.testing.assert_array_equal(in_play(3), np.ones((2, 3), dtype=bool))
    np.testing.assert_array_equal(in_play(3, [2]), [[False, False, True], [False, False, True]])
    np.testing.assert_array_equal(in_play(3, []), np.zeros((2, 3), dtype=bool))
    mask = np.array([[True, False, False], [False, False, True]])
    got = in_play(3, [0, 1], mask)
    np.testing.assert_array_equal(got, mask)
    got[0, 0] = False
    assert mask[0, 0]
    with pytest.raises(ValueError, match=r"sides must be \(2, n\) = \(2, 3\)"):
        in_play(3, None, np.ones(6, dtype=bool))
    assert in_play(3, None, [[1, 0, 0], [0, 0, 2]]).dtype == bool  # any truth values, as booleans


def test_slack_qps_of_joints_are_those_of_both_their_sides():
    """``joints`` (without ``sides``) keeps both sides of those joints, in every builder."""
    qp = two_joints()
    both = in_play(2, [1])
    for a, b in (
        (least_violation_qp(qp, [1]), least_violation_qp(qp, sides=both)),
        (penalty_qp(qp, 7.0, 2.0, [1]), penalty_qp(qp, 7.0, 2.0, sides=both)),
        (bounded_penalty_qp(qp, np.array([0.3]), 7.0, 2.0, 0.01, [1]),
         bounded_penalty_qp(qp, np.array([0.3]), 7.0, 2.0, 0.01, sides=both)),
    ):  # fmt: skip
        assert a.H.shape == (2 + 1, 2 + 1) and a.A.shape == (2 + 2 * 2, 2 + 1)  # one slack, 2 rows each side
        for x, y in zip(a, b, strict=True):
            np.testing.assert_array_equal(x, y)


def test_sided_slack_qp_of_every_side_is_slack_qp_of_per_joint():
    """With every side in play the sided QP is the reference one of one slack per joint on
    every output row, block for block."""
    qp = two_joints()
    Hs, fs = np.array([[3.0, 0.5], [0.5, 5.0]]), np.array([7.0, 8.0])
    a = sided_slack_qp(qp, np.ones((2, 2), dtype=bool), Hs, fs, qp.H)
    b = slack_qp(qp, per_joint(qp), Hs, fs, qp.H)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)


def test_sided_slack_qp_blocks_written_out():
    """Joint 0's lower side and joint 1's upper side only (flat sides 1 and 2 of (2, 2)):
    x = [z (2); s_0; s_1]; rows [inputs (2); y(p, 1) - s_1 <= q_max (p = 0, 1); y(p, 0)
    + s_0 >= q_min (p = 0, 1)]; and with joint 1 alone, one slack."""
    qp = two_joints()
    S = np.array([[False, True], [True, False]])
    Hs, fs = np.array([[3.0, 0.0], [0.0, 5.0]]), np.array([7.0, 8.0])
    p = sided_slack_qp(qp, S, Hs, fs, np.eye(2))
    Aout = qp.A[2:]  # rows (p, j) = 2 p + j
    A = np.zeros((2 + 4, 4))
    A[:2, :2] = qp.A[:2]
    A[2, :2], A[3, :2] = Aout[1], Aout[3]  # upper rows of joint 1
    A[4, :2], A[5, :2] = Aout[0], Aout[2]  # lower rows of joint 0
    A[2, 3] = A[3, 3] = -1.0
    A[4, 2] = A[5, 2] = 1.0
    np.testing.assert_array_equal(p.A, A)
    np.testing.assert_array_equal(p.H, np.block([[np.eye(2), np.zeros((2, 2))], [np.zeros((2, 2)), Hs]]))
    np.testing.assert_array_equal(p.f, np.r_[qp.f, fs])
    lo, hi = qp.lower, qp.upper
    np.testing.assert_array_equal(p.lower, np.r_[lo[:2], 0.0, 0.0, lo[2:4], -INF, -INF, lo[4], lo[6]])
    np.testing.assert_array_equal(p.upper, np.r_[hi[:2], INF, INF, hi[2:4], hi[5], hi[7], INF, INF])
    r = side_rows(2, 2, S)
    np.testing.assert_array_equal(r.joints, [0, 1])
    np.testing.assert_array_equal(r.slack_of, [0, 1])
    one = sided_slack_qp(qp, np.array([[False, True], [False, False]]), np.eye(1), np.ones(1), np.eye(2))
    assert one.H.shape == (3, 3) and one.A.shape == (2 + 2, 3)
    np.testing.assert_array_equal(one.A[2:, 2], [-1.0, -1.0])
    np.testing.assert_array_equal(side_rows(2, 2, np.array([[False, True], [False, False]])).slack_of, [-1, 0])
    lv = least_violation_qp(qp, sides=S)
    np.testing.assert_array_equal(lv.A, A)
    np.testing.assert_array_equal(lv.f, [0.0, 0.0, 1.0, 1.0])


@pytest.mark.parametrize(
    ("quadratic", "hs"),
    [(3.0, 6.0), (0.5, 1.0), (1e-6, 8e-6), (0.0, 8e-6), (-1.0, 8e-6)],  # floor: 2e-6 mean(diag H) = 8e-6
)
def test_penalty_qp_slack_cost(quadratic: float, hs: float):
    """penalty_qp: slack Hessian 2 quadratic I (so 0.5 s' H_s s = quadratic ||s||^2), and
    at least SLACK_CURVATURE = 2e-6 times mean(diag H) (here 4), so that it stays solvable
    for a quadratic of 0 or near it; linear cost penalty per joint; one slack per joint on
    every output row; the z block is the QP's own."""
    assert SLACK_CURVATURE == 2e-6
    qp = two_joints()
    p = penalty_qp(qp, 123.0, quadratic)
    np.testing.assert_allclose(p.H[2:, 2:], hs * np.eye(2), rtol=1e-12, atol=0)
    np.testing.assert_array_equal(p.H[:2, :2], qp.H)
    np.testing.assert_array_equal(p.f, np.r_[qp.f, 123.0, 123.0])
    np.testing.assert_array_equal(p.A, slack_qp(qp, per_joint(qp), np.eye(2), np.zeros(2), qp.H).A)


def test_bounded_penalty_qp_slack_bounds():
    """Stage 2 bounds each slack by its least violation + tolerance where that violation
    exceeds SLACK_TOL, by SLACK_TOL where it does not (at SLACK_TOL exactly: kept)."""
    qp = CondensedQp(H=np.eye(4), f=np.zeros(4), A=np.zeros((4 + 4, 4)), lower=-np.ones(12), upper=np.ones(12),
                     n=4, Np=1, Nu=1)  # fmt: skip
    s_star = np.array([0.0, SLACK_TOL, 2 * SLACK_TOL, 0.3])
    p = bounded_penalty_qp(qp, s_star, 10.0, 1.0, tolerance=0.01)
    np.testing.assert_array_equal(p.upper[4:8], [SLACK_TOL, SLACK_TOL, 2 * SLACK_TOL + 0.01, 0.31])
    ref = penalty_qp(qp, 10.0, 1.0)
    np.testing.assert_array_equal(np.delete(p.upper, np.s_[4:8]), np.delete(ref.upper, np.s_[4:8]))
    np.testing.assert_array_equal(p.lower, ref.lower)


def test_no_side_in_play_leaves_the_hard_qp_on_the_input_rows():
    """With no side in play there is no slack: x = z, H = H_z, f the QP's, and the rows are
    the inputs alone with their bounds (the box and input rows of the hard QP)."""
    qp = two_joints()
    p = sided_slack_qp(qp, in_play(2, []), np.zeros((0, 0)), np.zeros(0), qp.H)
    np.testing.assert_array_equal(p.H, qp.H)
    np.testing.assert_array_equal(p.f, qp.f)
    np.testing.assert_array_equal(p.A, qp.A[:2])
    np.testing.assert_array_equal(p.lower, qp.lower[:4])
    np.testing.assert_array_equal(p.upper, qp.upper[:4])


def test_side_rows_list_each_sides_rows_p_major_with_their_joint_and_slack():
    """n = 3, Np = 2, upper sides of joints 0 and 2, lower side of joint 1: output row
    (p, j) is p n + j, so the upper rows are 0, 2, 3, 5 (joints 0, 2, 0, 2), the lower rows
    1, 4 (joint 1); every joint has a slack, in order. With joint 2's upper side alone,
    only joint 2 has one (slack 0), the others -1. The arrays are read-only (shared)."""
    r = side_rows(3, 2, np.array([[True, False, True], [False, True, False]]))
    np.testing.assert_array_equal(r.upper, [0, 2, 3, 5])
    np.testing.assert_array_equal(r.upper_joint, [0, 2, 0, 2])
    np.testing.assert_array_equal(r.lower, [1, 4])
    np.testing.assert_array_equal(r.lower_joint, [1, 1])
    np.testing.assert_array_equal(r.slack_of, [0, 1, 2])
    np.testing.assert_array_equal(r.joints, [0, 1, 2])
    one = side_rows(3, 2, np.array([[False, False, True], [False, False, False]]))
    np.testing.assert_array_equal(one.upper, [2, 5])
    assert one.lower.size == 0
    np.testing.assert_array_equal(one.slack_of, [-1, -1, 0])
    np.testing.assert_array_equal(one.joints, [2])
    for a in one:
        with pytest.raises(ValueError, match="read-only"):
            a[...] = 0


def _decoupled(h: float, f: float) -> CondensedQp:
    """n = 2, Np = Nu = 1, H = h I, f = (f, f), |z| <= 5: each joint's input row forces
    z_j >= 1 past its output limit z_j <= 0.5 (least violation 0.5 each)."""
    eye = np.eye(2)
    return CondensedQp(H=h * eye, f=np.array([f, f]), A=np.vstack([eye, eye]),
                       lower=np.array([-5.0, -5.0, 1.0, 1.0, -10.0, -10.0]),
                       upper=np.array([5.0, 5.0, 5.0, 5.0, 0.5, 0.5]), n=2, Np=1, Nu=1)  # fmt: skip


def test_least_violation_qp_is_least_at_the_least_violation():
    """Stage 1's QP (slacks at cost 1 per rad, both blocks regularised by REGULARISATION):
    joint 0 forced to z0 >= 1 past z0 <= 0.5 needs s0 = 0.5, joint 1 (input row free, limit
    1) none; the regularisation puts z at its smallest, so the optimum is z = (1, 0),
    s = (0.5, 0) whatever the tracking cost."""
    eye = np.eye(2)
    qp = CondensedQp(H=np.diag([2.0, 6.0]), f=np.array([-40.0, 30.0]), A=np.vstack([eye, eye]),
                     lower=np.array([-5.0, -5.0, 1.0, -5.0, -10.0, -10.0]),
                     upper=np.array([5.0, 5.0, 5.0, 5.0, 0.5, 1.0]), n=2, Np=1, Nu=1)  # fmt: skip
    p = least_violation_qp(qp)
    np.testing.assert_array_equal(p.H, REGULARISATION * np.eye(4))
    np.testing.assert_array_equal(p.f, [0.0, 0.0, 1.0, 1.0])
    sol = DaqpBackend(p.H, p.A, p.f, p.lower, p.upper).solve(p.f, p.lower, p.upper)
    assert sol.ok
    np.testing.assert_allclose(sol.x, [1.0, 0.0, 0.5, 0.0], rtol=0, atol=1e-9)


def test_bounded_penalty_qp_optimum_is_the_soft_optimum_within_each_slack_bound():
    """Stage 2 with one tolerance per slack, (0.1, 0.6), on :func:`_decoupled` whose soft
    optimum lies at s = 0.8 for each joint (on its output row z = 0.5 + s, the cost
    0.5 h z^2 + f z + p s + q s^2 is least at s = -(0.5 h + f + p) / (h + 2 q)): each slack
    is that optimum clipped to [s*, s* + tolerance], here (0.6, 0.8), z = 0.5 + s."""
    h, p, q = 2.0, 50.0, 5.0
    f = -(p + (h + 2.0 * q) * 0.8 + 0.5 * h)
    qp = _decoupled(h, f)
    s_star, tol = np.array([0.5, 0.5]), np.array([0.1, 0.6])
    problem = bounded_penalty_qp(qp, s_star, p, q, tol)
    np.testing.assert_array_equal(problem.upper[2:4], s_star + tol)
    s_opt = -(0.5 * h + f + p) / (h + 2.0 * q)
    want_s = np.clip(s_opt, s_star, s_star + tol)
    np.testing.assert_allclose(want_s, [0.6, 0.8], rtol=0, atol=1e-12)
    sol = DaqpBackend(problem.H, problem.A, problem.f, problem.lower, problem.upper).solve(
        problem.f, problem.lower, problem.upper
    )
    assert sol.ok
    np.testing.assert_allclose(sol.x, np.r_[0.5 + want_s, want_s], rtol=0, atol=1e-9)
