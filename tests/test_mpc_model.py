"""The prediction of :mod:`irp6_mj.control.mpc.model` (eq. 8-9, 13): the zero-order hold,
the time-varying response against a forward simulation, and the segmented horizon against
the general prediction."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
from mpc_reference import increment_response, prediction_matrices, rollout, zoh

from irp6_mj.control.mpc.model import SegmentedHorizon


def _random_spd(rng: np.random.Generator, n: int) -> np.ndarray:
    R = rng.standard_normal((n, n))
    return R @ R.T + n * np.eye(n)


def test_zoh_closed_form_equals_the_matrix_exponential():
    """The double integrator's zero-order hold in closed form equals expm of Van Loan's matrix."""
    rng = np.random.default_rng(0)
    n, Ts = 3, 0.01
    M = _random_spd(rng, n)
    Ad, Bd = zoh(M, Ts)
    aug = np.zeros((3 * n, 3 * n))  # expm of [[A, B], [0, 0]] (Van Loan)
    aug[:n, n : 2 * n] = np.eye(n)
    aug[n : 2 * n, 2 * n :] = np.linalg.inv(M)
    E = scipy.linalg.expm(aug * Ts)
    np.testing.assert_allclose(Ad, E[: 2 * n, : 2 * n], rtol=0, atol=1e-14)
    np.testing.assert_allclose(Bd, E[: 2 * n, 2 * n :], rtol=1e-12, atol=1e-16)


def _simulate(q0, qd0, Minv_steps, torques, Ts):
    """Step-by-step exact ZOH of the double integrator with a model per step."""
    q, qd, out = q0.copy(), qd0.copy(), []
    for Minv, w in zip(Minv_steps, torques, strict=True):
        a = Minv @ w
        q = q + Ts * qd + 0.5 * Ts**2 * a
        qd = qd + Ts * a
        out.append((q.copy(), qd.copy()))
    return np.array([o[0] for o in out]), np.array([o[1] for o in out])


def test_time_varying_prediction_matches_a_forward_simulation():
    """rollout and increment_response against the linearised models stepped one by one."""
    rng = np.random.default_rng(1)
    n, Np, Nu, Ts = 3, 9, 4, 0.01
    Minv = np.array([np.linalg.inv(_random_spd(rng, n)) for _ in range(Np)])
    q0, qd0 = rng.standard_normal(n), rng.standard_normal(n)
    w = rng.standard_normal((Np, n))
    r = rollout(q0, qd0, Minv, w, Ts)
    q_ref, qd_ref = _simulate(q0, qd0, Minv, w, Ts)
    np.testing.assert_allclose(r.q, q_ref, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(r.qd, qd_ref, rtol=1e-12, atol=1e-14)
    # Theta: the response to increments du(0..Nu-1), each held from its step on.
    du = rng.standard_normal((Nu, n))
    held = np.cumsum(np.vstack([du, np.zeros((Np - Nu, n))]), axis=0)
    q_du, _ = _simulate(np.zeros(n), np.zeros(n), Minv, held, Ts)
    Theta = increment_response(Minv, Ts, Nu)
    np.testing.assert_allclose(Theta @ du.ravel(), q_du.ravel(), rtol=1e-12, atol=1e-15)


def test_time_varying_prediction_reduces_to_the_time_invariant_one():
    """With one model on every step the time-varying Theta is the time-invariant one of eq. 13."""
    rng = np.random.default_rng(2)
    n, Np, Nu, Ts = 3, 7, 3, 0.01
    M = _random_spd(rng, n)
    Ad, Bd = zoh(M, Ts)
    _, _, Theta = prediction_matrices(Ad, Bd, Np, Nu)
    Minv = np.broadcast_to(np.linalg.inv(M), (Np, n, n))
    np.testing.assert_allclose(increment_response(Minv, Ts, Nu), Theta, rtol=1e-12, atol=1e-16)


def test_segmented_horizon_equals_the_general_prediction():
    """The fast piecewise-constant form against increment_response / rollout, positions and
    velocities, on random segment layouts."""
    rng = np.random.default_rng(11)
    for n, Np, Nu, starts in ((3, 12, 4, [0, 3, 7]), (2, 9, 9, [0]), (1, 10, 2, [0, 1, 2, 3, 9])):
        sh = SegmentedHorizon(Np, Nu, 0.02, np.array(starts))
        Ms = np.array([np.linalg.inv(_random_spd(rng, n)) for _ in starts])
        seg = np.searchsorted(starts, np.arange(Np), side="right") - 1
        np.testing.assert_allclose(sh.theta(Ms), increment_response(Ms[seg], 0.02, Nu), rtol=1e-12, atol=1e-16)
        w, q0, qd0 = rng.standard_normal((len(starts), n)), rng.standard_normal(n), rng.standard_normal(n)
        r, f = rollout(q0, qd0, Ms[seg], w[seg], 0.02), sh.free(q0, qd0, Ms, w)
        np.testing.assert_allclose(f.q, r.q, rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(f.qd, r.qd, rtol=1e-12, atol=1e-14)
        du = rng.standard_normal((Nu, n))
        held = np.cumsum(np.vstack([du, np.zeros((Np - Nu, n))]), axis=0)
        rv = rollout(np.zeros(n), np.zeros(n), Ms[seg], held, 0.02)
        np.testing.assert_allclose(sh.theta(Ms, velocity=True) @ du.ravel(), rv.qd.ravel(), rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize("starts", [[], [1, 4], [0, 4, 4], [0, 6, 3], [0, 12]])
def test_segmented_horizon_rejects_bad_segments(starts):
    """Segment starts that do not rise from 0 below Np are refused, naming the rule."""
    with pytest.raises(ValueError, match="segment starts must rise from 0 below Np = 12"):
        SegmentedHorizon(12, 3, 0.01, np.array(starts, dtype=int))
