"""The compiled dense linear algebra (:mod:`irp6_mj.control.mpc.cholesky`): the Cholesky
factor by hand and against numpy, its refusal of matrices that are not positive definite,
the solve with it, and the inverses of stacked SPD blocks."""

from __future__ import annotations

import numpy as np

from irp6_mj.control.mpc.cholesky import cholesky, cholesky_solve, spd_inverse


def _spd(seed: int, n: int = 7) -> np.ndarray:
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((n, n))
    return A @ A.T + 0.5 * np.eye(n)


def test_cholesky_factor_by_hand_clears_the_upper_triangle():
    """[[4, 2], [2, 3]] = L L' with L = [[2, 0], [1, sqrt 2]] (2 = sqrt 4, 1 = 2 / 2,
    sqrt(3 - 1)), written over whatever ``L`` held: its upper triangle comes back zero."""
    L = np.full((2, 2), np.nan)
    assert cholesky(np.array([[4.0, 2.0], [2.0, 3.0]]), L)
    np.testing.assert_array_equal(L, [[2.0, 0.0], [1.0, np.sqrt(2.0)]])


def test_cholesky_solve_and_spd_inverse_against_numpy():
    """On a random SPD matrix: the factor is numpy's, the solve is numpy's, an indefinite
    matrix has no factor; spd_inverse inverts each block of a stack and refuses a stack
    with an indefinite block."""
    rng = np.random.default_rng(2)
    H = _spd(2)
    L = np.empty_like(H)
    assert cholesky(H, L)
    np.testing.assert_allclose(L, np.linalg.cholesky(H), rtol=1e-12, atol=1e-12)
    b = rng.standard_normal(7)
    x = np.empty(7)
    cholesky_solve(L, b, x)
    np.testing.assert_allclose(x, np.linalg.solve(H, b), rtol=1e-10)
    indefinite = H - 10.0 * np.abs(H).max() * np.eye(7)
    assert not cholesky(indefinite, L)
    M = np.stack([H, H + np.eye(7)])
    out = np.empty_like(M)
    assert spd_inverse(M, out)
    np.testing.assert_allclose(out, np.linalg.inv(M), rtol=1e-10, atol=1e-12)
    assert not spd_inverse(np.stack([H, indefinite]), out)


def test_a_zero_pivot_or_a_nan_has_no_factor():
    """Positive definite only: the singular [[1, 1], [1, 1]] (its second pivot 1 - 1 = 0
    exactly) and a matrix holding NaN are refused, as is a negative first pivot."""
    L = np.empty((2, 2))
    assert not cholesky(np.array([[1.0, 1.0], [1.0, 1.0]]), L)
    assert not cholesky(np.array([[np.nan, 0.0], [0.0, 1.0]]), L)
    assert not cholesky(np.array([[-1.0, 0.0], [0.0, 1.0]]), L)


def test_cholesky_solve_may_overwrite_its_right_hand_side():
    """x = (L L')^-1 b written into b itself (``x`` may be ``b``) is the same solve."""
    H = _spd(3, 5)
    L = np.empty_like(H)
    assert cholesky(H, L)
    b = np.arange(1.0, 6.0)
    want = np.linalg.solve(H, b)
    cholesky_solve(L, b, b)
    np.testing.assert_allclose(b, want, rtol=1e-10)


def _factor_by_the_sums(A: np.ndarray) -> np.ndarray:
    """The textbook factor, each entry's sum taken from k = 0 up, one entry at a time."""
    N = A.shape[0]
    L = np.zeros_like(A)
    for j in range(N):
        d = A[j, j]
        for k in range(j):
            d -= L[j, k] * L[j, k]
        L[j, j] = np.sqrt(d)
        for i in range(j + 1, N):
            acc = A[i, j]
            for k in range(j):
                acc -= L[i, k] * L[j, k]
            L[i, j] = acc / L[j, j]
    return L


def test_cholesky_entries_are_the_sums_in_k_order_to_the_bit():
    """The kernel works four rows of a column at once; each entry is still the sum from
    k = 0 up, so its factor equals the one-entry-at-a-time factor bit for bit, at every
    size around the block of four (a remainder of 0 to 3 rows)."""
    for n in range(1, 11):
        A = _spd(10 + n, n)
        L = np.full((n, n), np.nan)
        assert cholesky(A, L)
        np.testing.assert_array_equal(L, _factor_by_the_sums(A))
