"""Full computed-torque control: the stronger baseline (Reading 12)."""

from __future__ import annotations

import numpy as np

from irp6_mj.control.base import JointPdController


class ComputedTorqueController(JointPdController):
    """tau = M(q) (qdd_d + Kp e + Kv e_dot) + N(q, qd) + G(q) + F(q, qd).

    Args:
        dynamics: the dynamics-terms function, evaluated at the measured state each step.
        Ts: control period [s].
        gains: diagonal gains Kp [1/s^2] and Kv [1/s], one per joint of the arm.
    """

    name = "computed-torque"

    def compute(self, k: int, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        M, N, G, F = self.dynamics(q, qd)
        e = self.ref.q[k] - q
        ed = self.ref.qd[k] - qd
        return M @ (self.ref.qdd[k] + self._kp * e + self._kv * ed) + N + G + F
