"""The condensed QP of one step (eq. 10-13) as a record any QP solver can take, and the
reference trajectory that stands in for q_d in its cost.

:mod:`~irp6_mj.control.mpc.problem` defines the QP (its terms and their equations) and
builds this record; its rows ``[z; A z]`` are the increments (simple bounds on z), the
inputs (eq. 5) and the outputs (Table 1), in that order.
"""

from __future__ import annotations

from functools import lru_cache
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
        q: where the reference starts at step k, (n,): the measured positions, or their
            projection onto Table 1 (:meth:`~irp6_mj.control.mpc.core.LinearMpc.filter_start`).
        alpha: smoothing factor in [0, 1) (:func:`smoothing_factor`).

    Returns:
        (Np, n).
    """
    return q_d[1:] - _powers(alpha, q_d.shape[0] - 1) * (q_d[0] - q)


@lru_cache(maxsize=16)
def _powers(alpha: float, Np: int) -> np.ndarray:
    """alpha^p, p = 1..Np, as a column (Np, 1), read-only (the same every step)."""
    out = (alpha ** np.arange(1, Np + 1))[:, None]
    out.flags.writeable = False
    return out
