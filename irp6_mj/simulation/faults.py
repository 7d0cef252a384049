"""Faults a run should survive: a torque pulse, measurement noise, failing QP solves.

Each fault is a small frozen dataclass, validated on construction of a study (every
field names its allowed range), that :func:`run_with_faults` plugs into the closed loop:

* :class:`TorquePulse`: an external torque on one joint for a while (``qfrc_applied``);
* :class:`MeasurementNoise`: Gaussian noise on the measured q and qd the controller sees
  (the logged state is the true one), reproducible from its seed and the step index;
* :class:`QpFailure`: the MPC's QP solves of some steps report failure, so the
  controller takes its fallback; each one is counted in ``qp_fallbacks``.

The metrics of a faulted run carry a ``faults`` list describing what was injected (and,
for a QP failure, how many solves were made to fail), next to ``status`` and
``diverged_reason``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any

import mujoco
import numpy as np

from irp6_mj.control.base import Controller, QpController
from irp6_mj.control.params import ControllerSet
from irp6_mj.errors import ParameterError
from irp6_mj.model.robots import Robot
from irp6_mj.simulation.closed_loop import SensorModel
from irp6_mj.simulation.runner import RunResult, robot_parameters, run
from irp6_mj.simulation.scenarios import Scenario
from irp6_mj.validation import check_int, check_real

INJECTED_FAILURE = "injected failure"
"""Fallback reason the MPC records for a solve failed on purpose (``inject_qp_failure``)."""

PULSE_MAX_NM = 1e6
"""Largest |torque pulse| accepted [N m] (far beyond any actuator: for divergence tests)."""


@dataclass(frozen=True)
class TorquePulse:
    """A rectangular external torque on one joint.

    Attributes:
        joint: joint number 1..n (n = 6 on the IRp-6).
        magnitude_nm: torque [N m], |value| <= 1e6.
        t_start_s: start time [s], >= 0.
        duration_s: length of the pulse [s], > 0.
    """

    joint: int = 2
    magnitude_nm: float = 100.0
    t_start_s: float = 0.5
    duration_s: float = 0.1
    kind = "torque_pulse"

    def validated(self, n: int = 6) -> TorquePulse:
        """A checked copy for an arm of ``n`` joints (the IRp-6's six by default)."""
        return TorquePulse(
            joint=check_int("pulse.joint", self.joint, 1, n),
            magnitude_nm=check_real(
                "pulse.magnitude_nm",
                self.magnitude_nm,
                -PULSE_MAX_NM,
                PULSE_MAX_NM,
                f"[-{PULSE_MAX_NM:g}, {PULSE_MAX_NM:g}] N m",
            ),  # fmt: skip
            t_start_s=check_real("pulse.t_start_s", self.t_start_s, 0.0, math.inf, "[0, inf) s"),
            duration_s=check_real("pulse.duration_s", self.duration_s, 0.0, math.inf, "(0, inf) s", open_lo=True),
        )

    def __call__(self, t: float, n: int = 6) -> np.ndarray:
        """The external torque [N m], (n,), at time ``t`` [s] on an arm of ``n`` joints."""
        tau = np.zeros(n)
        if self.t_start_s <= t < self.t_start_s + self.duration_s:
            tau[self.joint - 1] = self.magnitude_nm
        return tau

    def describe(self) -> dict[str, Any]:
        return {"kind": self.kind, **asdict(self)}


@dataclass(frozen=True)
class MeasurementNoise:
    """Zero-mean Gaussian noise on the measured joint positions and velocities.

    The noise of step k is drawn from a generator seeded with ``(seed, k)``, so a run is
    reproducible and independent of how often the loop is stepped.

    Attributes:
        q_std_rad: standard deviation on q [rad], in [0, 0.5].
        qd_std_rad_s: standard deviation on qd [rad/s], in [0, 10].
        seed: noise seed, integer >= 0.
    """

    q_std_rad: float = 1e-3
    qd_std_rad_s: float = 1e-2
    seed: int = 0
    kind = "measurement_noise"

    def validated(self) -> MeasurementNoise:
        return MeasurementNoise(
            q_std_rad=check_real("noise.q_std_rad", self.q_std_rad, 0.0, 0.5, "[0, 0.5] rad"),
            qd_std_rad_s=check_real("noise.qd_std_rad_s", self.qd_std_rad_s, 0.0, 10.0, "[0, 10] rad/s"),
            seed=check_int("noise.seed", self.seed, 0),
        )

    def __call__(self, k: int, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        rng = np.random.default_rng((self.seed, k))
        n = rng.standard_normal((2, q.size))
        return q + self.q_std_rad * n[0], qd + self.qd_std_rad_s * n[1]

    def describe(self) -> dict[str, Any]:
        return {"kind": self.kind, **asdict(self)}


@dataclass(frozen=True)
class QpFailure:
    """Make the MPC's QP solves fail for ``steps`` control steps from ``t_start_s``.

    Attributes:
        t_start_s: time of the first failing solve [s], >= 0.
        steps: number of consecutive control steps whose solve fails, integer >= 1.
    """

    t_start_s: float = 0.3
    steps: int = 5
    kind = "qp_failure"

    def validated(self) -> QpFailure:
        return QpFailure(
            t_start_s=check_real("qp_failure.t_start_s", self.t_start_s, 0.0, math.inf, "[0, inf) s"),
            steps=check_int("qp_failure.steps", self.steps, 1),
        )

    def describe(self) -> dict[str, Any]:
        return {"kind": self.kind, **asdict(self)}


Fault = TorquePulse | MeasurementNoise | QpFailure


def _inject_qp_failure(ctrl: Controller, steps: Sequence[int]) -> None:
    if not isinstance(ctrl, QpController):
        raise ParameterError(
            f"a qp_failure fault needs a controller that solves a QP (mpc, hybrid); {ctrl.name!r} does not"
        )
    ctrl.inject_qp_failure(steps)


def _combine_disturbances(pulses: list[TorquePulse], n: int = 6):
    if not pulses:
        return None
    if len(pulses) == 1 and n == 6:
        return pulses[0]

    def disturbance(t: float) -> np.ndarray:
        return np.sum([p(t, n) for p in pulses], axis=0)

    return disturbance


def chain_sensors(sensors: Sequence[SensorModel]) -> SensorModel | None:
    """The measurement models applied in order (None when there are none)."""
    if not sensors:
        return None
    if len(sensors) == 1:
        return sensors[0]

    def sensor(k: int, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        for s in sensors:
            q, qd = s(k, q, qd)
        return q, qd

    return sensor


def validate_faults(faults: Sequence[Fault], n: int = 6) -> tuple[Fault, ...]:
    """Validate every fault for an arm of ``n`` joints (raises :class:`~irp6_mj.errors.ParameterError`)."""
    out = []
    for f in faults:
        if not isinstance(f, (TorquePulse, MeasurementNoise, QpFailure)):
            raise ParameterError(f"unknown fault {f!r}; expected TorquePulse, MeasurementNoise or QpFailure")
        out.append(f.validated(n) if isinstance(f, TorquePulse) else f.validated())
    return tuple(out)


def run_with_faults(
    controller: str,
    scenario: str | Scenario | None = None,
    params: ControllerSet | str | None = None,
    faults: Sequence[Fault] = (),
    *,
    robot: Robot | None = None,
    plant: mujoco.MjModel | None = None,
    controller_model: mujoco.MjModel | None = None,
    params_name: str | None = None,
    extra: dict[str, Any] | None = None,
) -> RunResult:
    """Like :func:`irp6_mj.simulation.runner.run`, with ``faults`` injected; metrics gain ``faults``.

    Args:
        controller: controller name.
        scenario: scenario name or object (default as :func:`~irp6_mj.simulation.runner.run`:
            the IRp-6's ``paper``, another arm's ``reach``).
        params: parameter set or its name (default: the robot's, the paper set on the IRp-6).
        faults: the faults to inject (validated here).
        robot: the arm (default None: the IRp-6), as :func:`~irp6_mj.simulation.runner.run`'s.
        plant: simulated model (default the robot's, ``models/scene.xml`` for the IRp-6).
        controller_model: the model the controller reads (default: the plant).
        params_name: label of the parameter set in the metrics.
        extra: further metric keys.
    """
    n = robot.n if robot is not None else 6
    faults = validate_faults(faults, n)
    params, label = robot_parameters(robot, params)
    params_name = params_name or label
    pulses = [f for f in faults if isinstance(f, TorquePulse)]
    noises = [f for f in faults if isinstance(f, MeasurementNoise)]
    failing: set[int] = set()
    for f in faults:
        if isinstance(f, QpFailure):
            k0 = int(round(f.t_start_s / params.Ts))
            failing.update(range(k0, k0 + f.steps))
    result = run(
        controller,
        scenario,
        params,
        robot=robot,
        plant=plant,
        controller_model=controller_model,
        sensor=chain_sensors(noises),
        disturbance=_combine_disturbances(pulses, n),
        params_name=params_name,
        configure=(lambda ctrl: _inject_qp_failure(ctrl, sorted(failing))) if failing else None,
        extra=extra,
    )
    reasons = result.controller.stats.fallback_reasons
    described = []
    for f in faults:
        d = f.describe()
        if isinstance(f, QpFailure):  # how many solves were actually failed on purpose
            d["failed_solves"] = int(sum(r == INJECTED_FAILURE for r in reasons))
        described.append(d)
    result.metrics["faults"] = described
    return result
