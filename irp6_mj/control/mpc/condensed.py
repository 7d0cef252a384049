"""The condensed QP of eq. 10-13, built plainly: a record any QP solver can take.

Decision variables (eq. 10): the input increments du(k), ..., du(k+Nu-1) of the n
controlled joints, du = 0 from step k+Nu on, scaled by the torque limits,
z = dU / tau_max (so every variable is of order one). The inputs are (eq. 11)
u(k+l) = u(k-1) + sum_{m<=l} du(k+m), and the predicted outputs (eq. 13)
Y = y_free + Theta dU, where y_free is the response with u held at u(k-1).

Cost (eq. 12, with the reference trajectory of :func:`reference_trajectory` in place of
q_d):

.. math::

    J = \\sum_{p=1}^{N_p} \\| q_{ref}(k+p) - y(k+p) \\|^2_\\psi
      + \\sum_{l=0}^{N_u-1} \\| \\Delta u(k+l) \\|^2_\\lambda
      = \\tfrac12 z^T H z + f^T z + \\text{const},

    H = 2 (\\Theta_S^T \\Psi \\Theta_S + \\Lambda_S), \\quad
    f = 2 \\Theta_S^T \\Psi (y_{free} - q_{ref}),

with Theta_S = Theta diag(tau_max) and Lambda_S = diag(lambda tau_max^2).
Constraints (eq. 12), in the order of the rows of ``[z; A z]``:

1. increments: -du_max <= du <= du_max (simple bounds on z);
2. inputs (eq. 5): -tau_max <= u(k-1) + J dU <= tau_max, J lower block-triangular ones;
3. outputs (Table 1): q_min <= Y <= q_max.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


class CondensedQp(NamedTuple):
    """minimise ``0.5 z' H z + f' z`` subject to ``lower <= [z; A z] <= upper``.

    Attributes:
        H: Hessian, (nU, nU), nU = n Nu, symmetric positive definite.
        f: linear term, (nU,).
        A: rows [inputs (nU); outputs (nY)], nY = n Np, (nU + nY, nU).
        lower, upper: bounds on [z (nU); inputs (nU); outputs (nY)], (2 nU + nY,).
        n: controlled joints.
        Np: prediction horizon [steps].
        Nu: control horizon [steps].
    """

    H: np.ndarray
    f: np.ndarray
    A: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    n: int
    Np: int
    Nu: int

    @property
    def output_rows(self) -> slice:
        """The output rows (eq. 13) within ``[z; A z]``."""
        nU = self.n * self.Nu
        return slice(2 * nU, 2 * nU + self.n * self.Np)

    def rows(self, z: np.ndarray) -> np.ndarray:
        """The values ``[z; A z]`` that ``lower`` and ``upper`` bound."""
        return np.concatenate([z, self.A @ z])

    def violation(self, z: np.ndarray) -> np.ndarray:
        """How far each row of ``[z; A z]`` lies outside its bounds (>= 0)."""
        r = self.rows(z)
        return np.maximum(self.lower - r, 0.0) + np.maximum(r - self.upper, 0.0)

    def output_violation(self, z: np.ndarray) -> np.ndarray:
        """Largest predicted violation of Table 1 over the horizon, per joint [rad], (n,)."""
        return self.violation(z)[self.output_rows].reshape(self.Np, self.n).max(axis=0)

    def side_violation(self, z: np.ndarray) -> np.ndarray:
        """Largest predicted violation over the horizon of each joint's upper limit (row 0)
        and lower limit (row 1) [rad], (2, n), >= 0."""
        nU = self.n * self.Nu
        y = self.A[nU:] @ z  # (nY,) the outputs' parts that z moves
        out = np.empty((2, self.n))
        np.max((y - self.upper[2 * nU :]).reshape(self.Np, self.n), axis=0, out=out[0])
        np.max((self.lower[2 * nU :] - y).reshape(self.Np, self.n), axis=0, out=out[1])
        return np.maximum(out, 0.0, out=out)

    def cost(self, z: np.ndarray) -> float:
        """``0.5 z' H z + f' z``."""
        return float(0.5 * z @ self.H @ z + self.f @ z)


def smoothing_factor(Ts: float, T_ref: float) -> float:
    """alpha = exp(-Ts / T_ref) of the reference trajectory (0 for T_ref = 0)."""
    return 0.0 if T_ref == 0 else float(np.exp(-Ts / T_ref))


def reference_trajectory(q_d: np.ndarray, q: np.ndarray, alpha: float) -> np.ndarray:
    """q_ref(k+p) = q_d(k+p) - alpha^p (q_d(k) - q(k)), p = 1..Np [rad].

    Args:
        q_d: desired positions at steps k..k+Np, (Np + 1, n).
        q: measured positions at step k, (n,).
        alpha: smoothing factor in [0, 1) (:func:`smoothing_factor`).

    Returns:
        (Np, n).
    """
    Np = q_d.shape[0] - 1
    return q_d[1:] - (alpha ** np.arange(1, Np + 1))[:, None] * (q_d[0] - q)


def input_sum_matrix(n: int, Nu: int) -> np.ndarray:
    """J of eq. 12: u(k+l) - u(k-1) = (J dU)_l, lower block-triangular identities, (nU, nU)."""
    return np.kron(np.tril(np.ones((Nu, Nu))), np.eye(n))


class CondensedQpBuilder:
    """The QP of the module docstring, with the parts that never change computed once
    (the engines build one per controller; :func:`build_condensed_qp` is the one-off form).

    Args: the keyword arguments of :func:`build_condensed_qp`, and the horizons.
    """

    def __init__(self, *, n: int, Np: int, Nu: int, psi: np.ndarray, lam: np.ndarray, tau_max: np.ndarray,
                 du_max: np.ndarray, q_min: np.ndarray, q_max: np.ndarray) -> None:  # fmt: skip
        self.n, self.Np, self.Nu = n, Np, Nu
        self.tau_max = np.asarray(tau_max, float)
        self.S = np.tile(self.tau_max, Nu)  # (nU,)
        self.Psi = np.tile(np.asarray(psi, float), Np)  # (nY,)
        self.Lam = np.diag(np.tile(np.asarray(lam, float), Nu) * self.S**2)  # (nU, nU)
        self.L = input_sum_matrix(n, Nu)
        self.dz = np.tile(np.asarray(du_max, float) / self.tau_max, Nu)
        self.y_min, self.y_max = np.tile(q_min, Np), np.tile(q_max, Np)

    def build(self, Theta: np.ndarray, y_free: np.ndarray, q_ref: np.ndarray, u_prev: np.ndarray) -> CondensedQp:
        """The QP for one step (as :func:`build_condensed_qp`)."""
        nY = self.n * self.Np
        ThS = Theta * self.S
        PT = ThS.T * self.Psi  # (nU, nY)
        H = 2.0 * (PT @ ThS + self.Lam)
        H = 0.5 * (H + H.T)
        y_free = np.reshape(y_free, nY)
        f = 2.0 * PT @ (y_free - np.reshape(q_ref, nY))
        ut = np.tile(u_prev / self.tau_max, self.Nu)
        lower = np.concatenate([-self.dz, -1.0 - ut, self.y_min - y_free])
        upper = np.concatenate([self.dz, 1.0 - ut, self.y_max - y_free])
        return CondensedQp(H=H, f=f, A=np.vstack([self.L, ThS]), lower=lower, upper=upper, n=self.n, Np=self.Np,
                           Nu=self.Nu)  # fmt: skip


def build_condensed_qp(
    Theta: np.ndarray,
    y_free: np.ndarray,
    q_ref: np.ndarray,
    u_prev: np.ndarray,
    *,
    psi: np.ndarray,
    lam: np.ndarray,
    tau_max: np.ndarray,
    du_max: np.ndarray,
    q_min: np.ndarray,
    q_max: np.ndarray,
) -> CondensedQp:
    """The QP of the module docstring, dense, every row present.

    Args:
        Theta: increment response, (n Np, n Nu) (:func:`~irp6_mj.control.mpc.model.increment_response`).
        y_free: free response y(k+1..k+Np) with u held at u(k-1) [rad], (Np, n) or (n Np,).
        q_ref: reference trajectory [rad], (Np, n) or (n Np,).
        u_prev: the input u(k-1) [N m], (n,).
        psi: output weights [1/rad^2], (n,).
        lam: increment weights [1/(N m)^2], (n,).
        tau_max: torque limits (eq. 5) [N m], (n,).
        du_max: increment bounds [N m], (n,).
        q_min, q_max: Table 1 limits [rad], (n,).
    """
    n = len(u_prev)
    nY, nU = Theta.shape
    builder = CondensedQpBuilder(n=n, Np=nY // n, Nu=nU // n, psi=psi, lam=lam, tau_max=tau_max, du_max=du_max,
                                 q_min=q_min, q_max=q_max)  # fmt: skip
    return builder.build(Theta, y_free, q_ref, u_prev)
