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


def zoh(M: np.ndarray, Ts: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact ZOH discretisation of x = [q; qd], dx/dt = [[0, I], [0, 0]] x + [0; M^-1] u.

    Args:
        M: inertia block [kg m^2], (n, n).
        Ts: control period [s].

    Returns:
        Ad (2n, 2n) and Bd (2n, n).
    """
    n = M.shape[0]
    Minv = np.linalg.inv(M)
    Ad = np.block([[np.eye(n), Ts * np.eye(n)], [np.zeros((n, n)), np.eye(n)]])
    Bd = np.vstack([0.5 * Ts**2 * Minv, Ts * Minv])
    return Ad, Bd


def prediction_matrices(Ad: np.ndarray, Bd: np.ndarray, Np: int, Nu: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Time-invariant condensed prediction y(k+1..k+Np) = Phi x(k) + Gam u_c + Theta dU.

    ``u_c`` is a torque held over the whole horizon (the previous input plus the
    constant terms); du(k+l) is held from step k+l on (eq. 10-11).

    Args:
        Ad, Bd: the discrete model, (2n, 2n) and (2n, n).
        Np: prediction horizon [steps].
        Nu: control horizon [steps].

    Returns:
        Phi (n Np, 2n), Gam (n Np, n), Theta (n Np, n Nu).
    """
    n = Bd.shape[1]
    C = np.hstack([np.eye(n), np.zeros((n, n))])
    CA = [C]
    for _ in range(Np):
        CA.append(CA[-1] @ Ad)
    # Gsum[m] = sum_{j < m} C Ad^j Bd: the output response m steps after a step input.
    Gsum = [np.zeros((n, n))]
    for j in range(Np):
        Gsum.append(Gsum[-1] + CA[j] @ Bd)
    Phi = np.vstack(CA[1:])
    Gam = np.vstack(Gsum[1:])
    Theta = np.zeros((n * Np, n * Nu))
    for p in range(1, Np + 1):
        for l in range(min(p, Nu)):
            Theta[(p - 1) * n : p * n, l * n : (l + 1) * n] = Gsum[p - l]
    return Phi, Gam, Theta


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


def rollout(q0: np.ndarray, qd0: np.ndarray, Minv: np.ndarray, torque: np.ndarray, Ts: float) -> Rollout:
    """Exact ZOH response of the time-varying double integrator.

    Args:
        q0, qd0: state at step 0, (n,).
        Minv: inverse inertia of each step, (Np, n, n).
        torque: net torque w_i held over step i (input - bias + disturbance), (Np, n).
        Ts: control period [s].
    """
    a = np.einsum("pij,pj->pi", Minv, torque)  # (Np, n) accelerations
    Np = a.shape[0]
    p = np.arange(1, Np + 1)[:, None]
    S0 = np.cumsum(a, axis=0)  # sum_{i<p} a_i, rows p = 1..Np
    S1 = np.cumsum(np.arange(Np)[:, None] * a, axis=0)  # sum_{i<p} i a_i
    qd = qd0 + Ts * S0
    q = q0 + (p * Ts) * qd0 + Ts**2 * ((p - 0.5) * S0 - S1)
    return Rollout(q=q, qd=qd)


def increment_response(Minv: np.ndarray, Ts: float, Nu: int) -> np.ndarray:
    """Theta of the time-varying model: response of y(k+1..k+Np) to dU (eq. 13).

    Block (p, l) = Ts^2 sum_{i=l}^{p-1} (p - i - 1/2) M_i^{-1} for l < min(p, Nu), else 0.

    Args:
        Minv: inverse inertia of each step, (Np, n, n).
        Ts: control period [s].
        Nu: control horizon [steps].

    Returns:
        Theta (n Np, n Nu).
    """
    Np, n, _ = Minv.shape
    zero = np.zeros((1, n, n))
    S0 = np.concatenate([zero, np.cumsum(Minv, axis=0)])  # S0[m] = sum_{i<m} M_i^-1
    S1 = np.concatenate([zero, np.cumsum(np.arange(Np)[:, None, None] * Minv, axis=0)])
    p = np.arange(1, Np + 1)[:, None]  # (Np, 1)
    l = np.arange(Nu)[None, :]  # (1, Nu)
    lc = np.minimum(l, p)  # blocks with l >= p are zero: S[p] - S[p] = 0
    blocks = (p - 0.5)[..., None, None] * (S0[p] - S0[lc]) - (S1[p] - S1[lc])  # (Np, Nu, n, n)
    return (Ts**2 * blocks).transpose(0, 2, 1, 3).reshape(Np * n, Nu * n)


class SegmentedHorizon:
    """The prediction of a model that is constant on segments of the horizon, fast.

    With M_i^{-1} = M_s^{-1} on the steps i of segment s (the evaluation points of the
    ``"predicted"`` linearisation), every block of :func:`increment_response` and every
    term of :func:`rollout` is a sum over segments of a scalar weight times M_s^{-1}; the
    weights depend on the horizon alone and are computed once.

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
        """The response to a torque held on each segment, (S, n): as :func:`rollout`."""
        a = np.einsum("sij,sj->si", Minv, torque)  # (S, n)
        p = np.arange(1, self.Np + 1)[:, None]
        return Rollout(q=q0 + (p * self.Ts) * qd0 + self.Vq @ a, qd=qd0 + self.Vv @ a)

    def known_response(self, Minv: np.ndarray, torque: np.ndarray) -> Rollout:
        """The response from rest to a torque on each step, (Np, n), through the segments'
        inverse inertias (S, n, n): as :func:`rollout` with q0 = qd0 = 0."""
        a = np.einsum("pij,pj->pi", Minv[self.seg], torque)  # (Np, n)
        return Rollout(q=self.w_q @ a, qd=self.w_v @ a)
