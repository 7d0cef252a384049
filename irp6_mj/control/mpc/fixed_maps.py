"""The fixed-model engine's maps (:mod:`~irp6_mj.control.mpc.fixed`), compiled once from the
problem's parametric QP (:meth:`~irp6_mj.control.mpc.problem.MpcProblem.parametric`).

With the model fixed, a step's data is affine in the state vector

.. math:: \\xi = [q;\\ \\dot q;\\ u(k-1);\\ d - b_0;\\ \\dot q(k-1)]

and the desired window q_d(k .. k+Np): theta = [xi; window]. The maps from theta to the
free response, the reference trajectory and the previous input are taken from the functions
the time-varying engine evaluates (:func:`~irp6_mj.control.mpc.problem.linear_map`), so
the problem's terms give H, F, c and the rows G, E, lo, hi of the QP in theta. From them:
the unconstrained optimum z0 = K theta + z0c, and the product W (with the disturbance
update of the estimator folded in) that takes xi to the engine's work vector (the input if
z0 is the answer, z0, and every row's excess over its bounds at z0), less the reference
terms, which the engine adds per step.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from irp6_mj.control.mpc.condensed import reference_trajectory
from irp6_mj.control.mpc.estimator import disturbance_update
from irp6_mj.control.mpc.model import SegmentedHorizon
from irp6_mj.control.mpc.problem import MpcProblem, ParametricQp, Prediction, linear_map


class StateLayout(NamedTuple):
    """Where each part of xi lies (nv the arm's joints, n the MPC's)."""

    q: slice
    qd: slice
    u: slice
    dm: slice  # d - b0
    qd_prev: slice
    size: int

    @classmethod
    def of(cls, nv: int, n: int) -> StateLayout:
        size = 3 * nv + 2 * n
        return cls(slice(0, nv), slice(nv, 2 * nv), slice(2 * nv, 2 * nv + n), slice(2 * nv + n, 2 * nv + 2 * n),
                   slice(2 * nv + 2 * n, size), size)  # fmt: skip


class FixedMaps(NamedTuple):
    """The engine's matrices (module docstring).

    Attributes:
        qp: the parametric QP in theta = [xi; window].
        Cc: its rows' matrix G (rows, nU).
        tau_max: the torque limits [N m] (n,).
        xi: the layout of xi.
        z0c: z0's constant part (nU,). Kwin: its map from the window (nU, (Np + 1) n).
        Ewin: the rows' map from the window (rows, (Np + 1) n).
        perm_lo: the order of the rows in the lower-bound part of w, [outputs; box; inputs].
        W0T, WT: W transposed (xi -> the part of w linear in xi), on a run's first step (no
            previous velocity, so no disturbance update) and after it.
    """

    qp: ParametricQp
    Cc: np.ndarray
    tau_max: np.ndarray
    xi: StateLayout
    z0c: np.ndarray
    Kwin: np.ndarray
    Ewin: np.ndarray
    perm_lo: np.ndarray
    W0T: np.ndarray
    WT: np.ndarray

    def window_terms(self, win: np.ndarray, constant: bool = True) -> np.ndarray:
        """The reference terms of the work vector for desired windows ``win`` (K, (Np + 1) n),
        (K, W's rows); without ``constant``, their part linear in ``win`` alone."""
        n = self.tau_max.size
        zr = win @ self.Kwin.T + (self.z0c if constant else 0.0)  # (K, nU): z0's reference term
        cz = zr @ self.Cc.T + win @ self.Ewin.T
        hi, lo = (self.qp.hi, self.qp.lo) if constant else (0.0, 0.0)
        return np.hstack([
            self.tau_max * zr[:, :n], zr, cz - hi, (lo - cz)[:, self.perm_lo], np.zeros((win.shape[0], n)),
        ])  # fmt: skip


def compile_maps(problem: MpcProblem, joints: np.ndarray, nv: int, Np: int, Nu: int, Ts: float, tau_max: np.ndarray,
                 alpha: float, Minv0: np.ndarray, M0: np.ndarray, gain: float) -> FixedMaps:  # fmt: skip
    """The maps of the module docstring for the MPC of ``joints`` (n) of an arm of ``nv``
    joints: horizons [steps], control period [s], torque limits [N m] (n,), the reference
    filter's alpha, the fixed model's M0^-1 (1, n, n) and M0 (n, n), the estimator's gain."""
    J, n = joints, joints.size
    nU = n * Nu
    x = StateLayout.of(nv, n)
    nxi = x.size
    m = nxi + (Np + 1) * n
    horizon = SegmentedHorizon(Np, Nu, Ts, np.array([0]))
    # The maps from theta, taken from the functions the time-varying engine evaluates: the free response (the held
    # torque u_prev - b0 + d = u_prev + (d - b0)), the reference trajectory, the previous input.
    pred = Prediction(
        ThS=horizon.theta(Minv0) * np.tile(tau_max, Nu),
        y_free=linear_map(lambda t: horizon.free(t[x.q][J], t[x.qd][J], Minv0, (t[x.u] + t[x.dm])[None]).q, m),
        q_ref=linear_map(lambda t: reference_trajectory(t[nxi:].reshape(Np + 1, n), t[x.q][J], alpha), m),
        u_prev=linear_map(lambda t: t[x.u], m), tau_max=tau_max, Np=Np, Nu=Nu,
    )  # fmt: skip
    pqp = problem.parametric(pred)
    H, Cc = pqp.H, pqp.G  # rows c = Cc z + E theta in [lo, hi]
    K = -np.linalg.solve(H, pqp.F)  # z0 = K theta + z0c
    z0c = -np.linalg.solve(H, pqp.c)
    Kxi, Kwin = K[:, :nxi], K[:, nxi:]
    Cx = Cc @ Kxi + pqp.E[:, :nxi]  # c(z0) = Cx xi + (the reference part)
    nc = Cc.shape[0]
    perm_lo = np.concatenate([np.arange(2 * nU, nc), np.arange(2 * nU)])
    Eu, Edm = np.eye(nxi)[x.u], np.eye(nxi)[x.dm]  # the rows of xi that select u_prev, d - b0
    W0 = np.vstack([Eu + tau_max[:, None] * Kxi[:n], Kxi, Cx, -Cx[perm_lo], Edm])

    # The disturbance update of the estimator, folded in: the product with xi (new q, qd; old u_prev, d - b0,
    # qd_prev) sees the updated d - b0 (the bias b0 cancels).
    def updated(xi: np.ndarray) -> np.ndarray:
        out = xi.copy()
        out[x.dm] = disturbance_update(xi[x.dm], xi[x.qd][J], xi[x.qd_prev][J], xi[x.u], M0, np.zeros(n), Ts, gain)
        return out

    W = W0 @ linear_map(updated, nxi)
    return FixedMaps(
        pqp, Cc, tau_max, x, z0c, Kwin, pqp.E[:, nxi:], perm_lo, np.ascontiguousarray(W0.T), np.ascontiguousarray(W.T)
    )
