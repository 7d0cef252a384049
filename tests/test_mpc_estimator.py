"""The input-disturbance estimate of :mod:`irp6_mj.control.mpc.estimator`."""

from __future__ import annotations

import numpy as np

from irp6_mj.control.mpc import disturbance_update


def _random_spd(rng: np.random.Generator, n: int) -> np.ndarray:
    R = rng.standard_normal((n, n))
    return R @ R.T + n * np.eye(n)


def test_disturbance_update_formula():
    """d + g (M (qd - qd_prev) / Ts - (u - b + d)); at g = 1 the estimate alone explains the
    measured velocity change."""
    rng = np.random.default_rng(5)
    n, Ts, g = 3, 0.01, 0.4
    d, qd, qd_prev, u, b = (rng.standard_normal(n) for _ in range(5))
    M = _random_spd(rng, n)
    expected = d + g * (M @ (qd - qd_prev) / Ts - (u - b + d))
    np.testing.assert_allclose(disturbance_update(d, qd, qd_prev, u, M, b, Ts, g), expected, rtol=1e-14)
    # Dead-beat (g = 1): the new estimate alone explains the measured velocity change.
    d1 = disturbance_update(d, qd, qd_prev, u, M, b, Ts, 1.0)
    np.testing.assert_allclose(qd_prev + Ts * np.linalg.solve(M, u - b + d1), qd, rtol=1e-12)
