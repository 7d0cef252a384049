"""Full computed-torque control: the stronger baseline (NOTES 12)."""

from __future__ import annotations

import numpy as np

from irp6_mj.config import PdGains
from irp6_mj.controllers.base import Controller
from irp6_mj.dynamics import MujocoDynamics
from irp6_mj.params import NJ


class ComputedTorqueController(Controller):
    """tau = M(q) (qdd_d + Kp e + Kv e_dot) + N(q, qd) + G(q) + F(q, qd).

    Args:
        dynamics: the dynamics-terms function, evaluated at the measured state each step.
        Ts: control period [s].
        gains: diagonal gains Kp [1/s^2] and Kv [1/s], six each.
    """

    name = "computed-torque"

    def __init__(self, dynamics: MujocoDynamics, Ts: float, gains: PdGains) -> None:
        super().__init__(dynamics, Ts)
        self.set_gains(gains)

    def set_gains(self, gains: PdGains) -> None:
        """Replace Kp, Kv (validated: six non-negative entries each)."""
        self.gains = gains.validated(NJ, self.name)
        self._kp = np.asarray(self.gains.kp)
        self._kv = np.asarray(self.gains.kv)

    def compute(self, k: int, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        M, N, G, F = self.dynamics(q, qd)
        e = self.ref.q[k] - q
        ed = self.ref.qd[k] - qd
        return M @ (self.ref.qdd[k] + self._kp * e + self._kv * ed) + N + G + F
