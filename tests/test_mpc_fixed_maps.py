"""The fixed-model engine's maps (control/mpc/fixed_maps.py), against the step's QP and the
estimator computed here: the work vector W xi + reference terms holds the input of the
unconstrained optimum, the optimum, every row's excess over its bounds there and the
updated disturbance."""

from __future__ import annotations

import numpy as np
import pytest

from irp6_mj.control.mpc import MpcController
from irp6_mj.control.mpc.condensed import reference_trajectory, smoothing_factor
from irp6_mj.control.mpc.fixed_maps import StateLayout, compile_maps
from irp6_mj.control.mpc.model import SegmentedHorizon
from irp6_mj.control.mpc.problem import Part
from irp6_mj.control.sets import parameter_set
from irp6_mj.model.dynamics import MujocoDynamics


@pytest.fixture(scope="module")
def dyn(model):
    return MujocoDynamics(model)


def test_state_layout_tiles_xi():
    """xi = [q (nv); qd (nv); u (n); d - b0 (n); qd(k-1) (nv)], each part once, in order."""
    x = StateLayout.of(6, 3)
    parts = [x.q, x.qd, x.u, x.dm, x.qd_prev]
    assert [p.stop - p.start for p in parts] == [6, 6, 3, 3, 6] and x.size == 24
    assert (
        all(a.stop == b.start for a, b in zip(parts[:-1], parts[1:], strict=True))
        and parts[0].start == 0
        and parts[-1].stop == 24
    )


class _LinearCost:
    """A constant linear cost c'z (a term of one's own): the QP's c, so z0 has a constant part."""

    reads = ()

    def __init__(self, c: np.ndarray) -> None:
        self.c = c

    def part(self, pred):
        return Part(c=self.c)


@pytest.mark.parametrize("joints", [np.arange(6), np.array([3, 4, 5])], ids=["six", "wrist"])
def test_work_vector_is_the_unconstrained_optimum_its_rows_and_the_disturbance_update(dyn, joints):
    """At a random state and window: w[:n] = u(k-1) + tau_max z0[:n], w[n:n+nU] = z0 =
    -H^-1 (f + c) (f = F theta of eq. 12, theta's free response, reference and input computed
    here from eq. 13 and the filter; c a constant linear cost added to the problem), then
    G z0 + E theta - hi on the rows in order, lo - (G z0 + E theta) on [outputs; box;
    inputs] (lo, hi from the limits here), and d - b0 after one estimator update (the first
    step of a run, no previous velocity: d - b0 as it was). Without the constant terms, the
    reference terms are the part linear in the window alone."""
    ps = parameter_set("paper")
    params = ps.mpc if joints.size == 6 else ps.hybrid.mpc  # the hybrid's wrist weights for joints 4-6
    mpc = MpcController(dyn, ps.Ts, params, joints=joints).mpc
    n, Np, Nu, nv, Ts = joints.size, mpc.Np, mpc.Nu, 6, ps.Ts
    init = mpc.linearisation.initial
    M0 = init.M[0]
    alpha = smoothing_factor(Ts, params.T_ref)
    gain = 0.7
    c = np.random.default_rng(5).uniform(-1e3, 1e3, n * Nu)
    problem = mpc.problem.with_term(_LinearCost(c))
    maps = compile_maps(problem, joints, nv, Np, Nu, Ts, mpc.tau_max, alpha, init.Minv_s, M0, gain)
    x, nU = maps.xi, n * Nu
    rng = np.random.default_rng(3)
    xi = rng.uniform(-0.5, 0.5, x.size) * np.r_[np.ones(2 * nv), 50.0 * np.ones(2 * n), np.ones(nv)]
    win = rng.uniform(-1.0, 1.0, (Np + 1, n))
    q, qd, u, dm, qdp = (xi[s] for s in (x.q, x.qd, x.u, x.dm, x.qd_prev))
    hz = SegmentedHorizon(Np, Nu, Ts, np.array([0]))
    ThS = hz.theta(init.Minv_s) * np.tile(mpc.tau_max, Nu)
    psi, lam = np.tile(mpc.psi, Np), np.tile(mpc.lam * mpc.tau_max**2, Nu)
    H = 2.0 * ThS.T @ (psi[:, None] * ThS) + np.diag(2.0 * lam)  # eq. 12
    J = np.kron(np.tril(np.ones((Nu, Nu))), np.eye(n))
    dz = np.tile(mpc.du_max / mpc.tau_max, Nu)  # the increment bounds, then eq. 5, then Table 1
    lo = np.concatenate([-dz, -np.ones(n * Nu), np.tile(mpc.q_min, Np)])
    hi = np.concatenate([dz, np.ones(n * Nu), np.tile(mpc.q_max, Np)])
    for W, first in ((maps.W0T, True), (maps.WT, False)):
        # the estimator's update (none on a run's first step), then theta's data from eq. 13 and the filter
        d = dm if first else dm + gain * (M0 @ (qd[joints] - qdp[joints]) / Ts - (u + dm))
        y_free = hz.free(q[joints], qd[joints], init.Minv_s, (u + d)[None]).q.reshape(-1)
        q_ref = reference_trajectory(win, q[joints], alpha).reshape(-1)
        z0 = -np.linalg.solve(H, 2.0 * ThS.T @ (psi * (y_free - q_ref)) + c)
        rows = np.concatenate([z0, np.tile(u / mpc.tau_max, Nu) + J @ z0, y_free + ThS @ z0])  # [box; inputs; outputs]
        w = xi @ W + maps.window_terms(win.reshape(1, -1))[0]
        np.testing.assert_allclose(w[n : n + nU], z0, rtol=1e-7, atol=1e-9 * np.abs(z0).max())
        np.testing.assert_allclose(w[:n], u + mpc.tau_max * z0[:n], rtol=1e-9, atol=1e-6)
        nc, scale = rows.size, np.abs(rows).max()
        np.testing.assert_allclose(w[n + nU : n + nU + nc], rows - hi, rtol=1e-7, atol=1e-8 * scale)
        order = np.r_[np.arange(2 * nU, nc), np.arange(2 * nU)]  # [outputs; box; inputs]
        np.testing.assert_allclose(w[n + nU + nc : n + nU + 2 * nc], (lo - rows)[order], rtol=1e-7, atol=1e-8 * scale)
        np.testing.assert_allclose(w[n + nU + 2 * nc : n + nU + 2 * nc + n], d, rtol=1e-9, atol=1e-9)
    window = win.reshape(1, -1)
    linear = maps.window_terms(window) - maps.window_terms(np.zeros_like(window))
    np.testing.assert_allclose(
        maps.window_terms(window, constant=False), linear, rtol=1e-9, atol=1e-9 * np.abs(linear).max()
    )
