"""The ``[robot]`` table of a parameter file: what the user adds to a model that lacks it.

.. code-block:: toml

    [robot]
    torque_limit = [87, 87, 87, 87, 12, 12, 12]  # N m (N for a slide joint); or one number
    torque_rate_limit = 1000                      # N m/s, optional (none: unbounded)
    joints = ["joint1", "joint2"]                 # optional: the arm's joints by name
    start = "home"                                # optional: a keyframe name, or a pose [rad]

A ``torque_limit`` given here replaces the model's limits for every arm joint. ``joints``
picks the arm when the model's actuated joints do not form one serial chain by themselves;
hinge and slide joints on the chain that are not listed are then held at the start pose.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from irp6_mj.errors import ParameterError
from irp6_mj.validation import show

KEYS = ("torque_limit", "torque_rate_limit", "joints", "start")
"""The keys a ``[robot]`` table may hold."""


def _limits(key: str, value: Any) -> float | tuple[float, ...] | None:
    if value is None:
        return None
    items = value if isinstance(value, (list, tuple)) else [value]
    if not items:
        raise ParameterError(f"robot.{key} must be a number > 0 or a list of numbers > 0, got []")
    out = []
    for x in items:
        if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x) or x <= 0:
            raise ParameterError(f"robot.{key} must be a number > 0 or a list of numbers > 0, got {show(value)}")
        out.append(float(x))
    return out[0] if not isinstance(value, (list, tuple)) else tuple(out)


@dataclass(frozen=True)
class RobotOptions:
    """What a ``[robot]`` table says (each ``None`` where it says nothing).

    Attributes:
        torque_limit: joint torque limit [N m] (force [N] on a slide joint), one number for
            every joint or one per arm joint; replaces the model's.
        torque_rate_limit: limit of the torque's rate of change [N m/s], one number or one
            per joint; none means unbounded.
        joints: the arm's joints by name, in place of the ones found (put in tree order, root
            to tip).
        start: the start pose: a keyframe's name, or one position per arm joint [rad or m].
    """

    torque_limit: float | tuple[float, ...] | None = None
    torque_rate_limit: float | tuple[float, ...] | None = None
    joints: tuple[str, ...] | None = None
    start: str | tuple[float, ...] | None = None

    def validated(self) -> RobotOptions:
        """A copy with lists made tuples, each value checked.

        Raises:
            ParameterError: naming the key, the value and what is allowed.
        """
        joints = self.joints
        if joints is not None:
            if (
                isinstance(joints, str)
                or not isinstance(joints, (list, tuple))
                or not joints
                or not all(isinstance(j, str) and j for j in joints)
            ):
                raise ParameterError(f"robot.joints must be a non-empty list of joint names, got {show(joints)}")
            if len(set(joints)) != len(joints):
                raise ParameterError(f"robot.joints names a joint twice: {show(joints)}")
            joints = tuple(joints)
        start = self.start
        if start is not None and not isinstance(start, str):
            if (
                not isinstance(start, (list, tuple))
                or not start
                or not all(not isinstance(x, bool) and isinstance(x, (int, float)) and math.isfinite(x) for x in start)
            ):
                raise ParameterError(
                    f"robot.start must be a keyframe name or a list of finite numbers, got {show(start)}"
                )
            start = tuple(float(x) for x in start)
        elif isinstance(start, str) and not start:
            raise ParameterError("robot.start must be a keyframe name or a list of finite numbers, got ''")
        return RobotOptions(
            torque_limit=_limits("torque_limit", self.torque_limit),
            torque_rate_limit=_limits("torque_rate_limit", self.torque_rate_limit),
            joints=joints,
            start=start,
        )


def robot_options(table: dict[str, Any] | None) -> RobotOptions:
    """The validated options of a ``[robot]`` table (``None``: an empty one).

    Raises:
        ParameterError: on a key other than :data:`KEYS`, or a value out of its range.
    """
    if table is None:
        return RobotOptions()
    if not isinstance(table, dict):
        raise ParameterError(f"robot must be a table with keys {list(KEYS)}, got {show(table)}")
    unknown = sorted(set(table) - set(KEYS))
    if unknown:
        raise ParameterError(f"robot.{unknown[0]} is not a robot option; expected one of {list(KEYS)}")
    return RobotOptions(**table).validated()


def load_robot_options(path: str | Path) -> RobotOptions:
    """The ``[robot]`` table of the TOML file ``path`` (other tables are left to their readers).

    Raises:
        ParameterError: if the file cannot be read as TOML, or the table is invalid.
    """
    from irp6_mj.io import read_toml

    return robot_options(read_toml(path, "parameter file").get("robot"))
