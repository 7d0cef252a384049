"""The hybrid's coupling prediction: the torque the PD joints' motion exerts on the MPC joints.

Rows w (the MPC joints) of the arm's dynamics M qdd + b = tau read

.. math::

    M_{ww} \\ddot q_w + b_w = \\tau_w + c, \\qquad c = -M_{wa} \\ddot q_a,

so to the MPC's sub-model (M_ww, b_w) the accelerations of the PD joints a act as an
input torque c. With ``hybrid.coupling = "estimated"`` (the paper's hybrid) the MPC's
disturbance estimate absorbs c one step late and holds it over the horizon. With
``"predicted"`` the hybrid, which knows the PD joints' control law, hands the MPC c as a
:class:`~irp6_mj.control.mpc.model.KnownTorque`:

* over the last period, from the measured accelerations of the PD joints,
  c = -M_wa(q(k-1)) (qd_a(k) - qd_a(k-1)) / Ts, so the disturbance estimate keeps only
  what the whole-arm model leaves out;
* over the horizon, from a rollout of the whole arm in the controller's model: the PD
  joints under their control law clipped to eq. 5, the MPC joints under the inputs of
  the MPC's last plan, M and b evaluated at every step, and the exact zero-order hold of
  the acceleration over each period (q += Ts qd + Ts^2/2 qdd, qd += Ts qdd).

The rollout leaves out the effect of the MPC's new increments on the PD joints (they
enter the MPC's own prediction through M_ww only).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from irp6_mj.control.mpc.model import KnownTorque
from irp6_mj.model.dynamics import MujocoDynamics

PdLaw = Callable[[int, np.ndarray, np.ndarray], np.ndarray]
"""The PD joints' torque [N m] at control step k from the full state (q, qd) (unclipped)."""


class CouplingPredictor:
    """The :class:`~irp6_mj.control.mpc.model.KnownTorque` of the module docstring.

    Args:
        dynamics: the controller's model of the arm.
        pd_joints: joints (0-based) under the PD law, (na,).
        mpc_joints: joints under the MPC, (nw,).
        Ts: control period [s].
        Np: the MPC's prediction horizon [steps].
        tau_max: torque limit of every joint (eq. 5 on the IRp-6) [N m], (n,).
    """

    def __init__(self, dynamics: MujocoDynamics, pd_joints: np.ndarray, mpc_joints: np.ndarray, Ts: float,
                 Np: int, tau_max: np.ndarray) -> None:  # fmt: skip
        self.dynamics = dynamics
        self.pd, self.mp = np.asarray(pd_joints, int), np.asarray(mpc_joints, int)
        self.Ts, self.Np = float(Ts), int(Np)
        self.tau_max_pd = np.asarray(tau_max, float)[self.pd]
        self._wa = np.ix_(self.mp, self.pd)
        self._last: tuple[np.ndarray, np.ndarray] | None = None  # M and qd at the previous step
        from irp6_mj.control.mpc import cholesky  # numba, imported with the first predictor

        self._cholesky, self._cholesky_solve = cholesky.cholesky, cholesky.cholesky_solve
        nv = dynamics.model.nv
        self._M, self._b, self._L = np.empty((nv, nv)), np.empty(nv), np.empty((nv, nv))

    def reset(self) -> None:
        """Forget the previous step (a new run: nothing is known of the last period)."""
        self._last = None

    def predict(self, k: int, q: np.ndarray, qd: np.ndarray, pd_law: PdLaw, u_mpc: np.ndarray) -> KnownTorque:
        """The coupling torque on the MPC joints over the last period and the horizon.

        Args:
            k: control step.
            q, qd: measured state of the n joints [rad, rad/s], (n,).
            pd_law: the PD joints' control law.
            u_mpc: inputs of the MPC joints at steps k .. k+Np-1 [N m], (Np, nw).
        """
        pd, mp, Ts = self.pd, self.mp, self.Ts
        previous = None
        if self._last is not None:
            M_prev, qd_prev = self._last
            previous = -M_prev[self._wa] @ ((qd[pd] - qd_prev[pd]) / Ts)
        c = np.empty((self.Np, mp.size))
        x, v = np.array(q, dtype=float), np.array(qd, dtype=float)
        tau = np.empty(x.size)
        qdd = np.empty(x.size)
        states = np.empty((self.Np, 2, x.size))
        M, b, L, lo, hi = self._M, self._b, self._L, -self.tau_max_pd, self.tau_max_pd
        into = self.dynamics.mass_and_bias_into
        for i in range(self.Np):
            states[i, 0], states[i, 1] = x, v
            into(x, v, M, b)
            if i == 0:
                self._last = (M.copy(), v.copy())
            tau[pd] = np.minimum(np.maximum(pd_law(k + i, x, v), lo), hi)  # eq. 5
            tau[mp] = u_mpc[i]
            tau -= b
            if self._cholesky(M, L):
                self._cholesky_solve(L, tau, qdd)  # qdd = M^-1 (tau - b), (n,)
            else:  # an inertia that is not positive definite to round-off: LU
                qdd[:] = np.linalg.solve(M, tau)
            c[i] = -M[self._wa] @ qdd[pd]
            x += Ts * v + (0.5 * Ts**2) * qdd
            v += Ts * qdd
        return KnownTorque(previous=previous, horizon=c, states=states)
