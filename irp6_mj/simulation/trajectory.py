"""Joint-space polynomial trajectories from q_int to q_g (Reading 10).

``quintic`` is the Corke toolbox's ``jtraj`` (zero boundary velocity and acceleration),
the default; ``cubic`` has zero boundary velocity; ``septic`` also zero boundary jerk.
Before t = 0 the trajectory holds q_int, after t_f it holds q_g.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from irp6_mj.control.reference import TrajectoryPoint
from irp6_mj.errors import ParameterError
from irp6_mj.validation import check_vector

# Normalised blend s(tau), tau in [0, 1], as polynomial coefficients (highest power first).
_BLENDS: dict[str, np.ndarray] = {
    "cubic": np.array([-2.0, 3.0, 0.0, 0.0]),
    "quintic": np.array([6.0, -15.0, 10.0, 0.0, 0.0, 0.0]),
    "septic": np.array([-20.0, 70.0, -84.0, 35.0, 0.0, 0.0, 0.0, 0.0]),
}
KINDS = tuple(_BLENDS)


@dataclass(frozen=True)
class JointTrajectory:
    """Polynomial point-to-point move.

    Args:
        q_start: start pose q_int [rad], (n,), any number n >= 1 of joints.
        q_goal: goal pose q_g [rad], (n,).
        t_f: duration of the move [s], > 0.
        kind: ``"cubic"``, ``"quintic"`` (default) or ``"septic"``.
    """

    q_start: np.ndarray
    q_goal: np.ndarray
    t_f: float = 1.0
    kind: str = "quintic"

    def __post_init__(self) -> None:
        n = len(self.q_start) if np.ndim(self.q_start) >= 1 else 1  # one entry per joint
        if n < 1:
            raise ParameterError("q_start must hold one position per joint, got none")
        object.__setattr__(self, "q_start", check_vector(self.q_start, "q_start", n))
        object.__setattr__(self, "q_goal", check_vector(self.q_goal, "q_goal", n))
        if not (np.isfinite(self.t_f) and self.t_f > 0):
            raise ParameterError(f"t_f must be a positive duration in seconds, got {self.t_f!r}")
        if self.kind not in _BLENDS:
            raise ParameterError(f"unknown trajectory kind {self.kind!r}; expected one of {list(KINDS)}")

    def __call__(self, t: float | np.ndarray) -> TrajectoryPoint:
        """Desired position, velocity and acceleration at time ``t`` [s] (scalar or (T,))."""
        t_arr = np.asarray(t, dtype=float)
        tau = np.clip(t_arr / self.t_f, 0.0, 1.0)
        moving = (t_arr > 0.0) & (t_arr < self.t_f)
        c = _BLENDS[self.kind]
        dc = np.polyder(c)
        ddc = np.polyder(dc)
        s = np.polyval(c, tau)
        sd = np.where(moving, np.polyval(dc, tau) / self.t_f, 0.0)
        sdd = np.where(moving, np.polyval(ddc, tau) / self.t_f**2, 0.0)
        delta = self.q_goal - self.q_start  # (n,)
        q = self.q_start + np.multiply.outer(s, delta)
        qd = np.multiply.outer(sd, delta)
        qdd = np.multiply.outer(sdd, delta)
        return TrajectoryPoint(q=q, qd=qd, qdd=qdd)
