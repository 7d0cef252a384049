"""What a robustness study runs: the mismatch grid, the fault cases, the tolerance rule,
and :class:`StudySpec`, which validates them."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

from irp6_mj.control.params import ControllerSet
from irp6_mj.control.sets import parameter_set
from irp6_mj.errors import ParameterError
from irp6_mj.model.plant import check_friction_scale, check_mass_spread, check_payload
from irp6_mj.simulation.faults import Fault, MeasurementNoise, QpFailure, TorquePulse, validate_faults
from irp6_mj.validation import check_count

AXES = ("payload", "friction", "mass")
AXIS_KEYS = {"payload": "payload_kg", "friction": "friction_scale", "mass": "mass_spread"}
AXIS_NOMINAL = {"payload": 0.0, "friction": 1.0, "mass": 0.0}
AXIS_LABELS = {"payload": "payload at the flange [kg]", "friction": "friction scale [-]",
               "mass": "link-mass spread [+-%]"}  # fmt: skip

DEFAULT_GRID: dict[str, tuple[float, ...]] = {
    "payload_kg": (0.0, 1.0, 2.0, 3.0, 4.0, 5.0),
    "friction_scale": (0.5, 0.75, 1.0, 1.5, 2.0),
    "mass_spread": (0.0, 0.05, 0.1, 0.15, 0.2),
}
QUICK_GRID: dict[str, tuple[float, ...]] = {
    "payload_kg": (0.0, 5.0),
    "friction_scale": (0.5, 2.0),
    "mass_spread": (0.2,),
}
DEFAULT_SEEDS, QUICK_SEEDS = 5, 1

DEFAULT_FAULTS: dict[str, tuple[Fault, ...]] = {
    "torque-pulse": (TorquePulse(joint=2, magnitude_nm=100.0, t_start_s=0.5, duration_s=0.1),),
    "sensor-noise": (MeasurementNoise(q_std_rad=1e-3, qd_std_rad_s=1e-2, seed=0),),
    "qp-failure": (QpFailure(t_start_s=0.3, steps=5),),
}
"""The study's fault cases, each run on the nominal plant (qp-failure: QP controllers only)."""

MAX_SEEDS = 1000
"""Most link-mass draws per spread level (each is a closed-loop run per controller)."""


def _check_seeds(value: Any) -> int:
    seeds = check_count(value, "seeds", 1)
    if seeds > MAX_SEEDS:
        raise ParameterError(f"seeds = {seeds} is outside the allowed range: an integer in [1, {MAX_SEEDS}]")
    return seeds


TOL_RMS_FACTOR = 2.0
"""A mismatch is tolerated if the run stays ok and its RMS error is at most this times nominal..."""
TOL_RMS_ABS = 1e-3
"""... plus this [rad], ..."""
TOL_EXCESS_RAD = 0.01
"""... and its Table 1 violation (beyond the reference's) is at most the same factor times
nominal plus this [rad]."""


@dataclass(frozen=True)
class StudySpec:
    """What a robustness study runs.

    Attributes:
        scenario: scenario name.
        controllers: controller names.
        params: the controllers' parameter set (validated).
        params_name: its label.
        payload_kg: payload levels [kg], each in [0, 50].
        friction_scale: friction factors, each in (0, 100].
        mass_spread: link-mass spreads (fractions), each in [0, 0.9].
        seeds: mass-perturbation draws per spread level, integer >= 1.
        seed: first mass seed (draws use seed, seed + 1, ...), integer >= 0.
        faults: named fault cases run on the nominal plant (empty: none).
    """

    scenario: str = "paper"
    controllers: tuple[str, ...] = ("ctc-pd", "computed-torque", "mpc", "hybrid")
    params: ControllerSet | None = None
    params_name: str = "paper"
    payload_kg: tuple[float, ...] = DEFAULT_GRID["payload_kg"]
    friction_scale: tuple[float, ...] = DEFAULT_GRID["friction_scale"]
    mass_spread: tuple[float, ...] = DEFAULT_GRID["mass_spread"]
    seeds: int = DEFAULT_SEEDS
    seed: int = 0
    faults: dict[str, tuple[Fault, ...]] = field(default_factory=lambda: dict(DEFAULT_FAULTS))

    def validated(self) -> StudySpec:
        from irp6_mj.control import CONTROLLERS
        from irp6_mj.simulation.scenarios import get_scenario

        get_scenario(self.scenario)
        if isinstance(self.controllers, str) or not self.controllers:
            raise ParameterError(
                f"controllers must be a non-empty list of {list(CONTROLLERS)}, got {self.controllers!r}"
            )
        for c in self.controllers:
            if c not in CONTROLLERS:
                raise ParameterError(f"controllers: unknown controller {c!r}; expected some of {list(CONTROLLERS)}")
        if len(set(self.controllers)) != len(self.controllers):
            raise ParameterError(f"controllers lists a controller twice: {list(self.controllers)}")
        params = parameter_set("paper") if self.params is None else self.params.validated()

        def levels(key: str, check: Callable[[Any, str], float]) -> tuple[float, ...]:
            values = getattr(self, key)
            if isinstance(values, (str, bytes)) or not isinstance(values, Sequence):
                raise ParameterError(f"{key} must be a list of numbers, got {values!r}")
            out = tuple(sorted({check(v, key) for v in values}))
            return out

        faults = {}
        if not isinstance(self.faults, dict):
            raise ParameterError(f"faults must map a case name to a list of faults, got {self.faults!r}")
        for name, fs in self.faults.items():
            faults[str(name)] = validate_faults(fs)
        return replace(
            self,
            controllers=tuple(self.controllers),
            params=params,
            payload_kg=levels("payload_kg", check_payload),
            friction_scale=levels("friction_scale", check_friction_scale),
            mass_spread=levels("mass_spread", check_mass_spread),
            seeds=_check_seeds(self.seeds),
            seed=check_count(self.seed, "seed", 0),
            faults=faults,
        )

    def describe(self) -> dict[str, Any]:
        return {
            "scenario": self.scenario,
            "controllers": list(self.controllers),
            "params": self.params_name,
            "payload_kg": list(self.payload_kg),
            "friction_scale": list(self.friction_scale),
            "mass_spread": list(self.mass_spread),
            "seeds": self.seeds,
            "mass_seeds": list(range(self.seed, self.seed + self.seeds)),
            "faults": {name: [f.describe() for f in fs] for name, fs in self.faults.items()},
            "tolerance_rule": (
                f"status ok, RMS error <= {TOL_RMS_FACTOR:g} x nominal + {TOL_RMS_ABS:g} rad (worst seed) and "
                f"limit excess <= {TOL_RMS_FACTOR:g} x nominal + {TOL_EXCESS_RAD:g} rad, at this level and every "
                "level nearer nominal"
            ),
        }
