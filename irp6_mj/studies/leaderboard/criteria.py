"""The leaderboard's criteria, their levels, and :class:`Setup`, what one run perturbs.

Every criterion perturbs one thing around the nominal closed loop and is swept from its
first level off nominal to its stated maximum (the most severe level), geometrically
spaced where it is multiplicative; a random criterion is run with several seeds per
level. A :class:`Setup` holds every perturbation of one run; the nominal setup is run
once per entry and task, and reported on its own, not inside any criterion.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields, replace
from typing import Any

import numpy as np

from irp6_mj.model.plant import PlantPerturbation
from irp6_mj.simulation.faults import MeasurementNoise, chain_sensors
from irp6_mj.studies.leaderboard.perturbations import (
    ActuatorLag,
    MeasurementDelay,
    TorqueNoise,
    VelocityFilter,
    chain_actuators,
)
from irp6_mj.studies.leaderboard.pulses import RandomPerturbations

FILTER_TIME_CONSTANT_S = 0.01
"""Time constant of the controller-side velocity filter of criterion ``qd_noise_filtered`` [s]."""
PERTURBATION_COUNT = 3
"""Random perturbation torque pulses per run."""
PERTURBATION_WIDTH_S = 0.1
"""Length of each random perturbation pulse [s]."""


@dataclass(frozen=True)
class Criterion:
    """One robustness criterion.

    Its levels leave nominal: the first is ``first`` (one step off nominal), the last
    ``max`` (the most severe). ``spacing`` ``log`` spaces them geometrically (a
    multiplicative criterion, or one whose tolerances span decades: equal ratios between
    levels), ``linear`` evenly, ``integer`` evenly and rounded to integers.

    Attributes:
        name: key in the leaderboard's JSON.
        label: short column header.
        unit: unit of the levels.
        nominal: the unperturbed level (reported once, in the nominal table, not a level).
        first: the first level off nominal.
        max: the most severe level swept to.
        spacing: ``log``, ``linear`` or ``integer``.
        random: whether a level is run with several seeds.
        description: what the criterion perturbs.
    """

    name: str
    label: str
    unit: str
    nominal: float
    first: float
    max: float
    spacing: str
    random: bool
    description: str

    def levels(self, n: int) -> tuple[float, ...]:
        """``n`` levels from ``first`` to ``max`` (fewer for an integer criterion with fewer integers).

        .. math:: x_i = x_{first} (x_{max} / x_{first})^{i / (n - 1)} \\quad (log), \\qquad
                  x_i = x_{first} + (x_{max} - x_{first}) \\, i / (n - 1) \\quad (linear)
        """
        if n == 1:
            return (float(self.max),)
        if self.spacing == "log":
            x = np.geomspace(self.first, self.max, n)
        else:
            x = np.linspace(self.first, self.max, n)
        if self.spacing == "integer":
            return tuple(float(v) for v in dict.fromkeys(np.round(x).astype(int).tolist()))
        return tuple(float(f"{v:.4g}") for v in x)

    def describe(self) -> dict[str, Any]:
        return {"label": self.label, "unit": self.unit, "nominal": self.nominal, "first": self.first,
                "max": self.max, "spacing": self.spacing, "random": self.random,
                "description": self.description}  # fmt: skip


CRITERIA: tuple[Criterion, ...] = (
    Criterion("payload", "payload", "kg", 0.0, 0.25, 20.0, "log", False,
              "a solid sphere of this mass welded at the flange (the controllers keep the nominal model)"),
    Criterion("friction", "friction", "x", 1.0, 1.5, 100.0, "log", False,
              "every joint's viscous friction scaled by this factor"),
    Criterion("mass", "link mass", "+-%", 0.0, 2.0, 90.0, "log", True,
              "each link's mass (and inertia) times a seeded factor uniform in [1 - x, 1 + x]"),
    Criterion("q_noise", "q noise", "mrad", 0.0, 0.2, 20.0, "log", True,
              "Gaussian noise of this standard deviation on every measured joint position"),
    Criterion("qd_noise", "qd noise", "rad/s", 0.0, 0.01, 1.0, "log", True,
              "Gaussian noise of this standard deviation on every measured joint velocity"),
    Criterion("qd_noise_filtered", "qd noise + filter", "rad/s", 0.0, 0.01, 1.0, "log", True,
              f"as qd_noise, the controller reading the velocities through a first-order low-pass filter "
              f"(time constant {FILTER_TIME_CONSTANT_S:g} s)"),
    Criterion("torque_noise", "torque noise", "% limit", 0.0, 1.0, 100.0, "log", True,
              "Gaussian noise on the applied torque, standard deviation this share of each joint's torque limit (eq. 5 on the IRp-6)"),
    Criterion("lag", "torque lag k", "-", 1.0, 0.8, 0.05, "log", False,
              "actuator response tau_k = tau_{k-1} + k (tau_des_k - tau_{k-1}) per control step; k = 1: no lag"),
    Criterion("delay", "delay", "steps", 0.0, 1.0, 10.0, "integer", False,
              "the controller sees the measurement of this many control steps ago"),
    Criterion("perturbation", "perturbations", "% limit", 0.0, 10.0, 500.0, "log", True,
              f"{PERTURBATION_COUNT} external torque pulses of {PERTURBATION_WIDTH_S:g} s at seeded times in the "
              "first half of the run on seeded joints, each this share of the joint's torque limit, seeded sign"),
)  # fmt: skip
"""The criteria, in the leaderboard's column order."""

CRITERION_NAMES = tuple(c.name for c in CRITERIA)
BY_NAME = {c.name: c for c in CRITERIA}


@dataclass(frozen=True)
class Setup:
    """Every perturbation of one run (all defaults: the nominal closed loop).

    Attributes:
        payload_kg: payload at the flange [kg].
        friction_scale: factor on viscous friction [-].
        mass_spread: relative link-mass perturbation [-].
        mass_seed: seed of the link-mass factors.
        q_noise_rad: position noise standard deviation [rad].
        qd_noise_rad_s: velocity noise standard deviation [rad/s].
        noise_seed: seed of the measurement noise.
        qd_filter_s: velocity filter time constant [s] (0: no filter).
        torque_noise: torque noise standard deviation / torque limit [-].
        torque_seed: seed of the torque noise.
        lag_k: actuator response factor per step [-] (1: no lag).
        delay_steps: measurement delay [control steps].
        perturbation: perturbation pulse magnitude / torque limit [-].
        perturbation_seed: seed of the pulses.
    """

    payload_kg: float = 0.0
    friction_scale: float = 1.0
    mass_spread: float = 0.0
    mass_seed: int = 0
    q_noise_rad: float = 0.0
    qd_noise_rad_s: float = 0.0
    noise_seed: int = 0
    qd_filter_s: float = 0.0
    torque_noise: float = 0.0
    torque_seed: int = 0
    lag_k: float = 1.0
    delay_steps: int = 0
    perturbation: float = 0.0
    perturbation_seed: int = 0

    def label(self) -> str:
        """The fields that differ from nominal, e.g. ``payload_kg=2`` (``nominal`` if none)."""
        default = Setup()
        parts = [f"{f.name}={getattr(self, f.name):g}" for f in fields(self)
                 if getattr(self, f.name) != getattr(default, f.name)]  # fmt: skip
        return ",".join(parts) or "nominal"

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    def hooks(self, Ts: float, horizon_s: float, torque_limit: tuple[float, ...] | None = None):
        """``(plant perturbation, sensor, actuator, disturbance)`` of one run (fresh state).

        Args:
            Ts: control period [s].
            horizon_s: simulated time [s] (the span of the perturbation pulses).
            torque_limit: the arm's torque limits [N m] that scale torque noise and pulses
                (None: the IRp-6's, eq. 5).
        """
        plant = PlantPerturbation(self.payload_kg, self.friction_scale, self.mass_spread, self.mass_seed).validated()
        sensors = []
        if self.q_noise_rad or self.qd_noise_rad_s:
            sensors.append(MeasurementNoise(self.q_noise_rad, self.qd_noise_rad_s, self.noise_seed).validated())
        if self.qd_filter_s:
            sensors.append(VelocityFilter(self.qd_filter_s, Ts).validated().build())
        if self.delay_steps:
            sensors.append(MeasurementDelay(self.delay_steps).validated().build())
        actuators = []
        if self.lag_k != 1.0:
            actuators.append(ActuatorLag(self.lag_k).validated().build())
        if self.torque_noise:
            actuators.append(TorqueNoise(self.torque_noise, self.torque_seed, torque_limit).validated().build())
        disturbance = None
        if self.perturbation:
            disturbance = RandomPerturbations(self.perturbation, self.perturbation_seed, PERTURBATION_COUNT,
                                              PERTURBATION_WIDTH_S, horizon_s, torque_limit).validated().build()  # fmt: skip
        return plant, chain_sensors(sensors), chain_actuators(actuators), disturbance


def setup_for(criterion: str, level: float, seed: int) -> Setup:
    """The setup of ``criterion`` at ``level`` (in the criterion's unit) with ``seed``.

    The nominal level gives the nominal setup whatever the seed (``seed`` is used only by
    a random criterion).
    """
    c = BY_NAME[criterion]
    if level == c.nominal:
        return Setup()
    s = Setup()
    if not c.random:
        seed = 0
    if criterion == "payload":
        return replace(s, payload_kg=level)
    if criterion == "friction":
        return replace(s, friction_scale=level)
    if criterion == "mass":
        return replace(s, mass_spread=level / 100.0, mass_seed=seed)
    if criterion == "q_noise":
        return replace(s, q_noise_rad=level / 1000.0, noise_seed=seed)
    if criterion == "qd_noise":
        return replace(s, qd_noise_rad_s=level, noise_seed=seed)
    if criterion == "qd_noise_filtered":
        return replace(s, qd_noise_rad_s=level, noise_seed=seed, qd_filter_s=FILTER_TIME_CONSTANT_S)
    if criterion == "torque_noise":
        return replace(s, torque_noise=level / 100.0, torque_seed=seed)
    if criterion == "lag":
        return replace(s, lag_k=level)
    if criterion == "delay":
        return replace(s, delay_steps=int(level))
    return replace(s, perturbation=level / 100.0, perturbation_seed=seed)
