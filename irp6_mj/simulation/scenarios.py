"""Named scenarios: start pose, goal pose, move time and total simulated time."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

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
        """The desired motion q_d(t) of this scenario."""
        return JointTrajectory(self.q_start, self.q_goal, self.t_f, self.kind)

    def with_duration(self, duration: Any) -> Scenario:
        """The same move simulated for ``duration`` [s], in (0, :data:`MAX_DURATION_S`].

        Raises:
            ParameterError: naming the value and the range.
        """
        allowed = f"(0, {MAX_DURATION_S:g}] s"
        try:
            if isinstance(duration, bool):
                raise TypeError
            d = float(duration)
        except (TypeError, ValueError):
            raise ParameterError(f"duration must be a number of seconds in {allowed}, got {duration!r}") from None
        if not (math.isfinite(d) and 0.0 < d <= MAX_DURATION_S):
            raise ParameterError(f"duration = {duration!r} is outside the allowed range {allowed}")
        return replace(self, duration=d)

    def to_dict(self) -> dict[str, Any]:
        """The scenario's definition, JSON-ready (recorded with every run's metrics)."""
        return {"name": self.name, "q_start_rad": self.q_start.tolist(), "q_goal_rad": self.q_goal.tolist(),
                "t_f_s": self.t_f, "duration_s": self.duration, "trajectory": self.kind,
                "description": self.description}  # fmt: skip


MAX_DURATION_S = 600.0
"""Longest simulated time of a run [s] (ten minutes at Ts = 10 ms is 60000 control steps)."""


SCENARIOS: dict[str, Scenario] = {
    "paper": Scenario(
        name="paper",
        q_start=KEYFRAMES["q_int"],
        q_goal=KEYFRAMES["q_g"],
        t_f=1.0,
        duration=6.0,
        description="q_int -> q_g in t_f = 1 s (Reading 11), then the goal held for 5 s, five times the MPC's T_ref, to show settling",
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


def scenario_help() -> str:
    """One line per scenario for ``--help``: its start, goal, move time and duration."""
    return "; ".join(f"{s.name}: {s.description} ({s.duration:g} s simulated)" for s in SCENARIOS.values())
