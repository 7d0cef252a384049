"""The records the soft-limit stages share with the engines (:mod:`irp6_mj.control.mpc.stages`):
the KKT residuals of a plan (:class:`SoftSolution`), and the stages' backends kept from
step to step (:class:`StageSolvers`: counts, warm start, new matrices, refused matrices,
the cache), on one-variable QPs solved by hand."""

from __future__ import annotations

import numpy as np
import pytest
from qp_cases import feasible, one_joint

from irp6_mj.control.mpc.backends import DaqpBackend
from irp6_mj.control.mpc.stages import SoftSolution, StageSolvers


# ----------------------------------------------------------------------------- SoftSolution
@pytest.mark.parametrize(
    ("z", "lam", "expected"),
    [
        (1.0, 2.0, (0.0, 0.0, 0.0, 0.0)),  # the hand optimum
        (1.0, 1.5, (0.5, 0.0, 0.0, 0.0)),  # H z + f + lam = 2 - 4 + 1.5
        # z = 1.5 crosses the output bound 1 by 0.5: H z + f + lam = 3 - 4 + 2, and the
        # multiplier 2 times the row's distance from its bound, |1 - 1.5|
        (1.5, 2.0, (1.0, 0.5, 0.0, 1.0)),
    ],
)
def test_a_hard_plans_residuals_are_those_of_the_hard_qp(z: float, lam: float, expected):
    """SoftSolution.residuals of a hard plan on :func:`_feasible`, its multiplier on the
    output row: stationarity, primal, dual and complementarity as worked out by hand."""
    plan = SoftSolution(np.array([z]), np.zeros(1), True, "optimal", 1, "hard", np.array([0.0, 0.0, lam]))
    want = dict(zip(("stationarity", "primal", "dual", "complementarity"), expected, strict=True))
    assert plan.residuals(feasible()) == pytest.approx(want, abs=1e-15)


# ----------------------------------------------------------------------------- StageSolvers
def test_a_kept_backend_starts_from_its_last_working_set():
    """The second solve under a key, with a new f whose optimum stays on the same bound
    (min z^2 - 4.2 z, z <= 1: z = 1, multiplier 2.2), costs one iteration where a backend
    set up for it takes more; a new key gets a backend of its own, cold."""
    st = StageSolvers("active-set")
    first = st.solve("k", feasible())
    moved = feasible()._replace(f=np.array([-4.2]))
    again = st.solve("k", moved)
    assert first.iterations > 1 and again.iterations == 1
    np.testing.assert_allclose(again.x, [1.0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(again.lam, [0.0, 0.0, 2.2], rtol=0, atol=1e-12)
    assert st.solve("other", moved).iterations == first.iterations


def test_stage_solvers_count_set_ups_and_solves():
    """set_up counts backends built, solves every solve handed over; both start at zero."""
    st = StageSolvers("active-set")
    assert (st.set_up, st.solves) == (0, 0)
    qp = feasible()
    for key, counts in (("a", (1, 1)), ("a", (1, 2)), ("b", (2, 3)), ("a", (2, 4))):
        sol = st.solve(key, qp)
        assert sol.ok and (st.set_up, st.solves) == counts


def test_stage_solvers_replace_matrices_unless_fixed(monkeypatch):
    """By default a kept backend gets the new H and A (the answer is the new problem's); with
    fixed_matrices it gets only f and the bounds."""
    calls: list[int] = []
    real = DaqpBackend.replace_matrices

    def counting(self, H, A):
        calls.append(1)
        real(self, H, A)

    monkeypatch.setattr(DaqpBackend, "replace_matrices", counting)
    other = one_joint(8.0, -4.0, (-2.0, 2.0), (-2.0, 2.0), 1.0)  # min 4 z^2 - 4 z: z = 0.5 inside
    st = StageSolvers("active-set")
    assert st.solve("k", feasible()).ok
    sol = st.solve("k", other)
    np.testing.assert_allclose(sol.x, [0.5], atol=1e-12)
    assert len(calls) == 1
    fixed = StageSolvers("active-set", fixed_matrices=True)
    fixed.solve("k", feasible())
    sol = fixed.solve("k", feasible()._replace(f=np.array([-1.0])))  # min z^2 - z: z = 0.5
    np.testing.assert_allclose(sol.x, [0.5], atol=1e-12)
    assert len(calls) == 1


def test_stage_solvers_refused_matrices_are_a_failed_solve():
    """A backend that refuses H (not positive definite) on set-up or on replacement: a failed
    solve (zero x of H's size, not ok, "setup failed: ..." status, no iterations, no
    multipliers), nothing kept; the next solve of that key sets up afresh."""
    bad = feasible()._replace(H=np.array([[-2.0]]))
    st = StageSolvers("active-set")
    for key, why in (("new", "DAQP setup failed"), ("kept", "DAQP update failed")):
        if key == "kept":
            assert st.solve(key, feasible()).ok
        set_up = st.set_up
        sol = st.solve(key, bad)
        np.testing.assert_array_equal(sol.x, np.zeros(1))
        assert sol.ok is False and sol.status.startswith(f"setup failed: {why}")
        assert sol.iterations == 0 and sol.lam.shape == (0,)
        assert st.set_up == set_up
        sol = st.solve(key, feasible())
        assert sol.ok and st.set_up == set_up + 1
        np.testing.assert_allclose(sol.x, [1.0], atol=1e-12)
    assert st.solves == 3


def test_stage_solvers_empty_the_cache_when_full():
    """MAX_KEPT backends are kept; the next new key empties the cache first, so a key from
    before must be set up again."""
    st = StageSolvers("active-set")
    qp = feasible()
    N = StageSolvers.MAX_KEPT
    for i in range(N):
        st.solve(i, qp)
    st.solve(0, qp)
    assert st.set_up == N  # all still kept
    st.solve(N, qp)
    assert st.set_up == N + 1
    st.solve(0, qp)
    assert st.set_up == N + 2
    st.solve(N, qp)
    assert st.set_up == N + 2  # kept after the clear


def test_stage_solvers_osqp_backend():
    """The "osqp" backend is set up with the problem's f and solves the planted QP."""
    st = StageSolvers("osqp")
    sol = st.solve("k", feasible())
    assert sol.ok, sol.status
    np.testing.assert_allclose(sol.x, [1.0], atol=1e-5)


def test_a_prepared_backend_solves_as_one_set_up_at_its_first_solve():
    """prepare sets up the backend of a key from H and A alone (counted in set_up, no
    solve): the first solve under it gives the same plan, multipliers and iterations as a
    backend set up by that solve (z = 1 on its bound, multiplier 2, by hand), and solves on
    it stay warm; preparing a key already kept leaves its backend (and its warm start)."""
    qp = feasible()
    prepared, fresh = StageSolvers("active-set"), StageSolvers("active-set")
    assert prepared.prepare("k", qp.H, qp.A) is True
    assert (prepared.set_up, prepared.solves) == (1, 0)
    a, b = prepared.solve("k", qp), fresh.solve("k", qp)
    assert (prepared.set_up, prepared.solves) == (1, 1)
    np.testing.assert_array_equal(a.x, b.x)
    np.testing.assert_array_equal(a.lam, b.lam)
    assert a.iterations == b.iterations > 1 and a.ok
    np.testing.assert_allclose(a.x, [1.0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(a.lam, [0.0, 0.0, 2.0], rtol=0, atol=1e-12)
    assert prepared.prepare("k", qp.H, qp.A) is False
    assert prepared.set_up == 1 and prepared.solve("k", qp).iterations == 1  # the same backend, warm
    assert prepared.prepare("other", qp.H, qp.A) is True and prepared.set_up == 2  # each set-up counted


def test_a_backend_whose_set_up_reads_the_data_is_not_prepared():
    """OSQP's set-up reads the bounds (its scaling and first iterate), so a backend set up
    from placeholder data would solve differently: prepare leaves such a key to its first
    solve (nothing set up), whose answer is then a fresh set-up's, to the bit."""
    pytest.importorskip("osqp")
    qp = feasible()
    prepared, fresh = StageSolvers("osqp"), StageSolvers("osqp")
    assert prepared.prepare("k", qp.H, qp.A) is False and prepared.set_up == 0
    a, b = prepared.solve("k", qp), fresh.solve("k", qp)
    assert a.ok and prepared.set_up == 1
    np.testing.assert_array_equal(a.x, b.x)
    assert a.iterations == b.iterations
    np.testing.assert_allclose(a.x, [1.0], atol=1e-4)
