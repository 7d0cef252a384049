"""The hard QP on some output rows only (:mod:`irp6_mj.control.mpc.row_sets`): the fixed-model
engine's work-vector layout, the rows and bounds a :class:`RowSetQp` picks from [z; A z]
and the work vector, its solve and the check of the rows it leaves out, and
:func:`solve_on_sides` grown to the full QP's answer, on problems worked out by hand."""

from __future__ import annotations

from collections.abc import Hashable

import numpy as np
import pytest

from irp6_mj.control.mpc.backends import QpSolution
from irp6_mj.control.mpc.condensed import CondensedQp
from irp6_mj.control.mpc.row_sets import FlagRows, RowSetQp, WorkLayout, solve_on_sides
from irp6_mj.control.mpc.slack_qps import SlackQp
from irp6_mj.control.mpc.stages import PRIMAL_TOL, StageSolvers

INF = np.inf
N, NP, NU = 2, 2, 1  # joints, prediction and control horizons of the row-set problems
NUU, NY = N * NU, N * NP
NC = 2 * NUU + NY  # rows [box (nU); inputs (nU); outputs (nY)]


def test_work_layout_sections_follow_each_other_in_the_documented_order():
    """WorkLayout.of(n, nU, nc): the sections u (n), z0 (nU), c - hi (nc), lo - c (nc), the
    disturbance (n), hi - c (nc), then 0, +inf, -inf (one each) start where the previous
    one ends, from 0; size is the sum of their lengths."""
    for n, nU, nc in ((2, 2, 8), (3, 12, 54), (6, 30, 120)):
        o = WorkLayout.of(n, nU, nc)
        names = ("u", "z", "e_hi", "e_lo", "dm", "hi_minus_c", "zero", "inf", "neg_inf")
        lengths = (n, nU, nc, nc, n, nc, 1, 1, 1)
        starts = np.concatenate([[0], np.cumsum(lengths)[:-1]])
        assert [getattr(o, name) for name in names] == starts.tolist()
        assert o.size == sum(lengths)


def _row_set_problem():
    """H (nU, nU), L (nU, nU), ThS (nY, nU), the rows R = [I; L; ThS] of [delta; A delta],
    their bounds lo, hi and values c at z0 (order [box; inputs; outputs]): every row 10-11
    inside its bounds except output row (p, j) = (0, 0) (row 4 of R), 0.1 above its upper
    bound."""
    rng = np.random.default_rng(5)
    H = np.array([[2.0, 0.5], [0.5, 3.0]])
    L = np.array([[1.0, 0.5], [0.0, 1.0]])
    ThS = rng.standard_normal((NY, NUU))
    R = np.vstack([np.eye(NUU), L, ThS])
    c = rng.standard_normal(NC)
    lo, hi = c - 10.0 - rng.random(NC), c + 10.0 + rng.random(NC)  # a different margin on each side
    hi[4] = c[4] - 0.1
    return H, L, ThS, R, lo, hi, c


def _work_vector(o: WorkLayout, lo: np.ndarray, hi: np.ndarray, c: np.ndarray) -> np.ndarray:
    """The work vector as the fixed-model engine's module docstring lays it out: c - hi of
    rows [box; inputs; outputs], lo - c of rows [outputs; box; inputs], hi - c, and the
    constants; NaN in the sections a row set must not read."""
    w = np.full(o.size, np.nan)
    w[o.e_hi : o.e_hi + NC] = c - hi
    w[o.e_lo : o.e_lo + NC] = np.r_[(lo - c)[2 * NUU :], (lo - c)[: 2 * NUU]]
    w[o.hi_minus_c : o.hi_minus_c + NC] = hi - c
    w[o.zero], w[o.inf], w[o.neg_inf] = 0.0, INF, -INF
    return w


def _row_set(sides_bits: int, solver: str = "active-set"):
    H, L, ThS, R, lo, hi, c = _row_set_problem()
    o = WorkLayout.of(N, NUU, NC)
    w = _work_vector(o, lo, hi, c)
    rq = RowSetQp(sides_bits, o, w, H, L, ThS, n=N, Np=NP, Nu=NU, solver=solver)
    return rq, w, H, R, lo, hi, c


UPPER_0, LOWER_1 = 1 << 0, 1 << (1 * N + 1)  # bit side * n + joint: joint 0's upper, joint 1's lower side


def test_row_set_picks_its_rows_and_bounds_from_the_work_vector():
    """Joint 0's upper and joint 1's lower side in play: the rows are [box; inputs; joint 0's
    output rows (p = 0, 1: rows 4, 6 of [z; A z]); joint 1's (rows 5, 7)], bounded above by
    hi - c and below by lo - c of those rows, the open side of each output row infinite."""
    rq, w, *_, lo, hi, c = _row_set(UPPER_0 | LOWER_1)
    rows = [0, 1, 2, 3, 4, 6, 5, 7]
    np.testing.assert_array_equal(rq.full_rows, rows)
    np.testing.assert_array_equal(rq.flag_bits, [UPPER_0, LOWER_1])
    np.testing.assert_array_equal(w[rq.iu], np.r_[(hi - c)[rows[:6]], INF, INF])
    np.testing.assert_array_equal(w[rq.il], np.r_[(lo - c)[rows[:4]], -INF, -INF, (lo - c)[rows[6:]]])
    assert rq.bu.shape == rq.bl.shape == (len(rows),)


@pytest.mark.parametrize(("solver", "tol"), [("active-set", 1e-12), ("osqp", 1e-6)])
def test_row_set_solve_is_the_projection_onto_the_violated_row(solver: str, tol: float):
    """At z0 only output row 4 (joint 0's upper side, p = 0) is violated, by 0.1: the QP
    min 0.5 delta' H delta on the row set's rows has its answer on that row alone, in
    closed form delta = H^-1 a b / (a' H^-1 a), a the row, b = hi - c < 0, multiplier
    -b / (a' H^-1 a) > 0, which full_rows maps to row 4 of [z; A z]. OSQP too, whose set-up
    reads the bounds the row set starts it with (each solve then hands over the step's)."""
    rq, w, H, R, lo, hi, c = _row_set(UPPER_0 | LOWER_1, solver)
    a, b = R[4], (hi - c)[4]
    Hia = np.linalg.solve(H, a)
    delta = Hia * b / (a @ Hia)
    sol = rq.backend.solve(None, w[rq.il], w[rq.iu])
    assert sol.ok
    np.testing.assert_allclose(sol.x, delta, rtol=0, atol=tol)
    full = np.zeros(NC)
    np.add.at(full, rq.full_rows, sol.lam)
    want = np.zeros(NC)
    want[4] = -b / (a @ Hia)
    np.testing.assert_allclose(full, want, rtol=0, atol=tol)


def test_rows_left_out_are_checked_as_their_violation():
    """The output rows of the sides not in play (joint 1's upper, rows 5, 7; joint 0's
    lower, rows 4, 6): ver_M delta + w[ver_idx] is, at any delta, each row's violation
    (c + R delta) - hi on an upper side and lo - (c + R delta) on a lower one, ver_bits
    naming its side."""
    rq, w, H, R, lo, hi, c = _row_set(UPPER_0 | LOWER_1)
    delta = np.array([0.3, -0.7])
    got = sorted(zip(rq.ver_bits.tolist(), (rq.ver_M @ delta + w[rq.ver_idx]).tolist(), strict=True))
    y = c + R @ delta
    upper_1, lower_0 = 1 << 1, 1 << (1 * N + 0)
    want = sorted([(upper_1, y[r] - hi[r]) for r in (5, 7)] + [(lower_0, lo[r] - y[r]) for r in (4, 6)])
    assert [b for b, _ in got] == [b for b, _ in want]
    np.testing.assert_allclose([v for _, v in got], [v for _, v in want], rtol=0, atol=1e-12)


def test_every_side_in_play_leaves_nothing_to_check_and_none_takes_the_inputs_only():
    """Every side in play: each output row twice (its upper, then its lower side) and no row
    left out (the check is None). No side in play: the box and input rows only, and every
    output row checked on both sides."""
    rq, *_ = _row_set((1 << 2 * N) - 1)
    np.testing.assert_array_equal(rq.full_rows, [0, 1, 2, 3, 4, 6, 5, 7, 4, 6, 5, 7])
    assert rq.ver_M is None and rq.ver_idx is None and rq.ver_bits is None
    rq, *_ = _row_set(0)
    np.testing.assert_array_equal(rq.full_rows, [0, 1, 2, 3])
    assert rq.ver_M.shape == (2 * NY, NUU) and sorted(rq.ver_bits.tolist()) == [1] * 2 + [2] * 2 + [4] * 2 + [8] * 2


# ----------------------------------------------------------------------------- solve_on_sides
class _Keys(StageSolvers):
    """StageSolvers that keeps the key and the iterations of every solve."""

    def __init__(self, solver: str = "active-set") -> None:
        super().__init__(solver)
        self.keys: list[Hashable] = []
        self.iterations: list[int] = []

    def solve(self, key: Hashable, problem: SlackQp | CondensedQp) -> QpSolution:
        self.keys.append(key)
        sol = super().solve(key, problem)
        self.iterations.append(sol.iterations)
        return sol


def _decoupled(z0_min: float, y1_max: float) -> CondensedQp:
    """n = 2, Np = Nu = 1: min z0^2 + z1^2 - 4 z0 (unconstrained (2, 0)), |z| <= 5, joint 0's
    input row z0 >= ``z0_min``, its output z0 <= 0.5, joint 1's output z1 <= ``y1_max``."""
    eye = np.eye(2)
    return CondensedQp(H=2.0 * eye, f=np.array([-4.0, 0.0]), A=np.vstack([eye, eye]),
                       lower=np.array([-5.0, -5.0, z0_min, -5.0, -10.0, -10.0]),
                       upper=np.array([5.0, 5.0, 5.0, 5.0, 0.5, y1_max]), n=2, Np=1, Nu=1)  # fmt: skip


def test_solve_on_sides_grows_to_the_full_answer():
    """From no side: the input rows alone give z = (2, 0), which crosses joint 0's upper
    limit 0.5; that side joins and the answer is the hand one, z = (0.5, 0) with multiplier
    -(2 0.5 - 4) = 3 on joint 0's output row (every other row 0), joint 0's upper side
    active; the iterations are both solves'. Started from every side, the same answer in
    one solve."""
    qp = _decoupled(-5.0, 1.0)
    st = _Keys()
    sol, active, its = solve_on_sides(qp, np.zeros((2, 2), dtype=bool), st)
    assert st.keys == [("rows", False, False, False, False), ("rows", True, False, False, False)]
    assert sol.ok and sol.stage == "hard" and its == sol.iterations == sum(st.iterations)
    np.testing.assert_allclose(sol.z, [0.5, 0.0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(sol.lam, [0.0, 0.0, 0.0, 0.0, 3.0, 0.0], rtol=0, atol=1e-12)
    np.testing.assert_array_equal(active, [[True, False], [False, False]])
    st = _Keys()
    again, active, _ = solve_on_sides(qp, np.ones((2, 2), dtype=bool), st)
    assert len(st.keys) == 1
    np.testing.assert_allclose(again.z, sol.z, rtol=0, atol=1e-12)
    np.testing.assert_allclose(again.lam, sol.lam, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(active, [[True, False], [False, False]])


@pytest.mark.parametrize(("y1_max", "joins"), [(-PRIMAL_TOL, False), (-2.0 * PRIMAL_TOL, True)])
def test_a_row_left_out_counts_as_met_up_to_the_primal_tolerance(y1_max: float, joins: bool):
    """Joint 0's sides in play; joint 1's plan is z1 = 0 against its limit ``y1_max`` left
    out: a violation of PRIMAL_TOL exactly counts as met (one solve, z1 = 0), twice that
    brings the side in (z1 on its limit)."""
    qp = _decoupled(-5.0, y1_max)
    st = _Keys()
    sol, _, _ = solve_on_sides(qp, np.array([[True, False], [True, False]]), st)
    assert sol.ok and len(st.keys) == (2 if joins else 1)
    assert sol.z[1] == pytest.approx(y1_max if joins else 0.0, abs=1e-15)


def test_solve_on_sides_infeasible_returns_no_plan_and_the_sides_in_play():
    """Joint 0's input row z0 >= 1 against its output limit 0.5: the input rows alone are
    met (z0 = 2), joint 0's upper side joins and the restricted QP, hence the full one, is
    infeasible: no plan, the sides in play then, the iterations of both solves."""
    qp = _decoupled(1.0, 1.0)
    st = _Keys()
    sol, sides, its = solve_on_sides(qp, np.zeros((2, 2), dtype=bool), st)
    assert sol is None and len(st.keys) == 2 and its == sum(st.iterations)
    np.testing.assert_array_equal(sides, [[True, False], [False, False]])


def test_row_sets_from_shared_flag_rows_are_the_ones_built_alone():
    """The engine builds each flag's rows once (FlagRows) and hands them to every row set:
    for every set of sides, the row set's indices, check rows and flags are those of the row
    set that builds its own, to the bit."""
    H, L, ThS, R, lo, hi, c = _row_set_problem()
    o = WorkLayout.of(N, NUU, NC)
    w = _work_vector(o, lo, hi, c)
    shared = FlagRows(o, ThS, n=N, Np=NP, Nu=NU)
    for sides_bits in range(1 << 2 * N):
        alone = RowSetQp(sides_bits, o, w, H, L, ThS, n=N, Np=NP, Nu=NU, solver="active-set")
        with_shared = RowSetQp(sides_bits, o, w, H, L, ThS, n=N, Np=NP, Nu=NU, solver="active-set", flags=shared)
        for name in ("flag_bits", "iu", "il", "full_rows", "ver_M", "ver_idx", "ver_bits"):
            a, b = getattr(alone, name), getattr(with_shared, name)
            assert (a is None and b is None) or np.array_equal(a, b), (sides_bits, name)
        expected_out = [(b // N, b % N) for b in range(2 * N) if not sides_bits >> b & 1]
        if expected_out:  # the check rows: +-ThS rows of each flag left out, upper sides +, lower -
            rows = [s_ * ThS[p * N + j] for side, j in expected_out for p in range(NP) for s_ in ((1.0, -1.0)[side],)]
            np.testing.assert_array_equal(with_shared.ver_M, np.array(rows))


def test_solve_on_sides_names_the_active_sides_by_the_signs_of_their_multipliers():
    """min |z - (0.8, -0.9)|^2 with joint 0's output z0 <= 0.5 and joint 1's z1 >= -0.5, both
    sides in play: z = (0.5, -0.5), multipliers 2 (0.8 - 0.5) = 0.6 on joint 0's row (upper
    side, positive, below 1) and -2 (0.9 - 0.5) = -0.8 on joint 1's (lower side, negative);
    the active sides are exactly joint 0's upper and joint 1's lower, the plan's slack zero."""
    eye = np.eye(2)
    qp = CondensedQp(H=2.0 * eye, f=np.array([-1.6, 1.8]), A=np.vstack([eye, eye]),
                     lower=np.array([-5.0, -5.0, -5.0, -5.0, -10.0, -0.5]),
                     upper=np.array([5.0, 5.0, 5.0, 5.0, 0.5, 10.0]), n=2, Np=1, Nu=1)  # fmt: skip
    sol, active, _ = solve_on_sides(qp, np.ones((2, 2), dtype=bool), _Keys())
    np.testing.assert_allclose(sol.z, [0.5, -0.5], rtol=0, atol=1e-12)
    np.testing.assert_allclose(sol.lam[4:], [0.6, -0.8], rtol=0, atol=1e-12)
    np.testing.assert_array_equal(active, [[True, False], [False, True]])
    assert active.dtype == bool
    np.testing.assert_array_equal(sol.slack, np.zeros(2))


@pytest.mark.parametrize(("solver", "tol", "status"), [("active-set", 1e-12, "optimal"), ("osqp", 1e-6, "solved")])
def test_a_lower_side_left_out_and_broken_joins_alone_with_its_upper_side_open(solver: str, tol: float, status: str):
    """min |z - (0, -0.9)|^2 with joint 1's output z1 >= -0.5, from no side in play: the
    input rows alone give z1 = -0.9, below the limit left out, so joint 1's lower side
    joins alone (its upper side stays open, +inf, in the restricted QP: a bound OSQP reads
    too) and the answer is the hand one, z = (0, -0.5) with multiplier -2 (0.9 - 0.5) = -0.8
    on joint 1's output row, joint 1's lower side active, the backend's own status (DAQP's "optimal", OSQP's "solved")."""
    eye = np.eye(2)
    qp = CondensedQp(H=2.0 * eye, f=np.array([0.0, 1.8]), A=np.vstack([eye, eye]),
                     lower=np.array([-5.0, -5.0, -5.0, -5.0, -10.0, -0.5]),
                     upper=np.array([5.0, 5.0, 5.0, 5.0, 10.0, 10.0]), n=2, Np=1, Nu=1)  # fmt: skip
    st = _Keys(solver)
    sol, active, _ = solve_on_sides(qp, np.zeros((2, 2), dtype=bool), st)
    assert st.keys == [("rows", False, False, False, False), ("rows", False, False, False, True)]
    assert sol.ok and sol.stage == "hard" and sol.status == status
    np.testing.assert_allclose(sol.z, [0.0, -0.5], rtol=0, atol=tol)
    np.testing.assert_allclose(sol.lam, [0.0, 0.0, 0.0, 0.0, 0.0, -0.8], rtol=0, atol=tol)
    np.testing.assert_array_equal(active, [[False, False], [False, True]])


@pytest.mark.parametrize(("y1_min", "joins"), [(PRIMAL_TOL, False), (2.0 * PRIMAL_TOL, True)])
def test_a_lower_side_left_out_counts_as_met_up_to_the_primal_tolerance(y1_min: float, joins: bool):
    """The lower side's twin of the test above: joint 1's plan z1 = 0 against its lower
    limit ``y1_min`` left out; short of it by PRIMAL_TOL exactly counts as met (one solve,
    z1 = 0), by twice that brings the side in (z1 on its limit)."""
    qp = _decoupled(-5.0, 1.0)
    qp = CondensedQp(H=qp.H, f=qp.f, A=qp.A, lower=np.r_[qp.lower[:5], y1_min], upper=qp.upper, n=2, Np=1, Nu=1)
    st = _Keys()
    sol, _, _ = solve_on_sides(qp, np.array([[True, False], [True, False]]), st)
    assert sol.ok and len(st.keys) == (2 if joins else 1)
    assert sol.z[1] == pytest.approx(y1_min if joins else 0.0, abs=1e-15)
