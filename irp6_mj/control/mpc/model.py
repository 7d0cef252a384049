"""The MPC's prediction model (eq. 8-9, 13): a double integrator per joint set.

For the controlled joints J (n of them) the state is x = [q_J; qd_J] and, over one
control period with the torque held (zero-order hold),

.. math::

    \\dot x = A x + B (u - b + d), \\quad A = \\begin{bmatrix} 0 & I \\\\ 0 & 0 \\end{bmatrix},
    \\quad B = \\begin{bmatrix} 0 \\\\ M^{-1} \\end{bmatrix},

with M = M_JJ the inertia block, b = (N + G + F)_J the bias torques (so -B b is the
constant term v of eq. 8) and d an input-torque disturbance estimate. Because A is
nilpotent the zero-order hold is exact in closed form:

.. math::

    A_d = \\begin{bmatrix} I & T_s I \\\\ 0 & I \\end{bmatrix}, \\quad
    B_d = \\begin{bmatrix} T_s^2/2 \\, M^{-1} \\\\ T_s M^{-1} \\end{bmatrix}.

Over a horizon of Np steps the model may change from step to step (successive
linearisation): step i uses M_i^{-1}. With a_i = M_i^{-1} w_i the acceleration under the
torque w_i held over step i,

.. math::

    \\dot q_p = \\dot q_0 + T_s \\sum_{i<p} a_i, \\qquad
    q_p = q_0 + p T_s \\dot q_0 + T_s^2 \\sum_{i<p} (p - i - \\tfrac12) a_i,

so the condensed prediction (eq. 13) is built from cumulative sums of the M_i^{-1}
blocks. Rows of every stacked output are ordered (p, joint), columns of the increment
response (l, joint).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


class KnownTorque(NamedTuple):
    """Torques on the MPC's joints that its model leaves out but its caller knows (a
    measured disturbance, in MPC terms; the hybrid's coupling to its PD joints, see
    :mod:`~irp6_mj.control.coupling`). They add to the input: in the disturbance
    update (:mod:`~irp6_mj.control.mpc.estimator`) over the last period, and in the free
    response over the horizon.

    Attributes:
        previous: the torque that acted over the last period [N m], (n,), or None
            (nothing known: the estimate takes the whole residual).
        horizon: the torque over each step k .. k+Np-1 of the horizon [N m], (Np, n).
    """

    previous: np.ndarray | None
    horizon: np.ndarray
    states: np.ndarray | None = None


class Rollout(NamedTuple):
    """States predicted over a horizon.

    Attributes:
        q: positions at steps 1..Np [rad], (Np, n).
        qd: velocities at steps 1..Np [rad/s], (Np, n).
    """

    q: np.ndarray
    qd: np.ndarray


class SegmentedHorizon:
    """The prediction of a model that is constant on segments of the horizon, fast.

    With M_i^{-1} = M_s^{-1} on the steps i of segment s (the evaluation points of the
    ``"predicted"`` linearisation; one segment for a model held over the horizon), every
    block of the increment response Theta and every term of the free response (the
    module docstring's sums) is a sum over segments of a scalar weight times M_s^{-1}; the
    weights depend on the horizon alone and are computed once. This is the one prediction
    of the package: both engines take theirs from it.

    Args:
        Np: prediction horizon [steps].
        Nu: control horizon [steps].
        Ts: control period [s].
        starts: first step of each segment, increasing from 0, (S,).
    """

    def __init__(self, Np: int, Nu: int, Ts: float, starts: np.ndarray) -> None:
        self.Np, self.Nu, self.Ts = Np, Nu, Ts
        starts = np.asarray(starts, dtype=int)
        if starts.size == 0 or starts[0] != 0 or np.any(np.diff(starts) <= 0) or starts[-1] >= Np:
            raise ValueError(f"segment starts must rise from 0 below Np = {Np}, got {starts.tolist()}")
        seg = np.searchsorted(starts, np.arange(Np), side="right") - 1  # segment of each step i
        S = starts.size
        p = np.arange(1, Np + 1)[:, None]  # (Np, 1)
        i = np.arange(Np)[None, :]  # (1, Np)
        w_q = np.where(i < p, Ts**2 * (p - i - 0.5), 0.0)  # (Np, Np): weight of a_i in q_p
        w_v = np.where(i < p, Ts, 0.0)  # weight of a_i in qd_p
        self.seg = seg
        self.w_q, self.w_v = w_q, w_v  # (Np, Np): weights of the step accelerations a_i
        onehot = (seg[:, None] == np.arange(S)[None, :]).astype(float)  # (Np, S)
        self.Vq, self.Vv = w_q @ onehot, w_v @ onehot  # (Np, S): free response per segment
        # Increment weights: du_l acts on steps i >= l.
        held = (i.T >= np.arange(Nu)[None, :]).astype(float)  # (Np_i, Nu): du_l is in u_i
        self.Wq = np.einsum("pi,is,il->spl", w_q, onehot, held)  # (S, Np, Nu)
        self.Wv = np.einsum("pi,is,il->spl", w_v, onehot, held)
        self.S = S

    def theta(self, Minv: np.ndarray, velocity: bool = False) -> np.ndarray:
        """Theta (n Np, n Nu) from the segments' inverse inertias (S, n, n); with
        ``velocity`` the velocities' response instead of the positions'."""
        W = self.Wv if velocity else self.Wq
        n = Minv.shape[1]
        T = W.reshape(self.S, -1).T @ Minv.reshape(self.S, -1)  # (Np Nu, n n)
        return T.reshape(self.Np, self.Nu, n, n).transpose(0, 2, 1, 3).reshape(self.Np * n, self.Nu * n)

    def free(self, q0: np.ndarray, qd0: np.ndarray, Minv: np.ndarray, torque: np.ndarray) -> Rollout:
        """The response from (q0, qd0) to a torque held on each segment, (S, n)."""
        a = np.einsum("sij,sj->si", Minv, torque)  # (S, n)
        p = np.arange(1, self.Np + 1)[:, None]
        return Rollout(q=q0 + (p * self.Ts) * qd0 + self.Vq @ a, qd=qd0 + self.Vv @ a)

    def known_response(self, Minv: np.ndarray, torque: np.ndarray) -> Rollout:
        """The response from rest to a torque on each step, (Np, n), through the segments'
        inverse inertias (S, n, n), from q0 = qd0 = 0."""
        a = np.einsum("pij,pj->pi", Minv[self.seg], torque)  # (Np, n)
        return Rollout(q=self.w_q @ a, qd=self.w_v @ a)
