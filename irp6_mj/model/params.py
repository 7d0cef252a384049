"""The IRp-6 parameter table: the paper's Tables 1-2 and eq. 5, restated by hand.

This module is the single source of the robot's numbers for the *analytic* model
(:mod:`irp6_mj.model.rne`) and for the tests that check the MJCF file against it. The MJCF
model is written separately (``models/irp6.xml``); ``tests/test_model.py`` asserts that
the two agree, so an edit to either side is caught.

Where the paper is silent or physically impossible the reading taken is stated next to
the value and in the parameter table of docs/model.md.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

NJ = 6
"""Number of joints."""

GRAVITY = 9.81
"""Magnitude of gravity [m/s^2], acting along -z of the base frame."""

TINY_INERTIA = 1e-6
"""Stand-in for a tabulated principal moment of 0 [kg m^2] (MuJoCo needs > 0)."""

LINK1_MASS = 1e-3
"""Stand-in for the tabulated link-1 mass of 0 [kg] (Reading 3)."""


def _arr(*values: float) -> np.ndarray:
    a = np.array(values, dtype=float)
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class RobotParameters:
    """Kinematic, inertial, drive and limit parameters of the six-joint arm.

    All arrays have shape ``(6,)`` (or ``(6, 3)`` for inertias and mass centres),
    indexed by joint ``i = 1..6`` as ``[i - 1]``.

    Attributes:
        a: Modified-DH link length a_{i-1} [m] (Table 1).
        alpha: Modified-DH twist alpha_{i-1} [rad] (Table 1).
        d: Modified-DH offset d_i [m] (Table 1).
        mass: Link masses [kg] (Table 2; link 1: Reading 3).
        inertia: Principal moments (Ixx, Iyy, Izz) about the mass centre in the link
            frame [kg m^2] (Table 2; links 2 and 6: Reading 4).
        com: Mass centres in the link frame [m] (not in the paper: Reading 2, r = 0).
        motor_inertia: Rotor inertia Jm [kg m^2] (Table 2).
        gear_ratio: Gear ratio eta [-] (Table 2).
        viscous_motor: Viscous friction on the motor side B [N m s/rad] (Reading 6).
        torque_limit: Joint torque limits [N m] (eq. 5).
        q_min, q_max: Joint position limits [rad] (Table 1), controller constraints.
    """

    a: np.ndarray = field(default_factory=lambda: _arr(0.0, 0.0, 0.45, 0.67, 0.0, 0.0))
    alpha: np.ndarray = field(default_factory=lambda: _arr(0.0, -np.pi / 2, 0.0, 0.0, -np.pi / 2, np.pi / 2))
    d: np.ndarray = field(default_factory=lambda: _arr(0.0, 0.0, 0.0, 0.0, 0.15, 0.0))
    mass: np.ndarray = field(default_factory=lambda: _arr(LINK1_MASS, 8.0, 29.78, 1.0, 3.0, 1.0))
    inertia: np.ndarray = field(
        default_factory=lambda: np.array(
            [
                [1.57, 1.57, 1.57],
                [0.79, 0.79, TINY_INERTIA],  # Table: (0.79, 0.79, 0), a rod along z2.
                [1.86, 7.43, 7.43],
                [160e-6, 160e-6, 160e-6],
                [160e-6, 160e-6, 160e-6],
                # Table: (4.096, 0, 0) breaks Iyy + Izz >= Ixx. Nearest valid tensor that
                # keeps the tabulated Izz (the joint-6 axis): Ixx = Iyy = 4.096 / 2.
                [2.048, 2.048, TINY_INERTIA],
            ]
        )
    )
    com: np.ndarray = field(default_factory=lambda: np.zeros((NJ, 3)))
    motor_inertia: np.ndarray = field(default_factory=lambda: _arr(1.64e-4, 160e-6, 160e-6, 160e-6, 160e-6, 160e-6))
    gear_ratio: np.ndarray = field(default_factory=lambda: _arr(158, 158, 158, 128, 128, 128))
    # Motor-side viscous friction of the Corke toolbox's PUMA 560 template, which the
    # paper's robot object was built from (Reading 3, 6); reflected through eta^2.
    viscous_motor: np.ndarray = field(
        default_factory=lambda: _arr(1.48e-3, 0.817e-3, 1.38e-3, 71.2e-6, 82.6e-6, 36.7e-6)
    )
    torque_limit: np.ndarray = field(default_factory=lambda: _arr(450, 250, 250, 67, 67, 67))
    q_min: np.ndarray = field(default_factory=lambda: np.deg2rad(_arr(-170, -150, -25, -90, -180, -180)))
    q_max: np.ndarray = field(default_factory=lambda: np.deg2rad(_arr(170, 50, 40, 90, 180, 180)))

    @property
    def armature(self) -> np.ndarray:
        """Reflected rotor inertia Jm * eta^2 [kg m^2], added to M's diagonal (Reading 5)."""
        return self.motor_inertia * self.gear_ratio**2

    @property
    def viscous(self) -> np.ndarray:
        """Joint-side viscous friction B * eta^2 [N m s/rad] (Reading 6)."""
        return self.viscous_motor * self.gear_ratio**2


PAPER = RobotParameters()
"""The parameter set of this project's reading of the paper."""

# Motor-current limits of eq. 4 [A] and the current-torque constant [N m / A].
MOTOR_CURRENT_MAX = _arr(27, 15, 15, 5, 5, 5)
TORQUE_CONSTANT = 0.105

JOINT_NAMES: tuple[str, ...] = tuple(f"j{i + 1}" for i in range(NJ))
"""The IRp-6's joint names, j1..j6, as ``models/irp6.xml`` names them."""

KEYFRAMES: dict[str, np.ndarray] = {
    "zero": _arr(0, 0, 0, 0, 0, 0),
    "q_int": _arr(0, -np.pi / 4, 0, -np.pi, -np.pi / 2, -np.pi / 2),
    "q_g": _arr(np.pi / 4, np.pi / 4, -np.pi / 2, 0, 0, 0),
}
"""Named joint poses [rad] (Reading 11); each is a keyframe in ``models/irp6.xml``."""


def limit_violation(q: np.ndarray, q_min: np.ndarray | None = None, q_max: np.ndarray | None = None) -> np.ndarray:
    """How far each joint lies outside its range [rad], 0 inside; the shape of ``q``.

    .. math:: v = \\max(q_{min} - q, 0) + \\max(q - q_{max}, 0)

    Args:
        q: joint positions [rad], (..., 6).
        q_min, q_max: the range [rad], (6,); default Table 1 (:data:`PAPER`).
    """
    q = np.asarray(q, dtype=float)
    lo = PAPER.q_min if q_min is None else q_min
    hi = PAPER.q_max if q_max is None else q_max
    return np.maximum(lo - q, 0.0) + np.maximum(q - hi, 0.0)
