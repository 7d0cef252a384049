"""The robot a command runs on: the IRp-6 (the default) or any arm a user brings.

:func:`load_robot` turns a ``--robot`` value (none, ``irp6``, an MJCF file or
``menagerie:NAME``) and a ``[robot]`` table into one :class:`Robot` record: the simulated
torque-driven model, its joints' limits (:class:`~irp6_mj.model.limits.ArmLimits`) and its
start pose. The IRp-6's record is the project's own model and Table 1 unchanged; any other
arm is converted by :func:`~irp6_mj.model.arm.torque_arm`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from irp6_mj.errors import ParameterError
from irp6_mj.model.arm import TorqueArm, torque_arm
from irp6_mj.model.arm_options import RobotOptions
from irp6_mj.model.limits import IRP6_LIMITS, ArmLimits
from irp6_mj.model.mjcf import load_model
from irp6_mj.model.params import KEYFRAMES
from irp6_mj.model.robot import MENAGERIE_PREFIX, resolve_robot

IRP6 = "irp6"
"""The ``--robot`` value (and :attr:`Robot.name`) of the paper's arm, the default."""


@dataclass(frozen=True, eq=False)
class Robot:
    """An arm the controllers can run on.

    Attributes:
        name: ``"irp6"``, else a label of the arm (the Menagerie name, or the file's stem).
        source: what ``--robot`` said (``"irp6"``, a path or ``menagerie:NAME``).
        plant: the simulated torque-driven model (``nq = nv = nu = n``).
        limits: its joints' names, torque and rate limits and ranges.
        start: the start pose [rad or m], (n,); the IRp-6's is ``q_int`` (Reading 11).
        arm: the conversion record of an arm that is not the IRp-6 (None for the IRp-6).
    """

    name: str
    source: str
    plant: mujoco.MjModel
    limits: ArmLimits
    start: np.ndarray
    arm: TorqueArm | None = None

    @property
    def n(self) -> int:
        """Number of joints."""
        return self.limits.n

    @property
    def is_irp6(self) -> bool:
        """Whether this is the paper's arm (its parameter sets and scenarios apply)."""
        return self.arm is None


def irp6_robot(plant: mujoco.MjModel | None = None) -> Robot:
    """The IRp-6: ``models/scene.xml`` (or ``plant``), eq. 5 and Table 1, start ``q_int``."""
    return Robot(name=IRP6, source=IRP6, plant=plant if plant is not None else load_model(), limits=IRP6_LIMITS,
                 start=KEYFRAMES["q_int"].copy())  # fmt: skip


def _label(text: str) -> str:
    if text.startswith(MENAGERIE_PREFIX):
        return text[len(MENAGERIE_PREFIX) :].split("/")[0]
    return Path(text).stem


def load_robot(text: str | None = None, options: RobotOptions | None = None) -> Robot:
    """The robot ``text`` (a ``--robot`` value) names, completed by ``options``.

    Args:
        text: None or ``"irp6"`` for the IRp-6; an MJCF file; ``menagerie:NAME[/ENTRY]``.
        options: the parameter file's ``[robot]`` table (refused for the IRp-6, whose
            limits are the paper's).

    Raises:
        ModelError: one line, for a model that cannot be found or converted.
        ParameterError: for a ``[robot]`` table that does not fit the arm.
    """
    if text is None or text == IRP6:
        if options is not None and options != RobotOptions():
            raise ParameterError("a [robot] table goes with --robot FILE|menagerie:NAME; the IRp-6's limits are "
                                 "the paper's (eq. 5, Table 1)")  # fmt: skip
        return irp6_robot()
    arm = torque_arm(resolve_robot(text), options)
    return Robot(name=_label(str(text)), source=str(text), plant=arm.model, limits=arm.limits,
                 start=np.array(arm.start), arm=arm)  # fmt: skip
