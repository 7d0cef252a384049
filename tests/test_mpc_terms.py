"""The terms of :mod:`irp6_mj.control.mpc.terms` summed by the problem: the QP is eq. 12
evaluated by rolling a plan out."""

from __future__ import annotations

import numpy as np
from mpc_reference import condensed_qp_by_hand, increment_response, rollout

from irp6_mj.control.mpc import Prediction, default_problem


def _random_spd(rng: np.random.Generator, n: int) -> np.ndarray:
    R = rng.standard_normal((n, n))
    return R @ R.T + n * np.eye(n)


def test_condensed_qp_is_eq_12_evaluated_by_simulation():
    """0.5 z'Hz + f'z differs from the cost of eq. 12, computed by rolling the plan out, by
    a constant; the rows are the inputs, increments and outputs of that rollout."""
    rng = np.random.default_rng(4)
    n, Np, Nu, Ts = 2, 6, 3, 0.01
    Minv = np.array([np.linalg.inv(_random_spd(rng, n)) for _ in range(Np)])
    q0, qd0, u_prev = rng.standard_normal(n), rng.standard_normal(n), rng.uniform(-5, 5, n)
    bias = rng.standard_normal((Np, n))
    psi, lam, tau = np.array([300.0, 700.0]), np.array([1e-4, 3e-4]), np.array([50.0, 20.0])
    q_ref = rng.standard_normal((Np, n))
    free = rollout(q0, qd0, Minv, u_prev - bias, Ts)
    problem = default_problem(psi=psi, lam=lam, du_max=0.5 * tau, q_min=-np.ones(n), q_max=np.ones(n),
                              slack_penalty=1e5, slack_quadratic=1e3)  # fmt: skip
    ThS = increment_response(Minv, Ts, Nu) * np.tile(tau, Nu)
    qp = problem.qp(Prediction.evaluated(ThS, free.q, q_ref, u_prev, tau, Np, Nu))
    by_hand = condensed_qp_by_hand(increment_response(Minv, Ts, Nu), free.q, q_ref, u_prev, psi=psi, lam=lam,
                                   tau_max=tau, du_max=0.5 * tau, q_min=-np.ones(n), q_max=np.ones(n))  # fmt: skip
    for a, b in zip(qp[:5], by_hand, strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12 * np.abs(b).max())

    def eq12(z):
        du = z.reshape(Nu, n) * tau
        u = u_prev + np.cumsum(np.vstack([du, np.zeros((Np - Nu, n))]), axis=0)
        y = rollout(q0, qd0, Minv, u - bias, Ts).q
        return float(np.sum(psi * (q_ref - y) ** 2) + np.sum(lam * du**2)), u, y

    zs = rng.standard_normal((4, n * Nu))
    consts = [eq12(z)[0] - qp.cost(z) for z in zs]
    np.testing.assert_allclose(consts, consts[0], rtol=1e-9)
    _, u, y = eq12(zs[0])
    rows = qp.rows(zs[0])
    nU = n * Nu
    np.testing.assert_allclose(rows[nU : 2 * nU] + np.tile(u_prev / tau, Nu), (u[:Nu] / tau).ravel(), atol=1e-12)
    np.testing.assert_allclose(rows[qp.output_rows] + free.q.ravel(), y.ravel(), atol=1e-12)
    np.testing.assert_allclose(qp.upper[:nU], np.tile(0.5, nU))


def test_the_bounds_a_term_keeps_between_steps_are_read_only():
    """The output and input bounds and the input rows' matrix are made once per horizon
    and handed out at every step: they are read-only, so an engine that wrote into one
    step's bounds could not change the problem of every later step, and the second step
    gets the same values as the first."""
    import pytest

    from irp6_mj.control.mpc import InputBounds, OutputBounds

    n, Np, Nu = 2, 5, 2
    tau = np.array([50.0, 20.0])
    problem = default_problem(psi=np.ones(n), lam=np.full(n, 1e-4), du_max=tau, q_min=np.array([-1.0, -2.0]),
                              q_max=np.array([1.0, 3.0]), slack_penalty=1e5, slack_quadratic=1e3)  # fmt: skip
    pred = Prediction.evaluated(np.zeros((n * Np, n * Nu)), np.zeros((Np, n)), np.zeros((Np, n)), np.zeros(n), tau,
                                Np, Nu)  # fmt: skip
    for term, kept in ((OutputBounds, ("lo", "hi")), (InputBounds, ("G", "lo", "hi"))):
        first = problem.term(term).part(pred).rows
        for name in kept:
            a = getattr(first, name)
            with pytest.raises(ValueError, match="read-only"):
                a[0] = 99.0
        again = problem.term(term).part(pred).rows
        for name in kept:
            np.testing.assert_array_equal(getattr(again, name), getattr(first, name))
    for steps in (Np, Np + 2):  # each horizon its own tiling
        p = Prediction.evaluated(np.zeros((n * steps, n * Nu)), np.zeros((steps, n)), np.zeros((steps, n)),
                                 np.zeros(n), tau, steps, Nu)  # fmt: skip
        lo, hi = problem.term(OutputBounds).part(p).rows[3:5]
        np.testing.assert_array_equal(lo, np.tile([-1.0, -2.0], steps))
        np.testing.assert_array_equal(hi, np.tile([1.0, 3.0], steps))
    hard = default_problem(psi=np.ones(n), lam=np.full(n, 1e-4), du_max=tau, q_min=-np.ones(n), q_max=np.ones(n),
                           slack_penalty=1e5, slack_quadratic=1e3, soft=False)  # fmt: skip
    assert problem.term(OutputBounds).soft is True and hard.term(OutputBounds).soft is False
    assert hard.term(OutputBounds).part(pred).rows.soft is False
