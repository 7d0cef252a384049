"""The terms of eq. 1, tau = M(q) qdd + N(q, qd) + G(q) + F(q, qd), as one record.

Both sources of the terms return it: MuJoCo (:class:`~irp6_mj.model.dynamics.MujocoDynamics`)
and the analytic Newton-Euler (:class:`~irp6_mj.model.rne.AnalyticDynamics`); this module
needs neither.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


class DynamicsTerms(NamedTuple):
    """The terms of eq. 1 at one state.

    Attributes:
        M: Joint-space inertia matrix including reflected rotor inertia [kg m^2], (6, 6).
        N: Coriolis and centrifugal torques [N m], (6,).
        G: Gravity torques [N m], (6,).
        F: Friction torques [N m], (6,) (positive opposes positive velocity).
    """

    M: np.ndarray
    N: np.ndarray
    G: np.ndarray
    F: np.ndarray
