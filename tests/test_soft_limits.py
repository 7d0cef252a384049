"""The soft limits' stages (:mod:`irp6_mj.control.mpc.soft_limits`) on planted QPs small
enough to solve by hand: the stages' answers, multipliers, statuses and hints, and the
relaxed limits. The slack QPs' blocks are pinned in ``tests/test_mpc_slack_qps.py``, the
kept backends of :class:`StageSolvers` in ``tests/test_mpc_stages.py``."""

from __future__ import annotations

from collections.abc import Hashable

import numpy as np
import pytest
from qp_cases import feasible, one_joint, two_joints

from irp6_mj.control.mpc.backends import QpSolution, kkt_residuals
from irp6_mj.control.mpc.condensed import CondensedQp
from irp6_mj.control.mpc.soft_limits import (
    SLACK_TOL,
    VIOLATION_TOL,
    SlackQp,
    StageSolvers,
    bounded_penalty_qp,
    in_play,
    least_violation_qp,
    relaxation,
    relaxed_qp,
    solve_exact,
    solve_least_violation,
    solve_penalty,
    solve_relaxed,
)
from irp6_mj.control.params import MpcParams


class _Recording(StageSolvers):
    """StageSolvers that keeps every (key, solution) it hands back."""

    def __init__(self, solver: str = "active-set", **kw: bool) -> None:
        super().__init__(solver, **kw)
        self.log: list[tuple[Hashable, QpSolution]] = []

    def solve(self, key: Hashable, problem: SlackQp | CondensedQp) -> QpSolution:
        sol = super().solve(key, problem)
        self.log.append((key, sol))
        return sol


def _infeasible(f: float) -> CondensedQp:
    """z >= 1 by the input row but the output z <= 0.5: the least violation is s* = 0.5 (at
    z = 1). With the output row active (z = 0.5 + s) the cost at slack s is 0.5 h (0.5 +
    s)^2 + f (0.5 + s) + p s + q s^2, least at s = -(0.5 h + f + p) / (h + 2 q)."""
    return one_joint(2.0, f, (-2.0, 2.0), (1.0, 2.0), 0.5)


def _f_for_slack(s: float, penalty: float, quadratic: float, h: float = 2.0) -> float:
    """The f of :func:`_infeasible` whose soft optimum lies at slack ``s``."""
    return -(penalty + (h + 2.0 * quadratic) * s + 0.5 * h)


# ----------------------------------------------------------------------------- sides and hints
def test_side_violation_written_out():
    """side_violation: per joint the largest y - q_max (row 0) and q_min - y (row 1) over
    the horizon, floored at 0; output_violation is its larger side."""
    qp = two_joints()
    z = np.array([0.7, -1.3])
    y = qp.A[2:] @ z  # (4,) rows (p, j) p-major
    lo, hi = qp.lower[4:], qp.upper[4:]
    want = np.zeros((2, 2))
    for r in range(4):
        j = r % 2
        want[0, j] = max(want[0, j], y[r] - hi[r])
        want[1, j] = max(want[1, j], lo[r] - y[r])
    got = qp.side_violation(z)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-15)
    big = 5.0 * z / np.abs(qp.A[2:] @ z).max() * 3.0  # far outside on some sides
    np.testing.assert_allclose(qp.side_violation(big).max(axis=0), qp.output_violation(big), rtol=0, atol=1e-15)
    assert qp.side_violation(np.zeros(2)).max() == 0.0  # the bounds straddle zero


def test_stage_hints_grow_for_stage_one_until_cleared():
    """StageSolvers.hints: stage 1 starts from what it needed last time (the start's sides
    and the hint), stage 2 from its last active sides; clear_hints forgets both."""
    qp = two_joints()
    st = _Recording()
    first = solve_least_violation(qp, stages=st, joints=[0])
    ones = [k for k, _ in st.log if (k if isinstance(k, str) else k[0]) == "1"]
    assert ones[0] == ("1", 0, 2)  # joint 0's two sides, flat indices side * n + joint
    h1 = st.hints["1"].copy()
    np.testing.assert_array_equal(h1, _key_sides(ones[-1]))  # what its last solve had
    st.log.clear()
    again = solve_least_violation(qp, stages=st, joints=[1])
    start = h1 | in_play(2, [1])
    assert st.log[0][0] == ("1" if start.all() else ("1", *np.flatnonzero(start.ravel()).tolist()))
    assert (st.hints["1"] >= h1).all()  # it only grows
    np.testing.assert_allclose(again.z, first.z, rtol=0, atol=1e-7)  # the same QP: the same answer from any start
    st.clear_hints()
    assert st.hints == {}


def _key_sides(key: Hashable) -> np.ndarray:
    out = np.zeros(4, dtype=bool)
    out[list(key[1:]) if isinstance(key, tuple) else slice(None)] = True
    return out.reshape(2, 2)


# ----------------------------------------------------------------------------- the stages
def test_solve_exact_feasible_is_the_hard_solution():
    """A feasible hard QP: the hand solution z = 1, zero slack per joint, the backend's
    status, its iterations and multipliers [0, 0, 2] (KKT holds)."""
    qp = feasible()
    rec = _Recording()
    sol = solve_exact(qp, stages=rec)
    assert [k for k, _ in rec.log] == ["0"]
    hard = rec.log[0][1]
    np.testing.assert_allclose(sol.z, [1.0], atol=1e-12)
    assert isinstance(sol.slack, np.ndarray)
    np.testing.assert_array_equal(sol.slack, np.zeros(1))
    assert sol.ok is True and sol.status == "optimal" and sol.stage == "hard"
    assert sol.iterations == hard.iterations >= 1
    np.testing.assert_allclose(sol.lam, [0.0, 0.0, 2.0], atol=1e-12)
    res = kkt_residuals(qp.H, qp.A, qp.f, qp.lower, qp.upper, sol.z, sol.lam)
    assert max(res.values()) < 1e-12, res


def _check_least_violation(sol, qp: CondensedQp, s: float, penalty: float, quadratic: float, tol: float) -> None:
    """The stage-2 answer of :func:`_infeasible` at interior slack ``s``: z = 0.5 + s, and
    only the output upper row active, multiplier -(h z + f) = penalty + 2 quadratic s."""
    np.testing.assert_allclose(sol.z, [0.5 + s], rtol=0, atol=1e-9)
    np.testing.assert_allclose(sol.slack, [s], rtol=0, atol=1e-9)
    assert sol.ok is True and sol.status == "optimal" and sol.stage == "least violation"
    mu = penalty + 2.0 * quadratic * s
    np.testing.assert_allclose(sol.lam, [0.0, 0.0, 0.0, mu, 0.0], rtol=1e-9, atol=1e-9 * mu)
    stage2 = bounded_penalty_qp(qp, np.array([0.5]), penalty, quadratic, tol)
    res = kkt_residuals(stage2.H, stage2.A, stage2.f, stage2.lower, stage2.upper, np.r_[sol.z, sol.slack], sol.lam)
    assert max(res.values()) < 1e-7 * mu, res


def test_solve_exact_defaults_are_the_parameters_defaults():
    """Without penalty or quadratic, stage 2 prices the slack as MpcParams' defaults
    (slack_penalty 1e5, slack_quadratic 1e3): the soft optimum at s = 1 (tolerance 1 leaves
    it interior) comes out at s = 1, through solve_exact and solve_least_violation."""
    p, q = MpcParams.slack_penalty, MpcParams.slack_quadratic
    qp = _infeasible(_f_for_slack(1.0, p, q))
    _check_least_violation(solve_exact(qp, tolerance=1.0), qp, 1.0, p, q, 1.0)
    _check_least_violation(solve_least_violation(qp, tolerance=1.0), qp, 1.0, p, q, 1.0)


@pytest.mark.parametrize(("penalty", "quadratic"), [(50.0, 5.0), (1e4, 0.0)])
def test_solve_exact_passes_its_slack_cost_and_tolerance_on(penalty: float, quadratic: float):
    """solve_exact hands penalty, quadratic and tolerance to stages 1-2: the planted soft
    optimum s = 0.8 (inside s* = 0.5 .. s* + 0.6) is the answer, at every stage that ran."""
    qp = _infeasible(_f_for_slack(0.8, penalty, quadratic))
    rec = _Recording()
    sol = solve_exact(qp, stages=rec, penalty=penalty, quadratic=quadratic, tolerance=0.6)
    hs = max(2.0 * quadratic, 2e-6 * 2.0)  # penalty_qp's slack curvature: at least 2e-6 mean(diag H), H = 2
    s = -(1.0 + qp.f[0] + penalty) / (2.0 + hs)  # the optimum with the Hessian penalty_qp uses
    _check_least_violation(sol, qp, s, penalty, hs / 2.0, 0.6)
    np.testing.assert_allclose(s, 0.8, atol=1e-5)
    assert [k for k, _ in rec.log] == ["0", "1", "2"]
    assert not rec.log[0][1].ok and rec.set_up == 3 and rec.solves == 3
    assert sol.iterations == sum(r.iterations for _, r in rec.log)


def test_tolerance_caps_the_slack():
    """The same planted QP with tolerance 0.1: stage 2 may go only to s* + 0.1 = 0.6."""
    qp = _infeasible(_f_for_slack(0.8, 50.0, 5.0))
    sol = solve_exact(qp, penalty=50.0, quadratic=5.0, tolerance=0.1)
    np.testing.assert_allclose(sol.slack, [0.6], atol=1e-9)
    np.testing.assert_allclose(sol.z, [1.1], atol=1e-9)


def test_least_violation_counts_every_stage_iteration():
    """iterations = those passed in (default none) + stage 1's + stage 2's."""
    qp = _infeasible(_f_for_slack(0.8, 50.0, 5.0))
    for passed in (None, 7):
        rec = _Recording()
        kw = {} if passed is None else {"iterations": passed}
        sol = solve_least_violation(qp, stages=rec, penalty=50.0, quadratic=5.0, tolerance=0.6, **kw)
        assert [k for k, _ in rec.log] == ["1", "2"]
        its = [r.iterations for _, r in rec.log]
        assert min(its) >= 1
        assert sol.iterations == (passed or 0) + sum(its)


def test_failed_stage_one_reports_its_own_solve():
    """Input rows no plan meets (|z| <= 1, z >= 2): stage 1 is infeasible; the answer is
    stage 1's iterate, zero slack, not ok, its status and multipliers, stage "least
    violation", the iterations of both solves that ran."""
    qp = one_joint(2.0, -4.0, (-1.0, 1.0), (2.0, 3.0), 0.5)
    rec = _Recording()
    sol = solve_exact(qp, stages=rec)
    assert [k for k, _ in rec.log] == ["0", "1"]
    first = rec.log[1][1]
    assert not first.ok and first.status == "primal infeasible"
    np.testing.assert_array_equal(sol.z, first.x[:1])
    assert isinstance(sol.slack, np.ndarray)
    np.testing.assert_array_equal(sol.slack, np.zeros(1))
    assert sol.ok is False and sol.status == "primal infeasible" and sol.stage == "least violation"
    assert sol.iterations == rec.log[0][1].iterations + first.iterations
    assert sol.lam is first.lam
    np.testing.assert_array_equal(sol.sides, np.zeros((2, 1)))  # (2, n) like every other answer


def test_solve_penalty_is_the_fixed_penalty_optimum():
    """The fixed penalty (p = 10, q = 5) on the infeasible planted QP: no cap on s, the
    optimum s = 0.8, z = 1.3, output row multiplier p + 2 q s = 18; the default backend,
    cold; on kept stages, one solve."""
    qp = _infeasible(_f_for_slack(0.8, 10.0, 5.0))
    for stages in (None, _Recording()):
        sol = solve_penalty(qp, 10.0, 5.0, stages=stages)
        np.testing.assert_allclose(sol.z, [1.3], atol=1e-9)
        np.testing.assert_allclose(sol.slack, [0.8], atol=1e-9)
        assert sol.ok is True and sol.status == "optimal" and sol.stage == "penalty"
        np.testing.assert_allclose(sol.lam, [0.0, 0.0, 0.0, 18.0, 0.0], atol=1e-9)
        if stages is not None:
            assert stages.solves == 1 and len(stages.log) == 1 and stages.log[0][1].lam is sol.lam
    sol = solve_penalty(qp, 10.0, 5.0)  # the default solver name is a real backend
    assert sol.ok and sol.iterations >= 1


# ----------------------------------------------------------------------------- stop, relax, tolerate
def test_stop_if_kept_ends_after_stage_one_only_when_the_limits_can_be_kept():
    """stop_if_kept: a QP whose limits can be kept ends after stage 1 (one solve), its plan
    and least violation 0; an infeasible one runs both stages as without it. Either way
    ``sides`` is the plan's side_violation and ``slack`` its larger side."""
    st = _Recording()
    qp = feasible()
    sol = solve_least_violation(qp, stages=st, stop_if_kept=True)
    assert [k for k, _ in st.log] == ["1"] and sol.ok and sol.stage == "least violation"
    assert sol.status == "optimal" and sol.lam is st.log[0][1].lam  # stage 1's own
    assert sol.least.max() <= SLACK_TOL
    np.testing.assert_array_equal(sol.z, st.log[0][1].x[:1])
    st.log.clear()
    solve_least_violation(qp, stages=st)
    assert [k for k, _ in st.log] == ["1", "2"]  # by default both stages run
    np.testing.assert_array_equal(sol.sides, qp.side_violation(sol.z))
    np.testing.assert_array_equal(sol.slack, sol.sides.max(axis=0))
    st = _Recording()
    bad = _infeasible(_f_for_slack(0.2, 1e5, 1e3))
    sol = solve_least_violation(bad, stages=st, stop_if_kept=True)
    assert [k for k, _ in st.log] == ["1", "2"] and sol.ok
    np.testing.assert_allclose(sol.least, [0.5], rtol=0, atol=1e-7)
    np.testing.assert_array_equal(sol.sides, bad.side_violation(sol.z))
    np.testing.assert_allclose(sol.sides, [[0.5], [0.0]], rtol=0, atol=1e-5)
    np.testing.assert_array_equal(sol.slack, sol.sides.max(axis=0))


def test_relaxation_is_how_far_each_joint_lies_outside_now():
    """(2, n): row 0 beyond the upper limit, row 1 below the lower one, zero inside."""
    r = relaxation(np.array([2.5, -3.0, 0.0]), np.array([-1.0, -1.0, -1.0]), np.array([2.0, 1.0, 1.0]))
    np.testing.assert_array_equal(r, [[0.5, 0.0, 0.0], [0.0, 2.0, 0.0]])


def test_relaxed_qp_moves_only_the_output_limits_out():
    """The output rows' upper bounds rise by relax[0], their lower bounds fall by relax[1],
    at every step of the horizon; the increment and input rows stay."""
    qp = two_joints()
    relax = np.array([[0.3, 0.0], [0.0, 0.2]])
    r = relaxed_qp(qp, relax)
    out = qp.output_rows
    np.testing.assert_array_equal(r.upper[: out.start], qp.upper[: out.start])
    np.testing.assert_array_equal(r.lower[: out.start], qp.lower[: out.start])
    np.testing.assert_allclose(r.upper[out] - qp.upper[out], np.tile([0.3, 0.0], qp.Np))
    np.testing.assert_allclose(qp.lower[out] - r.lower[out], np.tile([0.0, 0.2], qp.Np))


def test_a_joint_outside_may_stay_but_not_go_further_out():
    """_infeasible: the input row forces z >= 1 past the output limit 0.5. With the joint
    measured 0.7 beyond its limit, the relaxed QP (limit 1.2) is feasible: the plan is its
    optimum, the cost's own (z = 1.2 here, f pulling up), with slack its violation 0.7 of
    the original limit; measured only 0.2 beyond (limit 0.7 < 1), no plan keeps it and the
    least violation runs on the relaxed limit (0.3 beyond it)."""
    qp = _infeasible(-10.0)  # the cost pulls z up: the optimum sits on the relaxed limit
    sol = solve_relaxed(qp, np.array([[0.7], [0.0]]))
    assert sol.ok and sol.stage == "relaxed"
    np.testing.assert_allclose(sol.z, [1.2], atol=1e-9)
    np.testing.assert_allclose(sol.slack, [0.7], atol=1e-9)
    near = solve_relaxed(qp, np.array([[0.2], [0.0]]))
    assert near.ok and near.stage == "least violation"
    np.testing.assert_allclose(near.least, [0.3], atol=1e-6)
    assert solve_exact(qp, relax=np.array([[0.7], [0.0]])).stage == "relaxed"
    assert solve_exact(qp).stage == "least violation"  # nothing measured outside: the least violation


def test_least_violation_starts_from_the_sides_it_is_given_and_counts_its_iterations():
    """solve_least_violation(sides=S) hands the backend stage 1's QP on the sides S alone
    first (the rows least_violation_qp builds for S), and a plan returned after stage 1
    (stop_if_kept) counts the iterations it was given plus that stage's own."""

    class Problems(StageSolvers):
        def __init__(self) -> None:
            super().__init__("active-set")
            self.problems: list[tuple[SlackQp | CondensedQp, QpSolution]] = []

        def solve(self, key: Hashable, problem: SlackQp | CondensedQp) -> QpSolution:
            sol = super().solve(key, problem)
            self.problems.append((problem, sol))
            return sol

    qp = two_joints()
    S = np.array([[True, False], [False, False]])  # joint 1's upper side alone
    st = Problems()
    solve_least_violation(qp, stages=st, sides=S)
    first, expected = st.problems[0][0], least_violation_qp(qp, sides=S)
    assert first.A.shape == expected.A.shape != least_violation_qp(qp).A.shape
    np.testing.assert_array_equal(first.A, expected.A)
    st = Problems()
    sol = solve_least_violation(feasible(), iterations=7, stages=st, stop_if_kept=True)
    assert len(st.problems) == 1 and sol.stage == "least violation"
    assert sol.iterations == 7 + st.problems[0][1].iterations


@pytest.mark.parametrize("tolerance", [VIOLATION_TOL, 1e-3, 0.1])
def test_the_tolerance_is_granted_only_to_a_joint_outside_its_range(tolerance: float):
    """_infeasible with the soft optimum planted at s = 0.8 (the tracking would cross by
    0.8): a joint measured inside its range that must cross (least violation 0.5) is held
    to 0.5 plus at most VIOLATION_TOL at every tolerance; a joint measured 0.2 outside
    (relaxed limit 0.7, least violation 0.3 beyond it, at z = 1) takes the whole
    tolerance on top (its optimum lies further out, at z = 1.47), unless it is not among
    the joints ``granted`` the tolerance (it has been inside its range before): then it is
    held as the joint inside."""
    qp = _infeasible(_f_for_slack(0.8, 50.0, 5.0))
    inside = solve_relaxed(qp, np.zeros((2, 1)), penalty=50.0, quadratic=5.0, tolerance=tolerance)
    assert inside.ok and inside.stage == "least violation"
    np.testing.assert_allclose(inside.z, [1.0 + min(tolerance, VIOLATION_TOL)], atol=1e-9)
    outside = solve_relaxed(qp, np.array([[0.2], [0.0]]), penalty=50.0, quadratic=5.0, tolerance=tolerance)
    assert outside.ok and outside.stage == "least violation"
    np.testing.assert_allclose(outside.z, [1.0 + tolerance], atol=1e-9)
    # granted = False (the engines' tolerance_joints: outside, but inside its range before): held as a joint inside
    held = solve_relaxed(qp, np.array([[0.2], [0.0]]), penalty=50.0, quadratic=5.0, tolerance=tolerance,
                         granted=np.array([False]))  # fmt: skip
    assert held.ok and held.stage == "least violation"
    np.testing.assert_allclose(held.z, [1.0 + min(tolerance, VIOLATION_TOL)], atol=1e-9)


def test_the_default_grant_is_the_joints_outside_not_the_sides():
    """Two uncoupled copies of _infeasible (each z_j >= 1 past its output limit 0.5, the
    soft optimum planted at slack 0.8): joint 0 inside its range, joint 1 0.2 above its
    upper limit (relax = [[0, 0.2], [0, 0]]: its second column, not its first row, is the
    one outside). Without ``granted`` the tolerance 0.1 goes to joint 1 alone: joint 0 is
    held to its least violation 0.5 plus VIOLATION_TOL (z0 = 1 + VIOLATION_TOL); joint 1,
    least violation 0.3 past its relaxed limit 0.7, takes the whole tolerance (its soft
    optimum, slack (60.6 - 50 - 1.4) / 12 = 0.77 past 0.7, lies beyond it): z1 = 1.1."""
    f = _f_for_slack(0.8, 50.0, 5.0)
    qp = CondensedQp(H=2.0 * np.eye(2), f=np.array([f, f]), A=np.vstack([np.eye(2), np.eye(2)]),
                     lower=np.array([-2.0, -2.0, 1.0, 1.0, -10.0, -10.0]),
                     upper=np.array([2.0, 2.0, 2.0, 2.0, 0.5, 0.5]), n=2, Np=1, Nu=1)  # fmt: skip
    sol = solve_relaxed(qp, np.array([[0.0, 0.2], [0.0, 0.0]]), penalty=50.0, quadratic=5.0, tolerance=0.1)
    assert sol.ok and sol.stage == "least violation"
    np.testing.assert_allclose(sol.least, [0.5, 0.3], rtol=0, atol=1e-7)
    np.testing.assert_allclose(sol.z, [1.0 + VIOLATION_TOL, 1.1], rtol=0, atol=1e-9)


def test_the_relaxed_plan_carries_its_status_multipliers_and_planned_violation_per_side():
    """The relaxed stage's solution: the backend's status, a multiplier per row of the
    relaxed QP, and ``sides``, the planned violation of Table 1 per (side, joint), whose
    largest over the sides is its slack; with no joint outside (relax 0) no relaxed QP is
    solved: the least violation's iterations are the whole count, and its plan is
    solve_least_violation's with the same defaults (penalty, quadratic, tolerance)."""
    qp = _infeasible(-10.0)
    sol = solve_relaxed(qp, np.array([[0.7], [0.0]]))
    assert sol.stage == "relaxed" and sol.status == "optimal"
    assert sol.lam is not None and sol.lam.shape == (qp.lower.size,) and np.any(sol.lam != 0.0)
    np.testing.assert_allclose(sol.sides, qp.side_violation(sol.z), rtol=0, atol=1e-12)
    np.testing.assert_allclose(sol.sides.max(axis=0), sol.slack, rtol=0, atol=1e-12)
    direct = solve_least_violation(qp, iterations=0)
    inside = solve_relaxed(qp, np.zeros((2, 1)))
    assert inside.stage == direct.stage == "least violation" and inside.iterations == direct.iterations
    np.testing.assert_array_equal(inside.z, direct.z)
    np.testing.assert_array_equal(inside.least, direct.least)
