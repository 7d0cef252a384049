"""The reference trajectory of :mod:`irp6_mj.control.mpc.condensed`: its smoothing factor
and formula."""

from __future__ import annotations

import numpy as np
import pytest

from irp6_mj.control.mpc import reference_trajectory, smoothing_factor


def test_smoothing_factor():
    """alpha = exp(-Ts / T_ref), and 0 for T_ref = 0."""
    assert smoothing_factor(0.01, 0.0) == 0.0
    assert smoothing_factor(0.01, 0.2) == pytest.approx(np.exp(-0.05), rel=1e-15)
    assert smoothing_factor(0.02, 2.0) == pytest.approx(np.exp(-0.01), rel=1e-15)


def test_reference_trajectory_formula():
    """q_ref(k+p) = q_d(k+p) - alpha^p (q_d(k) - q(k)); alpha = 0 gives q_d itself."""
    rng = np.random.default_rng(3)
    q_d, q = rng.standard_normal((6, 2)), rng.standard_normal(2)
    alpha = 0.7
    q_ref = reference_trajectory(q_d, q, alpha)
    for p in range(1, 6):
        np.testing.assert_allclose(q_ref[p - 1], q_d[p] - alpha**p * (q_d[0] - q), rtol=1e-14)
    np.testing.assert_array_equal(reference_trajectory(q_d, q, 0.0), q_d[1:])
