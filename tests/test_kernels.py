"""The compiled kernels of the time-varying engine, each against numpy at random inputs."""

from __future__ import annotations

import numpy as np
import pytest
from qp_cases import input_rows

from irp6_mj.control.mpc import horizon_kernels, kernels
from irp6_mj.control.mpc.condensed import CondensedQp
from irp6_mj.control.mpc.model import SegmentedHorizon
from irp6_mj.control.mpc.soft_limits import solve_exact

TOL = 1e-9


def _problem(seed: int, n: int = 3, Np: int = 10, Nu: int = 4, starts: tuple[int, ...] = (0, 3, 7)):
    """A random segmented horizon, SPD inertias, weights and a free response."""
    rng = np.random.default_rng(seed)
    hz = SegmentedHorizon(Np, Nu, 0.01, np.array(starts))
    S = hz.S
    A = rng.standard_normal((S, n, n))
    M = A @ A.transpose(0, 2, 1) + n * np.eye(n)  # (S, n, n) SPD
    tau_max = rng.uniform(50.0, 300.0, n)
    T = np.linalg.inv(M) * tau_max
    psi = rng.uniform(100.0, 1000.0, n)
    lam2 = rng.uniform(1.0, 10.0, n * Nu)
    E = 0.1 * rng.standard_normal((Np, n))
    y_free = 0.5 * rng.standard_normal((Np, n))
    G4 = np.ascontiguousarray(2.0 * np.einsum("spl,tpm->lmst", hz.Wq, hz.Wq))  # C order, as the engine's
    return rng, hz, M, T, psi, lam2, E, y_free, G4


def _dense_theta(hz: SegmentedHorizon, T: np.ndarray) -> np.ndarray:
    """Theta (Np n, Nu n) of the scaled increments: block (p, l) = sum_s Wq[s, p, l] T_s."""
    S, Np, Nu = hz.Wq.shape
    n = T.shape[1]
    Th = np.zeros((Np * n, Nu * n))
    for p in range(Np):
        for l in range(Nu):
            Th[p * n : (p + 1) * n, l * n : (l + 1) * n] = sum(hz.Wq[s, p, l] * T[s] for s in range(S))
    return Th


def _hessian_and_gradient(hz, T, psi, lam2, E):
    """H = 2 Theta' Psi Theta + diag(lam2), f = 2 Theta' Psi vec(E), dense."""
    Th = _dense_theta(hz, T)
    Psi = np.diag(np.tile(psi, hz.Np))
    return 2.0 * Th.T @ Psi @ Th + np.diag(lam2), 2.0 * Th.T @ Psi @ E.ravel()


@pytest.mark.parametrize("seed", [0, 1])
def test_segmented_gram_is_the_dense_one(seed):
    """Theta_S' diag(Psi) Theta_S from the segments' structure equals the dense product."""
    _, hz, _, T, psi, lam2, _, _, G4 = _problem(seed)
    Th = _dense_theta(hz, T)
    ref = Th.T @ np.diag(np.tile(psi, hz.Np)) @ Th
    nU = lam2.size
    out = np.empty((nU, nU))
    horizon_kernels.segmented_gram(T, psi, 0.5 * G4, out)
    np.testing.assert_allclose(out, ref, rtol=1e-12, atol=1e-12 * np.abs(ref).max())


def test_free_response_and_predicted_states_are_the_numpy_ones():
    rng, hz, M, T, _, _, _, _, _ = _problem(3)
    n, S = 3, hz.S
    q0, qd0 = rng.standard_normal(n), rng.standard_normal(n)
    w = 30.0 * rng.standard_normal((S, n))
    Minv = np.linalg.inv(M)
    ref = hz.free(q0, qd0, Minv, w)
    q, qd = np.empty((hz.Np, n)), np.empty((hz.Np, n))
    horizon_kernels.free_response(q0, qd0, Minv, w, hz.Vq, hz.Vv, hz.Ts, q, qd)
    np.testing.assert_allclose(q, ref.q, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(qd, ref.qd, rtol=1e-12, atol=1e-14)
    z = rng.standard_normal(hz.Nu * n)
    out = np.empty((hz.Np, 2, n))
    horizon_kernels.predicted_states(T, np.ascontiguousarray(hz.Wq), np.ascontiguousarray(hz.Wv), z, q, qd, out)
    dU = (z.reshape(hz.Nu, n)).ravel()
    np.testing.assert_allclose(out[:, 0], q + (_dense_theta(hz, T) @ dU).reshape(hz.Np, n), rtol=1e-12, atol=1e-14)
    theta_v = hz.theta(T @ np.eye(n), velocity=True)  # T_s in place of M_s^-1: the velocity response of z
    np.testing.assert_allclose(out[:, 1], qd + (theta_v @ dU).reshape(hz.Np, n), rtol=1e-12, atol=1e-14)
    # at chosen rows only (the next step's linearisation points): those rows of the whole prediction, to the bit
    rows = np.array([0, 3, hz.Np - 1], dtype=np.int64)
    at = np.full((rows.size, 2, n), np.nan)
    horizon_kernels.predicted_states_at(T, np.ascontiguousarray(hz.Wq), np.ascontiguousarray(hz.Wv), z, q, qd, rows, at)
    np.testing.assert_array_equal(at, out[rows])


def test_step_responses_are_the_numpy_net_torque_free_response_and_theta_to_the_bit():
    """``step_responses``: w = u(k-1) - b_s + d and T = M_s^-1 diag(tau_max) as numpy forms
    them, the free response of that w and Theta_S of that T, each equal to its own kernel's
    to the bit; without ``theta``, ThS is left as it was."""
    rng, hz, M, _, _, _, _, _, _ = _problem(5)
    n, S = 3, hz.S
    q0, qd0 = rng.standard_normal(n), rng.standard_normal(n)
    Minv = np.linalg.inv(M)
    u_prev, bias, d = 80.0 * rng.standard_normal(n), 40.0 * rng.standard_normal((S, n)), rng.standard_normal(n)
    tau = rng.uniform(50.0, 300.0, n)
    Wq = np.ascontiguousarray(hz.Wq)
    q, qd, T, ThS = np.empty((hz.Np, n)), np.empty((hz.Np, n)), np.empty((S, n, n)), np.empty((hz.Np * n, hz.Nu * n))
    horizon_kernels.step_responses(q0, qd0, Minv, u_prev, bias, d, tau, hz.Vq, hz.Vv, Wq, hz.Ts, q, qd, T, ThS, True)
    q_ref, qd_ref = np.empty_like(q), np.empty_like(qd)
    horizon_kernels.free_response(q0, qd0, Minv, u_prev - bias + d, hz.Vq, hz.Vv, hz.Ts, q_ref, qd_ref)
    T_ref = Minv * tau
    ThS_ref = np.empty_like(ThS)
    horizon_kernels.scaled_theta(T_ref, Wq, ThS_ref)
    for got, want in ((q, q_ref), (qd, qd_ref), (T, T_ref), (ThS, ThS_ref)):
        np.testing.assert_array_equal(got, want)
    kept = np.full_like(ThS, 7.0)
    horizon_kernels.step_responses(q0, qd0, Minv, u_prev, bias, d, tau, hz.Vq, hz.Vv, Wq, hz.Ts, q, qd, T, kept, False)
    assert (kept == 7.0).all()


def test_scaled_theta_is_the_dense_one():
    _, hz, _, T, _, _, _, _, _ = _problem(8)
    out = np.full((hz.Np * 3, hz.Nu * 3), np.nan)
    horizon_kernels.scaled_theta(T, np.ascontiguousarray(hz.Wq), out)
    np.testing.assert_allclose(out, _dense_theta(hz, T), rtol=1e-12, atol=1e-15)
    # the sums the docstring names, to the bit: each block from 0 in segment order over the nonzero weights
    n = T.shape[1]
    exact = np.zeros_like(out)
    for p in range(hz.Np):
        for l in range(hz.Nu):
            for s in range(T.shape[0]):
                w = hz.Wq[s, p, l]
                if w != 0.0:
                    exact[p * n : (p + 1) * n, l * n : (l + 1) * n] += w * T[s]
    np.testing.assert_array_equal(out, exact)
    # T of any layout (the hybrid's wrist block of a full inertia, a strided view): the same bits
    strided = np.zeros((T.shape[0], n, 2 * n))
    strided[:, :, ::2] = T
    out2 = np.full_like(out, np.nan)
    horizon_kernels.scaled_theta(strided[:, :, ::2], np.ascontiguousarray(hz.Wq), out2)
    np.testing.assert_array_equal(out2, exact)


def _rows_of(hz: SegmentedHorizon, T: np.ndarray, y_free: np.ndarray, ut: np.ndarray, dz, q_min, q_max):
    """The dense rows of [z; inputs; outputs] and their bounds (condensed.CondensedQp's order)."""
    n, Nu = T.shape[1], hz.Nu
    nU = n * Nu
    A = np.vstack([np.eye(nU), np.kron(np.tril(np.ones((Nu, Nu))), np.eye(n)), _dense_theta(hz, T)])
    lo = np.concatenate([-dz, -1.0 - np.tile(ut, Nu), np.tile(q_min, hz.Np) - y_free.ravel()])
    hi = np.concatenate([dz, 1.0 - np.tile(ut, Nu), np.tile(q_max, hz.Np) - y_free.ravel()])
    return A, lo, hi


@pytest.mark.parametrize("seed", [4, 5, 6])
def test_feasible_is_every_dense_row_within_its_bounds(seed):
    rng, hz, _, T, _, _, _, y_free, _ = _problem(seed)
    y_free = np.clip(y_free, -0.8, 0.8)  # inside the limits: small plans are feasible
    n, nU = 3, 3 * hz.Nu
    ut = rng.uniform(-0.5, 0.5, n)
    dz = np.full(nU, 0.4)
    q_min, q_max = np.full(n, -1.0), np.full(n, 1.0)
    A, lo, hi = _rows_of(hz, T, y_free, ut, dz, q_min, q_max)
    A1 = input_rows(A[nU : 2 * nU])
    answers = set()
    for _ in range(40):
        z = rng.uniform(-0.1, 0.1, nU) * rng.choice([0.1, 1.0, 5.0])
        r = A @ z
        expected = bool(np.all(r <= hi + 1e-9) and np.all(r >= lo - 1e-9))
        assert kernels.feasible(z, A1, A[2 * nU :], lo, hi, 1e-9) == expected
        answers.add(expected)
    assert answers == {True, False}


def test_feasible_judges_each_row_sum_in_column_order_to_the_bit():
    """The kernel sums four rows at a time; each row is still the sum from column 0 up.
    With tol = 0 and each row's bounds at that sum, every row holds; one ulp inside either
    bound of any one row (in a block of four or in the remainder: 7 input rows, 10 output
    rows) and the check fails."""
    rng = np.random.default_rng(11)
    nU = 5
    A1, A2 = rng.standard_normal((7, nU)), rng.standard_normal((10, nU))
    z = rng.standard_normal(nU)

    def by_columns(A):
        out = np.zeros(A.shape[0])
        for k in range(A.shape[0]):
            for c in range(nU):
                out[k] += A[k, c] * z[c]
        return out

    r = np.concatenate([z, by_columns(A1), by_columns(A2)])
    assert kernels.feasible(z, A1, A2, r.copy(), r.copy(), 0.0)
    for k in range(r.size):
        for side in (+1, -1):
            lo, hi = r.copy(), r.copy()
            if side > 0:
                lo[k] = np.nextafter(r[k], np.inf)  # the row now lies below its lower bound
            else:
                hi[k] = np.nextafter(r[k], -np.inf)  # ... above its upper one
            assert not kernels.feasible(z, A1, A2, lo, hi, 0.0), (k, side)


def test_out_of_reach_is_an_output_row_no_z_in_the_increment_box_meets():
    """Two increments within [-1, 1] x [0, 2] and one output row a'z within [lo, hi]: its
    reach over the box is a'c -+ |a|'r (the corners' extremes, here checked against all four
    corners); out of reach exactly when [lo, hi] lies beyond it by more than tol, and then
    no z of the box meets the row (a certificate of infeasibility)."""
    lower, upper = np.array([-1.0, 0.0, 0.0]), np.array([1.0, 2.0, 0.0])
    a = np.array([[2.0, -3.0]])  # over the box: 2 z1 - 3 z2 in [-8, 2]
    corners = [a[0] @ np.array([x, y]) for x in (-1.0, 1.0) for y in (0.0, 2.0)]
    assert (min(corners), max(corners)) == (-8.0, 2.0)
    for lo, hi, out in ((2.5, 3.0, True), (1.5, 3.0, False), (-9.0, -8.5, True), (-9.0, -7.5, False),
                        (2.0 + 5e-10, 3.0, False), (-3.0, 0.0, False)):  # fmt: skip
        lower[2], upper[2] = lo, hi
        assert kernels.out_of_reach(a, lower, upper, 2, 1e-9) is out, (lo, hi)


@pytest.mark.parametrize("seed", [7, 8, 9])
def test_out_of_reach_reads_the_output_rows_after_the_input_rows_and_matches_the_box_corners(seed):
    """Rows [z; A1 z; A2 z] with 3 increments, 3 input rows whose bounds no z meets (read
    in their place, they never decide) and 4 output rows: out of reach exactly when some
    output row's bounds miss the extremes of a'z over the box's 8 corners (a linear
    function's extremes over a box)."""
    rng = np.random.default_rng(seed)
    nU, m1, m2 = 3, 3, 4
    answers = set()
    for _ in range(60):
        lo_z = rng.uniform(-1.0, 0.0, nU)
        hi_z = lo_z + rng.uniform(0.0, 1.5, nU)
        A2 = rng.normal(size=(m2, nU))
        corners = np.array([[(lo_z, hi_z)[b >> i & 1][i] for i in range(nU)] for b in range(8)]) @ A2.T  # (8, m2)
        lo_y = rng.uniform(-3.0, 2.0, m2)
        hi_y = lo_y + rng.uniform(0.0, 1.0, m2)
        lower = np.concatenate([lo_z, np.full(m1, 50.0), lo_y])
        upper = np.concatenate([hi_z, np.full(m1, 60.0), hi_y])
        expected = bool(np.any(corners.min(axis=0) > hi_y + 1e-9) or np.any(corners.max(axis=0) < lo_y - 1e-9))
        assert kernels.out_of_reach(A2, lower, upper, nU, 1e-9) is expected
        answers.add(expected)
    assert answers == {True, False}


def test_working_set_is_the_equality_constrained_optimum_and_its_kkt_check():
    """On a planted QP whose limits cut the unconstrained plan: the working set of the
    optimum (DAQP's, on the dense rows) gives the optimum and its multipliers in one
    solve; a wrong side, a missing row and no row are refused."""
    rng, hz, _, T, psi, lam2, E, y_free, G4 = _problem(7)
    n, nU = 3, 3 * hz.Nu
    H, f = _hessian_and_gradient(hz, T, psi, lam2, E)
    L = np.linalg.cholesky(H)
    z0 = np.linalg.solve(H, -f)
    ut = np.zeros(n)
    dz = np.full(nU, 10.0)
    y0 = y_free + (_dense_theta(hz, T) @ z0).reshape(hz.Np, n)
    q_max = np.maximum(y0, y_free).max(axis=0) + 1.0
    q_min = np.minimum(y0, y_free).min(axis=0) - 1.0
    for j in range(n):  # each limit halfway between the free response (z = 0: feasible) and z0
        if y0[:, j].max() > y_free[:, j].max():
            q_max[j] = 0.5 * (y0[:, j].max() + y_free[:, j].max())
        else:
            q_min[j] = 0.5 * (y0[:, j].min() + y_free[:, j].min())
    A, lo, hi = _rows_of(hz, T, y_free, ut, dz, q_min, q_max)
    qp = CondensedQp(H=H, f=f, A=A[nU:], lower=lo, upper=hi, n=n, Np=hz.Np, Nu=hz.Nu)
    ref = solve_exact(qp)
    assert ref.ok and ref.stage == "hard"
    rows = np.flatnonzero(ref.lam)
    sides = np.sign(ref.lam[rows])
    assert rows.size >= 2 and {1.0, -1.0} <= set(sides.tolist())
    z, lam = np.empty(nU), np.empty(nU)
    args = (L, z0, input_rows(A[nU : 2 * nU]), A[2 * nU :], lo, hi)
    assert kernels.try_working_set(*args, rows, sides, 1e-9, 1e-10, z, lam)
    np.testing.assert_allclose(z, ref.z, rtol=0, atol=1e-8)
    np.testing.assert_allclose(lam[: rows.size], ref.lam[rows], rtol=1e-6)
    assert not kernels.try_working_set(*args, rows, -sides, 1e-9, 1e-10, z, lam)  # wrong sides
    assert not kernels.try_working_set(*args, rows[1:], sides[1:], 1e-9, 1e-10, z, lam)  # a row missing
    assert not kernels.try_working_set(*args, np.empty(0, np.int64), np.empty(0), 1e-9, 1e-10, z, lam)
    work = (np.empty((nU, nU)), np.empty(nU), z, lam)
    blocks = args[2:4]
    code = kernels.plan_step(H, f, *blocks, lo, hi, rows, sides, 1e-9, 1e-10, *work)
    assert code == kernels.PLAN_WORKING_SET
    np.testing.assert_allclose(z, ref.z, rtol=0, atol=1e-8)
    loose = (np.full(n, -100.0), np.full(n, 100.0))
    small = 0.01 * E  # a small tracking error: the unconstrained plan meets every row
    z_small = np.linalg.solve(H, -2.0 * _dense_theta(hz, T).T @ np.diag(np.tile(psi, hz.Np)) @ small.ravel())
    A2, lo2, hi2 = _rows_of(hz, T, y_free, ut, dz, *loose)
    assert np.all(A2 @ z_small <= hi2) and np.all(A2 @ z_small >= lo2)
    f_small = _hessian_and_gradient(hz, T, psi, lam2, small)[1]
    code = kernels.plan_step(
        H, f_small, input_rows(A2[nU : 2 * nU]), A2[2 * nU :], lo2, hi2, rows, sides, 1e-9, 1e-10, *work
    )
    assert code == kernels.PLAN_UNCONSTRAINED  # the stale working set is refused; z0 meets every row
    np.testing.assert_allclose(z, z_small, rtol=1e-9, atol=1e-12)
    code = kernels.plan_step(H, f, *blocks, lo, hi, np.empty(0, np.int64), np.empty(0), 1e-9, 1e-10, *work)
    assert code == kernels.PLAN_NEEDS_SOLVER
    np.testing.assert_allclose(work[1], z0, rtol=0, atol=1e-9 * (1.0 + np.abs(z0).max()))  # z0 for the solver
    code = kernels.plan_step(H - 1e6 * (np.abs(H).max() + 1.0) * np.eye(nU), f, *blocks, lo, hi, rows, sides, 1e-9,
                             1e-10, *work)  # fmt: skip
    assert code == kernels.PLAN_NOT_DEFINITE  # H indefinite: no factor, no candidate


def test_first_input_is_the_previous_input_plus_the_first_increment_within_the_torque_limit():
    """u(k) = u(k-1) + diag(tau_max) z_0, clipped to |u| <= tau_max (eq. 5), bit for bit the
    numpy expression, where the sum lies inside the limits and beyond each side."""
    rng = np.random.default_rng(7)
    tau = rng.uniform(10.0, 200.0, 6)
    u_prev = np.array([0.0, 0.5, -0.5, 0.9, -0.9, 0.2]) * tau
    z = np.concatenate([[0.05, 0.6, -0.6, -0.02, 0.01, 0.0], rng.standard_normal(30)])
    u = kernels.first_input(tau, z, u_prev)
    expected = np.clip(u_prev + tau * z[:6], -tau, tau)
    np.testing.assert_array_equal(u, expected)
    assert u[1] == tau[1] and u[2] == -tau[2]  # the clipped sides
    assert u[0] == u_prev[0] + tau[0] * z[0]  # inside: the plain sum
    # NaN stays NaN (as np.maximum / np.minimum keep it); a sum of -0.0 and -0.0 stays -0.0
    u = kernels.first_input(tau[:2], np.array([np.nan, -0.0]), np.array([0.0, -0.0]))
    assert np.isnan(u[0]) and u[1] == 0.0 and np.signbit(u[1])


def test_rows_of_another_width_than_z_are_refused():
    """The working-set plan copies the rows element by element: rows with fewer or more
    columns than z has entries raise instead of being read past their end."""
    L, z0 = np.eye(3), np.zeros(3)
    lo, hi = -np.ones(3 + 3 + 4), np.ones(3 + 3 + 4)
    work = (np.empty(3), np.empty(3))
    for A1, A2 in ((np.ones((3, 2)), np.ones((4, 3))), (np.ones((3, 3)), np.ones((4, 4)))):
        with pytest.raises(ValueError, match="one column per entry of z0"):
            kernels.equality_plan(L, z0, input_rows(A1), A2, lo, hi, np.array([3]), np.array([1.0]), *work)


def test_accepted_working_set_spreads_multipliers_flags_output_sides_and_keeps_nonzero_rows():
    """accepted_working_set: every row's multiplier in its place (zero elsewhere), the
    (side, joint) flags of the output rows in the set (rows from 2 nU on, joint = (row - 2 nU)
    mod n, upper for a positive side), and the rows with a nonzero multiplier kept for the
    next step; rows, sides and multipliers of different lengths are refused."""
    nU, n, n_rows = 4, 2, 2 * 4 + 6
    rows = np.array([1, 8, 11, 13], dtype=np.int64)  # an increment row; outputs: joint 0 up, joint 1 up, joint 1 down
    sides = np.array([1.0, 1.0, 1.0, -1.0])
    lam_w = np.array([0.5, 0.0, 2.0, -3.0])
    active = np.ones((2, n), dtype=np.bool_)
    lam, keep_rows, keep_sides = kernels.accepted_working_set(rows, sides, lam_w, nU, n, n_rows, active)
    expected = np.zeros(n_rows)
    expected[[1, 8, 11, 13]] = [0.5, 0.0, 2.0, -3.0]
    np.testing.assert_array_equal(lam, expected)
    np.testing.assert_array_equal(active, [[True, True], [False, True]])
    np.testing.assert_array_equal(keep_rows, [1, 11, 13])
    np.testing.assert_array_equal(keep_sides, [1.0, 1.0, -1.0])
    with pytest.raises(ValueError, match="one entry per working-set row"):
        kernels.accepted_working_set(rows, sides[:3], lam_w, nU, n, n_rows, active)
    with pytest.raises(ValueError, match="one entry per working-set row"):
        kernels.accepted_working_set(rows, sides, lam_w[:3], nU, n, n_rows, active)
