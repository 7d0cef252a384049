"""Input-disturbance estimate of the offset-free MPC (eq. 8's disturbance term).

The prediction model (:mod:`~irp6_mj.control.mpc.model`) says the torque
u - b + d, held over one period, changes the velocity by Ts M^{-1} (u - b + d). The
estimator compares that with the measurement and moves d toward the torque that would
have explained it:

.. math::

    d \\leftarrow d + g \\left( \\frac{M (\\dot q(k) - \\dot q(k-1))}{T_s}
        - (u(k-1) - b + d) \\right),

with M, b the model the previous step predicted with and g = ``disturbance_gain``
(1: dead-beat, d takes the whole residual; 0: no estimate). d is held over the horizon.
It absorbs what the model leaves out: gravity away from the linearisation point,
friction, the coupling to joints outside the MPC, a payload.
"""

from __future__ import annotations

import numpy as np


def disturbance_update(
    d: np.ndarray,
    qd: np.ndarray,
    qd_prev: np.ndarray,
    u_prev: np.ndarray,
    M: np.ndarray,
    bias: np.ndarray,
    Ts: float,
    gain: float,
) -> np.ndarray:
    """One update of the module docstring's formula; returns the new d [N m], (n,).

    Args:
        d: current estimate [N m], (n,).
        qd, qd_prev: measured velocities at steps k and k-1 [rad/s], (n,).
        u_prev: input applied over the period [N m], (n,).
        M: inertia the model used over the period [kg m^2], (n, n).
        bias: bias torques b = N + G + F the model used [N m], (n,).
        Ts: control period [s].
        gain: g in [0, 1].
    """
    residual = M @ (qd - qd_prev) / Ts - (u_prev - bias + d)
    return d + gain * residual


def rest_disturbance(bias: np.ndarray, u_prev: np.ndarray) -> np.ndarray:
    """The estimate that explains rest under ``u_prev``: 0 = u_prev - b + d, d = b - u_prev."""
    return np.asarray(bias, float) - np.asarray(u_prev, float)
