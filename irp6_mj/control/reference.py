"""The reference a controller tracks: the desired joint state, as one record.

Trajectory generators (:mod:`irp6_mj.simulation.trajectory`) produce it; every controller
(:class:`~irp6_mj.control.base.Controller`) reads it.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


class TrajectoryPoint(NamedTuple):
    """Desired joint state at one time: q_d [rad], qd_d [rad/s], qdd_d [rad/s^2], each (n,)
    (or (T, n) when evaluated at T times)."""

    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
