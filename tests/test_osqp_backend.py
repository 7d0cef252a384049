"""The OSQP backend (control/mpc/backends.py) on small well-conditioned QPs, against the
active-set backend (DAQP, another solver) on the same data: each form, each way of
handing it new data, its defaults, its warm start and a stopped solve."""

from __future__ import annotations

import warnings

import numpy as np

from irp6_mj.control.mpc import DaqpBackend, OsqpBackend


def _qp(seed: int, n: int = 4, m: int = 3):
    """H (n, n) positive definite, A (m, n), f, and bounds on [x; A x] with some sides
    infinite, several of them active at the optimum."""
    rng = np.random.default_rng(seed)
    B = rng.standard_normal((n, n))
    H = B @ B.T + 0.5 * np.eye(n)
    A = rng.standard_normal((m, n))
    f = 3.0 * rng.standard_normal(n)
    lo = np.r_[-0.3 * np.ones(n), -np.inf, -1.0, -0.2]
    hi = np.r_[0.4 * np.ones(n), 0.1, np.inf, 0.2]
    return H, A, f, lo, hi


def _exact(H, A, f, lo, hi):
    sol = DaqpBackend(H, A, f, lo, hi).solve(f, lo, hi)
    assert sol.ok
    return sol


def _same(sol, ref) -> None:
    """OSQP's polished answer is the active-set one to round-off: x and the multipliers."""
    assert sol.ok and sol.status == "solved" and sol.iterations >= 1
    np.testing.assert_allclose(sol.x, ref.x, atol=1e-10, rtol=0)
    np.testing.assert_allclose(sol.lam, ref.lam, atol=1e-8, rtol=0)


def test_osqp_solves_each_form_and_each_new_data_as_the_active_set_backend():
    """In the Cholesky coordinates and in the plain form, OSQP's solution and multipliers
    are the exact (active-set) ones, for the data it was set up with, for new bounds with
    f kept (f = None: the set-up f), for a new f and new bounds, and after new H and A."""
    H, A, f, lo, hi = _qp(3)
    H2, A2, f2, _, _ = _qp(4)
    lo2, hi2 = lo - 0.05, np.where(np.isfinite(hi), hi + 0.1, hi)
    for precondition in (True, False):
        o = OsqpBackend(H, A, f, lo, hi, precondition=precondition)
        _same(o.solve(None, lo, hi), _exact(H, A, f, lo, hi))
        _same(o.solve(None, lo2, hi2), _exact(H, A, f, lo2, hi2))
        _same(o.solve(f2, lo, hi), _exact(H, A, f2, lo, hi))
        o.replace_matrices(H2, A2)
        _same(o.solve(f, lo2, hi2), _exact(H2, A2, f, lo2, hi2))
        _same(o.solve(None, lo, hi), _exact(H2, A2, f, lo, hi))


def test_osqp_defaults_are_the_preconditioned_polished_form():
    """Built without options the backend is the documented one (Cholesky coordinates,
    polishing on, tolerances 1e-6): the same iterates, bit for bit."""
    H, A, f, lo, hi = _qp(5)
    a = OsqpBackend(H, A, f, lo, hi).solve(f, lo, hi)
    b = OsqpBackend(H, A, f, lo, hi, eps_abs=1e-6, eps_rel=1e-6, max_iter=4000, polish=True,
                    precondition=True).solve(f, lo, hi)  # fmt: skip
    assert a.iterations == b.iterations
    np.testing.assert_array_equal(a.x, b.x)
    _same(a, _exact(H, A, f, lo, hi))


def test_osqp_stops_at_the_tolerances_it_is_given():
    """Without polishing, OSQP's answer is only as close as its termination tolerances: with
    eps_abs = eps_rel = 1e-9 within 1e-6 of the active-set answer, with 1e-2 visibly not
    (so the backend hands the tolerances on)."""
    H, A, f, lo, hi = _qp(5)
    ref = _exact(H, A, f, lo, hi)
    tight = OsqpBackend(H, A, f, lo, hi, polish=False, eps_abs=1e-9, eps_rel=1e-9, max_iter=100000).solve(f, lo, hi)
    loose = OsqpBackend(H, A, f, lo, hi, polish=False, eps_abs=1e-2, eps_rel=1e-2, max_iter=100000).solve(f, lo, hi)
    assert tight.ok and loose.ok
    assert np.abs(tight.x - ref.x).max() < 1e-6 < np.abs(loose.x - ref.x).max()


def test_osqp_warm_starts_from_its_last_solution():
    """A second solve of the same data starts at the first one's answer: fewer iterations."""
    H, A, f, lo, hi = _qp(3)
    for precondition in (True, False):
        o = OsqpBackend(H, A, f, lo, hi, precondition=precondition)
        first, again = o.solve(f, lo, hi), o.solve(f, lo, hi)
        assert again.iterations < first.iterations, (first.iterations, again.iterations)
        np.testing.assert_allclose(again.x, first.x, atol=1e-10, rtol=0)


def test_a_solve_stopped_at_its_iteration_limit_is_a_failure_with_the_reason():
    """At its iteration limit OSQP hands back a finite iterate; the backend reports it as
    not ok, naming the limit, and raises nothing (the MPC falls back)."""
    H, A, f, lo, hi = _qp(3)
    sol = OsqpBackend(H, A, f, lo, hi, max_iter=1).solve(f, lo, hi)
    assert np.all(np.isfinite(sol.x)) and sol.ok is False
    assert "maximum iterations" in sol.status and sol.iterations == 1


def test_new_matrices_keep_the_backends_options_and_nothing_is_printed(capfd):
    """replace_matrices sets OSQP up anew with the options the backend was built with (an
    iteration limit of 1 still stops the next solve), and neither set-up nor solve writes
    to the terminal or warns (in either form)."""
    H, A, f, lo, hi = _qp(3)
    H2, A2, _, _, _ = _qp(4)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        o = OsqpBackend(H, A, f, lo, hi, max_iter=1)
        o.replace_matrices(H2, A2)
        sol = o.solve(f, lo, hi)
        assert sol.ok is False and sol.iterations == 1
        for precondition in (True, False):
            sol = OsqpBackend(H, A, f, lo, hi, precondition=precondition).solve(f, lo, hi)
            _same(sol, _exact(H, A, f, lo, hi))
    out, err = capfd.readouterr()
    assert out == "" and err == ""
