"""Named scenarios: start pose, goal pose, move time and total simulated time.

The IRp-6 has the paper's ``paper`` and ``limits`` (:data:`SCENARIOS`); any other arm
gets ``reach`` and ``limits`` derived from its model (:mod:`~irp6_mj.simulation.arm_scenarios`),
:func:`scenarios_for` either; a user's own move comes from a scenario file
(:func:`load_scenario_file`)."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any

import numpy as np

from irp6_mj.errors import ParameterError
from irp6_mj.model.params import KEYFRAMES
from irp6_mj.simulation.trajectory import JointTrajectory

if TYPE_CHECKING:
    from irp6_mj.model.robots import Robot


@dataclass(frozen=True)
class Scenario:
    """A point-to-point move and how long to simulate it.

    Attributes:
        name: scenario name.
        q_start: start pose [rad or m], (n,); the robot starts there at rest.
        q_goal: goal pose [rad or m], (n,).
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


ARM_SCENARIOS = ("reach", "limits")
"""The scenarios of an arm that is not the IRp-6 (``limits`` where a joint has a range)."""


def scenarios_for(robot: Robot | None = None) -> dict[str, Scenario]:
    """The named scenarios of ``robot`` (None: the IRp-6): :data:`SCENARIOS` for the
    IRp-6, ``reach`` and ``limits`` for any other arm (derived from its model)."""
    if robot is None or robot.is_irp6:
        return dict(SCENARIOS)
    from irp6_mj.simulation.arm_scenarios import arm_scenarios

    return {name: Scenario(**fields) for name, fields in arm_scenarios(robot).items()}


def get_scenario(name: str, robot: Robot | None = None) -> Scenario:
    """Return a named scenario of ``robot`` (None: the IRp-6).

    Raises:
        ParameterError: if the name is unknown.
    """
    if robot is None or robot.is_irp6:
        if name not in SCENARIOS:
            raise ParameterError(f"unknown scenario {name!r}; expected one of {sorted(SCENARIOS)}")
        return SCENARIOS[name]
    if name not in ARM_SCENARIOS:
        raise ParameterError(f"unknown scenario {name!r} for {robot.name!r}; expected one of {list(ARM_SCENARIOS)} "
                             "(paper is the IRp-6's), or --scenario-file FILE.toml")  # fmt: skip
    if name == "limits":
        from irp6_mj.simulation.arm_scenarios import limits_goal

        limits_goal(robot)  # raises if no joint has a range
    return scenarios_for(robot)[name]


def load_scenario_file(path: str, robot: Robot | None = None) -> Scenario:
    """The scenario of a TOML scenario file for ``robot`` (None: the IRp-6); its keys:
    :func:`irp6_mj.simulation.arm_scenarios.scenario_file_fields`.

    Raises:
        ParameterError: one line naming the key, the value and what is expected.
    """
    from irp6_mj.model.robots import irp6_robot
    from irp6_mj.simulation.arm_scenarios import scenario_file_fields

    return Scenario(**scenario_file_fields(path, robot if robot is not None else irp6_robot(), MAX_DURATION_S))


def scenario_help() -> str:
    """The scenarios for ``--help``: the IRp-6's, one line each (start, goal, move time and
    duration), then those of any other arm and the scenario file."""
    irp6 = "; ".join(f"{s.name}: {s.description} ({s.duration:g} s simulated)" for s in SCENARIOS.values())
    return (
        f"IRp-6: {irp6}. Any other arm (--robot): reach: the start pose to a goal well inside every range "
        "(0.5 rad per joint), the move time from the torque limits; limits: as reach, but the joint nearest a "
        "limit is sent 0.2 rad past it. Or --scenario-file FILE.toml (start, goal, move_time, duration, "
        "profile = cubic, quintic or septic)"
    )
