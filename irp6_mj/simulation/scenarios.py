"""Named scenarios: start pose, goal pose, move time and total simulated time."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from irp6_mj.errors import ParameterError
from irp6_mj.model.params import KEYFRAMES
from irp6_mj.simulation.trajectory import JointTrajectory


@dataclass(frozen=True)
class Scenario:
    """A point-to-point move and how long to simulate it.

    Attributes:
        name: scenario name.
        q_start: start pose [rad], (6,); the robot starts there at rest.
        q_goal: goal pose [rad], (6,).
        t_f: move duration [s].
        duration: total simulated time [s] (>= t_f; the goal is held after t_f).
        kind: trajectory polynomial (``quintic`` default).
        description: one line for reports.
    """

    name: str
    q_start: np.ndarray
    q_goal: np.ndarray
    t_f: float
    duration: float
    kind: str = "quintic"
    description: str = ""

    def trajectory(self) -> JointTrajectory:
        return JointTrajectory(self.q_start, self.q_goal, self.t_f, self.kind)


SCENARIOS: dict[str, Scenario] = {
    "paper": Scenario(
        name="paper",
        q_start=KEYFRAMES["q_int"],
        q_goal=KEYFRAMES["q_g"],
        t_f=1.0,
        duration=6.0,
        description="q_int -> q_g in t_f = 1 s (NOTES 11), then the goal held for 5 s, five times the MPC's T_ref, to show settling",
    ),
    # Endpoints inside Table 1; joints 2-4 end within 0.07 rad of a limit after a fast move,
    # so overshooting the goal crosses the limit, and joint 2's move against gravity needs
    # torque near eq. 5.
    "limits": Scenario(
        name="limits",
        q_start=np.array([0.0, -1.5, 0.5, -1.3, 0.0, 0.0]),
        q_goal=np.array([0.6, 0.8, -0.4, 1.5, 1.5, 1.5]),
        t_f=1.0,
        duration=4.0,
        description="joints 2-4 move in 1 s to goals just inside their Table 1 limits",
    ),
}


def get_scenario(name: str) -> Scenario:
    """Return a named scenario.

    Raises:
        ParameterError: if the name is unknown.
    """
    if name not in SCENARIOS:
        raise ParameterError(f"unknown scenario {name!r}; expected one of {sorted(SCENARIOS)}")
    return SCENARIOS[name]
