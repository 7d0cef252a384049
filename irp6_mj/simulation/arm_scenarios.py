"""Scenarios for any arm: ``reach`` and ``limits`` derived from the model, and a user's
own move from a scenario file.

``reach`` goes from the start pose (:attr:`~irp6_mj.model.robots.Robot.start`) to a goal
well inside every range: each joint moves by :data:`REACH_STEP` (0.5 rad on a hinge,
0.05 m on a slide) toward the side of its range with more room, never closer than
:data:`RANGE_MARGIN` of its span to either end (a joint without a range moves the full
step up). ``limits`` is the same move, except that the limited joint whose start lies
nearest a limit is sent :data:`BEYOND` past that limit (0.2 rad, or 0.02 m): a constrained
controller must stop at the limit.

The move time comes from the torque limits (:func:`move_time`): the torque M(q0) a that the
polynomial's peak acceleration needs at the start pose (every joint peaks at the same
instant, a = s''_max Delta q / t_f^2) and the viscous friction F(q0, v) at its peak
velocity (v = s'_max Delta q / t_f), beside the larger of the gravity torques at the start
and the goal, within :data:`TORQUE_SHARE` of each joint's limit:

.. math::

    \\frac{|(M(q_0)\\, a_1)_j|}{t_f^2} + \\frac{|F_j(q_0, v_1)|}{t_f}
    \\le \\max(s\\,\\tau_{max,j} - |G_j|,\\; 0.1\\,\\tau_{max,j})

for every joint j, with a_1, v_1 the peak acceleration and velocity of the unit-time move
(s''_max = 5.77, s'_max = 1.875 for the quintic) and s = :data:`TORQUE_SHARE`: the
smallest such t_f, rounded up to 0.1 s and at least :data:`MIN_MOVE_S`; the goal is held
:data:`HOLD_S` after it.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from irp6_mj.errors import ParameterError
from irp6_mj.model.dynamics import MujocoDynamics
from irp6_mj.model.robots import Robot
from irp6_mj.simulation.trajectory import KINDS, JointTrajectory
from irp6_mj.validation import show

REACH_STEP = {"hinge": 0.5, "slide": 0.05}
"""How far each joint moves in ``reach`` [rad on a hinge, m on a slide]."""
RANGE_MARGIN = 0.2
"""Share of a joint's span ``reach`` keeps free at each end of its range."""
BEYOND = {"hinge": 0.2, "slide": 0.02}
"""How far past its limit ``limits`` sends one joint [rad, m]."""
TORQUE_SHARE = 0.5
"""Share of each joint's torque limit the move's acceleration and gravity may take."""
MIN_MOVE_S = 0.5
"""Shortest move time [s]."""
HOLD_S = 3.0
"""How long the goal is held after the move [s] (three of the MPC's T_ref = 1 s)."""
SCENARIO_KEYS = ("name", "description", "start", "goal", "move_time", "duration", "profile")
"""The keys of a scenario file."""


def _kinds(robot: Robot) -> tuple[str, ...]:
    return robot.arm.kinds if robot.arm is not None else ("hinge",) * robot.n


def reach_goal(robot: Robot) -> np.ndarray:
    """The ``reach`` goal of the module [rad or m], (n,)."""
    lim, q0 = robot.limits, np.asarray(robot.start, float)
    goal = q0.copy()
    for j, kind in enumerate(_kinds(robot)):
        step = REACH_STEP[kind]
        if not lim.limited[j]:
            goal[j] = q0[j] + step
            continue
        lo, hi = lim.q_min[j], lim.q_max[j]
        margin = RANGE_MARGIN * (hi - lo)
        up, down = hi - margin - q0[j], q0[j] - (lo + margin)
        goal[j] = q0[j] + min(step, max(up, 0.0)) if up >= down else q0[j] - min(step, max(down, 0.0))
        goal[j] = min(max(goal[j], lo + margin), hi - margin)  # a start outside the band moves into it
    return goal


def limits_goal(robot: Robot) -> tuple[np.ndarray, int]:
    """The ``limits`` goal of the module, and the joint it sends beyond its range.

    Raises:
        ParameterError: if no joint of the arm has a range.
    """
    lim, q0 = robot.limits, np.asarray(robot.start, float)
    if not lim.limited.any():
        raise ParameterError(f"scenario 'limits' needs a joint with a range; no joint of {robot.name!r} has one")
    room = np.where(lim.limited, np.minimum(q0 - lim.q_min, lim.q_max - q0), np.inf)
    j = int(np.argmin(room))
    goal = reach_goal(robot)
    beyond = BEYOND[_kinds(robot)[j]]
    upper = lim.q_max[j] - q0[j] <= q0[j] - lim.q_min[j]
    goal[j] = lim.q_max[j] + beyond if upper else lim.q_min[j] - beyond
    return goal, j


def move_time(robot: Robot, q_start: np.ndarray, q_goal: np.ndarray, kind: str = "quintic") -> float:
    """The move time [s] of the module's rule for ``q_start -> q_goal``."""
    dyn = MujocoDynamics(robot.plant, limits=robot.limits)
    unit = JointTrajectory(q_start, q_goal, 1.0, kind)(np.linspace(0.0, 1.0, 2001))  # (T, n), unit time
    peak = unit.qdd[int(np.argmax(np.max(np.abs(unit.qdd), axis=1)))]  # every joint peaks at the same instant
    v1 = unit.qd[int(np.argmax(np.max(np.abs(unit.qd), axis=1)))]
    M = dyn(q_start, np.zeros(robot.n)).M
    A = np.abs(M @ peak)  # [N m s^2]
    B = np.abs(dyn(q_start, v1).F)  # [N m s], viscous: linear in the velocity
    gravity = np.maximum(np.abs(dyn.gravity(q_start)), np.abs(dyn.gravity(q_goal)))
    tau = robot.limits.torque_limit
    budget = np.maximum(TORQUE_SHARE * tau - gravity, 0.1 * tau)
    # A x^2 + B x <= budget with x = 1 / t_f: the largest x per joint (inf for a joint that
    # does not move), the smallest over the joints.
    with np.errstate(divide="ignore", invalid="ignore"):
        x = np.where(A > 0, (np.sqrt(B**2 + 4.0 * A * budget) - B) / (2.0 * A), np.where(B > 0, budget / B, np.inf))
    t_f = 1.0 / float(np.min(x))
    return max(MIN_MOVE_S, math.ceil(t_f * 10.0 - 1e-9) / 10.0)


def arm_scenarios(robot: Robot) -> dict[str, dict[str, Any]]:
    """``reach`` and (where a joint has a range) ``limits`` of an arm, by name, each as the
    fields of a :class:`~irp6_mj.simulation.scenarios.Scenario`."""
    q0 = np.array(robot.start, dtype=float)
    goal = reach_goal(robot)
    t_f = move_time(robot, q0, goal)
    out = {"reach": dict(name="reach", q_start=q0, q_goal=goal, t_f=t_f, duration=t_f + HOLD_S,
                             description="start pose to a goal well inside every range, move time from the "
                             "torque limits")}  # fmt: skip
    if robot.limits.limited.any():
        goal, j = limits_goal(robot)
        t_f = move_time(robot, q0, goal)
        out["limits"] = dict(name="limits", q_start=q0, q_goal=goal, t_f=t_f, duration=t_f + HOLD_S,
                                 description=f"as reach, but joint {robot.limits.names[j]!r} is sent "
                                 "past its limit, which a constrained controller must not cross")  # fmt: skip
    return out


def _pose(robot: Robot, key: str, value: Any) -> np.ndarray:
    if isinstance(value, str):
        from irp6_mj.model.params import KEYFRAMES

        if robot.is_irp6 and value in KEYFRAMES:
            return KEYFRAMES[value].copy()
        k = mujoco.mj_name2id(robot.plant, mujoco.mjtObj.mjOBJ_KEY, value)
        if k < 0:
            names = [robot.plant.key(i).name for i in range(robot.plant.nkey)]
            raise ParameterError(f"scenario.{key} = {value!r} is no keyframe of {robot.name!r}; expected one of "
                                 f"{names} or a list of {robot.n} positions")  # fmt: skip
        return robot.plant.key_qpos[k].copy()
    ok = isinstance(value, list) and len(value) == robot.n
    ok = ok and all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in value)
    if not ok:
        raise ParameterError(f"scenario.{key} must be a keyframe name or a list of {robot.n} finite positions "
                             f"[rad or m] for joints {list(robot.limits.names)}, got {show(value)}")  # fmt: skip
    return np.array(value, dtype=float)


def _seconds(key: str, value: Any, hi: float) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not (0 < value <= hi):
        raise ParameterError(f"scenario.{key} must be a number of seconds in (0, {hi:g}], got {show(value)}")
    return float(value)


def scenario_file_fields(path: str | Path, robot: Robot, max_duration: float) -> dict[str, Any]:
    """The fields of the :class:`~irp6_mj.simulation.scenarios.Scenario` a TOML file
    describes for ``robot`` (times at most ``max_duration`` [s])::

        name = "pick"                # optional (default: the file's stem)
        start = "home"               # optional: a keyframe name or one position per joint
        goal = [0.3, 0.1, ...]       # required: a keyframe name or one position per joint
        move_time = 1.5              # optional [s] (default: the torque-limit rule)
        duration = 5.0               # optional [s] (default: move_time + 3 s)
        profile = "quintic"          # optional: cubic, quintic or septic

    Raises:
        ParameterError: one line naming the key, the value and what is expected.
    """
    from irp6_mj.io import read_toml

    table = read_toml(path, "scenario file")
    unknown = sorted(set(table) - set(SCENARIO_KEYS))
    if unknown:
        raise ParameterError(f"scenario.{unknown[0]} is not a scenario key; expected {list(SCENARIO_KEYS)}")
    if "goal" not in table:
        raise ParameterError(f"scenario file {str(path)!r} has no goal; expected goal = a keyframe name or a list of "
                             f"{robot.n} positions")  # fmt: skip
    name = table.get("name", Path(path).stem)
    description = table.get("description", f"from {Path(path).name}")
    for key, value in (("name", name), ("description", description)):
        if not isinstance(value, str) or (key == "name" and not value):
            raise ParameterError(f"scenario.{key} must be a non-empty string, got {show(value)}")
    profile = table.get("profile", "quintic")
    if profile not in KINDS:
        raise ParameterError(f"scenario.profile must be one of {list(KINDS)}, got {show(profile)}")
    start = _pose(robot, "start", table["start"]) if "start" in table else np.array(robot.start, dtype=float)
    goal = _pose(robot, "goal", table["goal"])
    t_f = (_seconds("move_time", table["move_time"], max_duration) if "move_time" in table
           else move_time(robot, start, goal, profile))  # fmt: skip
    duration = _seconds("duration", table["duration"], max_duration) if "duration" in table else t_f + HOLD_S
    return dict(name=name, q_start=start, q_goal=goal, t_f=t_f, duration=min(duration, max_duration), kind=profile,
                description=description)  # fmt: skip
