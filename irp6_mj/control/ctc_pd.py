"""CTC-PD of eq. 7: PD on the error, scaled by M(q0), plus the constant N0 + F0 + G0."""

from __future__ import annotations

import numpy as np

from irp6_mj.control.base import JointPdController
from irp6_mj.control.params import PdGains
from irp6_mj.model.dynamics import MujocoDynamics


class CtcPdController(JointPdController):
    """tau = M(q0) (Kp e + Kv e_dot) + N(q0, qd0) + F(q0, qd0) + G(q0), q0 = qd0 = 0.

    There is no desired-acceleration feedforward (Reading 12).

    Args:
        dynamics: the dynamics-terms function.
        Ts: control period [s].
        gains: diagonal gains Kp [1/s^2] and Kv [1/s], one per joint of the arm.
    """

    name = "ctc-pd"

    def __init__(self, dynamics: MujocoDynamics, Ts: float, gains: PdGains) -> None:
        super().__init__(dynamics, Ts, gains)
        lin = self.linearisation()
        self.M0 = lin.M  # (n, n)
        self.bias0 = lin.N + lin.F + lin.G  # (n,)

    def compute(self, k: int, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        e = self.ref.q[k] - q
        ed = self.ref.qd[k] - qd
        return self.M0 @ (self._kp * e + self._kv * ed) + self.bias0
