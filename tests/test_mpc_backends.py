"""The QP backends (:mod:`irp6_mj.control.mpc.backends`) on QPs small enough to solve by
hand: each backend's answer and multipliers, DAQP's warm start and statuses, the solver
registry and :func:`make_backend`, and the KKT residuals of hand-made candidates.
``tests/test_osqp_backend.py`` compares the OSQP backend with DAQP's."""

from __future__ import annotations

import importlib
from types import SimpleNamespace

import numpy as np
import pytest

from irp6_mj.control.mpc.backends import (
    BACKENDS,
    DaqpBackend,
    OsqpBackend,
    QpSolution,
    available_solvers,
    kkt_residuals,
    make_backend,
    solver_label,
)

INF = np.inf


def _hand_qp():
    """min x0^2 + 2 x1^2 - 4 x0 - 4 x1 (unconstrained optimum (2, 1)) with x0 <= 1 and the
    row x0 + x1 >= 2.5. By hand both bind: x = (1, 1.5), where H x + f = (-2, 2), so the
    row's multiplier is -2 (a lower bound) and x0's is 2 - (-2) = 4 (an upper bound)."""
    H, f = np.diag([2.0, 4.0]), np.array([-4.0, -4.0])
    A = np.array([[1.0, 1.0]])
    lower, upper = np.array([-INF, -10.0, 2.5]), np.array([1.0, 10.0, INF])
    return H, A, f, lower, upper


X_HAND, LAM_HAND = np.array([1.0, 1.5]), np.array([4.0, 0.0, -2.0])


@pytest.mark.parametrize("solver", sorted(BACKENDS))
def test_each_backend_solves_the_hand_qp_with_its_multipliers(solver: str):
    """Every registered backend, built by name, returns the hand optimum x = (1, 1.5) and
    the multipliers (4, 0, -2) of the module's sign convention (> 0 at an upper bound,
    < 0 at a lower one), reported ok."""
    H, A, f, lo, hi = _hand_qp()
    sol = make_backend(solver, H, A, f, lo, hi).solve(f, lo, hi)
    assert sol.ok and sol.iterations >= 1
    np.testing.assert_allclose(sol.x, X_HAND, rtol=0, atol=1e-7)
    np.testing.assert_allclose(sol.lam, LAM_HAND, rtol=0, atol=1e-6)


def test_daqp_meets_the_kkt_conditions_written_out_here():
    """On a random QP with several bounds active, DAQP's (x, lam) satisfy, as computed
    here: H x + f + x-part of lam + A' (row part of lam) = 0; every bound kept; a positive
    multiplier only on a row at its upper bound, a negative one only at its lower bound."""
    rng = np.random.default_rng(0)
    n, m = 5, 4
    B = rng.standard_normal((n, n))
    H = B @ B.T + 0.5 * np.eye(n)
    A = rng.standard_normal((m, n))
    f = 5.0 * rng.standard_normal(n)
    lo = np.r_[np.full(n, -0.3), -0.5, -INF, -0.2, -1.0]
    hi = np.r_[np.full(n, 0.3), 0.5, 0.1, INF, 1.0]
    sol = DaqpBackend(H, A, f, lo, hi).solve(f, lo, hi)
    assert sol.ok
    x, lam = sol.x, sol.lam
    r = np.concatenate([x, A @ x])
    np.testing.assert_allclose(H @ x + f + lam[:n] + A.T @ lam[n:], 0.0, rtol=0, atol=1e-9)
    assert np.all(r <= hi + 1e-9) and np.all(r >= lo - 1e-9)
    at_hi, at_lo = np.abs(r - hi) <= 1e-9, np.abs(r - lo) <= 1e-9
    assert np.all(lam[~at_hi] <= 1e-12) and np.all(lam[~at_lo] >= -1e-12)
    assert np.count_nonzero(lam) >= 2  # the bounds matter: the unconstrained optimum is cut off


def test_daqp_keeps_its_working_set_and_f_between_solves():
    """A second solve whose active set is the first's costs DAQP one iteration (a fresh
    backend takes more); ``f = None`` keeps the last f handed over. With f + (0.1, 0) the
    hand optimum stays x = (1, 1.5) and x0's multiplier drops to 4 - 0.1 = 3.9."""
    H, A, f, lo, hi = _hand_qp()
    b = DaqpBackend(H, A, f, lo, hi)
    first = b.solve(f, lo, hi)
    f2 = f + np.array([0.1, 0.0])
    again = b.solve(f2, lo, hi)
    assert first.iterations > 1 and again.iterations == 1
    np.testing.assert_allclose(again.x, X_HAND, rtol=0, atol=1e-12)
    np.testing.assert_allclose(again.lam, [3.9, 0.0, -2.0], rtol=0, atol=1e-12)
    kept = b.solve(None, lo, hi)
    np.testing.assert_allclose(kept.lam, [3.9, 0.0, -2.0], rtol=0, atol=1e-12)


def test_daqp_replace_matrices_solves_the_new_problem():
    """After replace_matrices(H = 4 I) the answer is that QP's: x = (1, 1.5) still, where
    H x + f = (0, 2), so the multipliers become (2, 0, -2)."""
    H, A, f, lo, hi = _hand_qp()
    b = DaqpBackend(H, A, f, lo, hi)
    b.solve(f, lo, hi)
    b.replace_matrices(4.0 * np.eye(2), A)
    sol = b.solve(f, lo, hi)
    assert sol.ok
    np.testing.assert_allclose(sol.x, X_HAND, rtol=0, atol=1e-12)
    np.testing.assert_allclose(sol.lam, [2.0, 0.0, -2.0], rtol=0, atol=1e-12)


def test_daqp_failures_are_reported_not_raised():
    """An infeasible QP (|x| <= 1 but x0 + x1 >= 5) and a solve stopped at its iteration
    limit come back not ok, with DAQP's reason in words."""
    H, A, f, lo, hi = _hand_qp()
    lo_bad, hi_bad = np.array([-1.0, -1.0, 5.0]), np.array([1.0, 1.0, INF])
    sol = DaqpBackend(H, A, f, lo_bad, hi_bad).solve(f, lo_bad, hi_bad)
    assert sol.ok is False and sol.status == "primal infeasible"
    sol = DaqpBackend(H, A, f, lo, hi, iter_limit=1).solve(f, lo, hi)
    assert sol.ok is False and sol.status == "iteration limit reached"


def test_a_failed_solve_still_reports_its_last_iterate_and_multipliers():
    """A solve stopped at its iteration limit is not ok, and hands back DAQP's last iterate
    and one multiplier per row of [x; A x], as an optimal one does."""
    H, A, f, lo, hi = _hand_qp()
    sol = DaqpBackend(H, A, f, lo, hi, iter_limit=1).solve(f, lo, hi)
    assert sol.ok is False and sol.x.shape == (2,) and np.asarray(sol.lam).shape == (3,)


def test_daqp_takes_arrays_of_any_real_dtype():
    """Integer arrays (H = diag(2, 4) as ints, integer bounds) set up, replace and solve as
    their floats do: the same answer and multipliers."""
    H, A, f, lo, hi = _hand_qp()
    Hi, Ai, fi = H.astype(np.int64), A.astype(np.int64), f.astype(np.int64)
    loi, hii = np.array([-5, -10, 2]), np.array([1, 10, 5])
    ref = DaqpBackend(H, A, f, loi.astype(float), hii.astype(float)).solve(f, loi.astype(float), hii.astype(float))
    sol = DaqpBackend(Hi, Ai, fi, loi, hii).solve(f, loi.astype(float), hii.astype(float))
    np.testing.assert_array_equal(sol.x, ref.x)
    np.testing.assert_array_equal(sol.lam, ref.lam)
    b = DaqpBackend(H, A, f, lo, hi)
    b.replace_matrices(Hi, Ai)
    again = b.solve(f, loi.astype(float), hii.astype(float))
    np.testing.assert_allclose(again.x, ref.x, rtol=0, atol=1e-12)


def test_inconsistent_shapes_are_refused_before_any_solver_is_set_up():
    """Bounds of the wrong length (n + m expected), A with the wrong number of columns, or
    a linear term that is not n long (a missing one included): ValueError naming the
    shapes, for every backend."""
    H, A, f, lo, hi = _hand_qp()
    for cls in (DaqpBackend, OsqpBackend):
        with pytest.raises(ValueError, match=r"inconsistent QP shapes H \(2, 2\), A \(1, 2\), f \(2,\), bounds \(2,\)"):
            cls(H, A, f, lo[:2], hi[:2])
        with pytest.raises(ValueError, match=r"inconsistent QP shapes H \(2, 2\), A \(1, 3\)"):
            cls(H, np.ones((1, 3)), f, lo, hi)
        for bad in (None, f[:1]):
            with pytest.raises(ValueError, match=r"inconsistent QP shapes H \(2, 2\), A \(1, 2\), f \((1,)?\)"):
                cls(H, A, bad, lo, hi)


def test_make_backend_builds_the_registry_class_and_refuses_other_names():
    """make_backend(name) is an instance of BACKENDS[name] ("active-set": DAQP, "osqp":
    OSQP), solver_label is that class's display name; an unknown name is a ValueError
    listing the registry's names."""
    H, A, f, lo, hi = _hand_qp()
    assert type(make_backend("active-set", H, A, f, lo, hi)) is DaqpBackend
    assert type(make_backend("osqp", H, A, f, lo, hi)) is OsqpBackend
    assert solver_label("active-set") == "active-set (daqp)" and solver_label("osqp") == "osqp"
    with pytest.raises(ValueError, match=r"unknown QP solver 'qpoases'; expected one of \['active-set', 'osqp'\]"):
        make_backend("qpoases", H, A, f, lo, hi)


def test_available_solvers_are_the_registry_entries_whose_package_imports(monkeypatch):
    """With two more entries in the registry, one needing a package that imports and one
    needing a package that does not exist, available_solvers lists exactly the entries
    whose package imports (tried here), in the registry's order."""
    present = type("Present", (DaqpBackend,), {"package": "json"})
    absent = type("Absent", (DaqpBackend,), {"package": "irp6_no_such_package"})
    monkeypatch.setitem(BACKENDS, "present", present)
    monkeypatch.setitem(BACKENDS, "absent", absent)

    def imports(package: str) -> bool:
        try:
            importlib.import_module(package)
        except ImportError:
            return False
        return True

    expected = [name for name, cls in BACKENDS.items() if imports(cls.package)]
    assert "present" in expected and "absent" not in expected
    assert available_solvers() == expected


# ----------------------------------------------------------------------------- KKT residuals
def test_kkt_residuals_measure_a_violated_upper_bound_as_a_lower_one():
    """kkt_residuals on x = (2, 0) with |x_i| <= 1 and one row x_1 + x_2 <= 5: the primal
    residual is the upper bound's violation 1, and at x = (-2, 0) the lower bound's, also 1;
    stationarity is max |H x + f + [I; A]' lam| by hand."""
    H, f = np.diag([2.0, 4.0]), np.array([-1.0, 0.5])
    A = np.array([[1.0, 1.0]])
    lower, upper = np.array([-1.0, -1.0, -INF]), np.array([1.0, 1.0, 5.0])
    x, lam = np.array([2.0, 0.0]), np.array([0.25, 0.0, 0.0])
    res = kkt_residuals(H, A, f, lower, upper, x, lam)
    assert res["primal"] == pytest.approx(1.0)
    stat = H @ x + f + np.vstack([np.eye(2), A]).T @ lam
    assert res["stationarity"] == pytest.approx(np.abs(stat).max())
    res = kkt_residuals(H, A, f, lower, upper, -x, lam)
    assert res["primal"] == pytest.approx(1.0)


@pytest.mark.parametrize(
    ("x", "lam", "expected"),
    [
        # the hand optimum: every residual zero
        (X_HAND, LAM_HAND, (0.0, 0.0, 0.0, 0.0)),
        # x1 given 0.25 at its upper bound 10 while it stands at 1.5: stationarity 2 + 0.25 - 2,
        # complementarity 0.25 (10 - 1.5)
        (X_HAND, np.array([4.0, 0.25, -2.0]), (0.25, 0.0, 0.0, 2.125)),
        # the row given +0.5 on its upper side, which has no bound: a dual infeasibility of
        # 0.5; stationarity (-2 + 4 + 0.5, 2 + 0.5)
        (X_HAND, np.array([4.0, 0.0, 0.5]), (2.5, 0.0, 0.5, 0.0)),
        # x1 = 1: the row at 2 lies 0.5 below its bound 2.5; H x + f = (-2, 0), so
        # stationarity (0, -2); complementarity |-2| (2 - 2.5)
        (np.array([1.0, 1.0]), LAM_HAND, (2.0, 0.5, 0.0, 1.0)),
    ],
)
def test_kkt_residuals_of_hand_made_candidates(x, lam, expected):
    """kkt_residuals of candidates to the hand QP with one residual of each kind planted:
    stationarity, primal, dual and complementarity equal the values worked out by hand;
    QpSolution.residuals on any record with H, f, A, lower, upper gives the same."""
    H, A, f, lo, hi = _hand_qp()
    want = dict(zip(("stationarity", "primal", "dual", "complementarity"), expected, strict=True))
    res = kkt_residuals(H, A, f, lo, hi, x, lam)
    assert res == pytest.approx(want, abs=1e-15)
    qp = SimpleNamespace(H=H, A=A, f=f, lower=lo, upper=hi)
    assert QpSolution(x, True, "optimal", 1, lam).residuals(qp) == res
