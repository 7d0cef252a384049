"""The leaderboard's perturbations that are not a different plant: sensor and actuator models.

Each is a frozen, validated record of its settings plus a ``build`` method that returns a
fresh stateful callable for one run, plugged into :class:`~irp6_mj.simulation.closed_loop.ClosedLoop`:

* sensor side, ``(k, q, qd) -> (q, qd)``: :class:`MeasurementDelay` (the controller sees
  the state of step k - d), :class:`VelocityFilter` (a first-order low-pass filter on the
  measured qd, on the controller's side); measurement noise is
  :class:`irp6_mj.simulation.faults.MeasurementNoise`;
* actuator side, ``(k, tau_cmd) -> tau``: :class:`ActuatorLag`
  (tau_k = tau_{k-1} + k_lag (tau_des_k - tau_{k-1})) and :class:`TorqueNoise`.

Random perturbation torques on the plant are :mod:`irp6_mj.studies.leaderboard.pulses`.

Every random draw comes from a generator seeded with the record's seed (and the step
index), so a run is reproducible and independent of the process it runs in.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from irp6_mj.errors import ParameterError
from irp6_mj.model.params import PAPER
from irp6_mj.validation import check_count

Sensor = Callable[[int, np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]
Actuator = Callable[[int, np.ndarray], np.ndarray]

DELAY_MAX_STEPS = 1000
"""Largest measurement delay [control steps]."""


def check_real(key: str, value: Any, lo: float, hi: float, allowed: str, *, open_lo: bool = False) -> float:
    """Validate a finite number in [lo, hi] (or (lo, hi] with ``open_lo``); ``allowed`` names the range."""
    if isinstance(value, bool):
        raise ParameterError(f"{key} must be a number in {allowed}, got {value!r}")
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"{key} must be a number in {allowed}, got {value!r}") from None
    if not math.isfinite(x) or x < lo or x > hi or (open_lo and x == lo):
        raise ParameterError(f"{key} = {value!r} is outside the allowed range {allowed}")
    return x


@dataclass(frozen=True)
class MeasurementDelay:
    """The controller sees the measurement of ``steps`` control periods ago.

    Before step ``steps`` the first measurement (the state at rest at t = 0) is repeated.

    Attributes:
        steps: delay d [control steps], integer in [0, 1000].
    """

    steps: int = 0

    def validated(self) -> MeasurementDelay:
        steps = check_count(self.steps, "delay.steps", 0)
        if steps > DELAY_MAX_STEPS:
            raise ParameterError(
                f"delay.steps = {steps} is outside the allowed range: an integer in [0, {DELAY_MAX_STEPS}]"
            )
        return MeasurementDelay(steps=steps)

    def build(self) -> Sensor:
        d = self.steps
        past: list[tuple[np.ndarray, np.ndarray]] = []

        def sensor(k: int, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            past.append((np.array(q, float), np.array(qd, float)))
            if len(past) > d + 1:
                past.pop(0)
            q_old, qd_old = past[0]  # step k - d, or step 0 while k < d
            return q_old.copy(), qd_old.copy()

        return sensor


@dataclass(frozen=True)
class VelocityFilter:
    """First-order low-pass filter on the measured joint velocities (controller side).

    y_k = y_{k-1} + a (x_k - y_{k-1}) with a = Ts / (time_constant_s + Ts) (backward-Euler
    discretisation of 1 / (T s + 1)), y_0 = x_0; positions pass unfiltered.

    Attributes:
        time_constant_s: filter time constant T [s], in (0, 1].
        Ts: control period [s], in (0, 1].
    """

    time_constant_s: float = 0.01
    Ts: float = 0.01

    def validated(self) -> VelocityFilter:
        return VelocityFilter(
            time_constant_s=check_real(
                "filter.time_constant_s", self.time_constant_s, 0.0, 1.0, "(0, 1] s", open_lo=True
            ),
            Ts=check_real("filter.Ts", self.Ts, 0.0, 1.0, "(0, 1] s", open_lo=True),
        )

    @property
    def alpha(self) -> float:
        """The filter's gain a per step [-]."""
        return self.Ts / (self.time_constant_s + self.Ts)

    def build(self) -> Sensor:
        a = self.alpha
        state: list[np.ndarray] = []

        def sensor(k: int, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            if not state:
                state.append(np.array(qd, float))
            else:
                state[0] = state[0] + a * (np.asarray(qd, float) - state[0])
            return q, state[0].copy()

        return sensor


@dataclass(frozen=True)
class ActuatorLag:
    """First-order torque response: tau_k = tau_{k-1} + k_lag (tau_des_k - tau_{k-1}).

    The actuator starts settled at the first command (tau_0 = tau_des_0), so after a step
    of the command held for n steps it has covered 1 - (1 - k_lag)^n of the step.

    Attributes:
        k_lag: response factor per control step [-], in (0, 1]; 1 is no lag.
    """

    k_lag: float = 1.0

    def validated(self) -> ActuatorLag:
        return ActuatorLag(k_lag=check_real("lag.k", self.k_lag, 0.0, 1.0, "(0, 1] (1: no lag)", open_lo=True))

    def build(self) -> Actuator:
        kl = self.k_lag
        state: list[np.ndarray] = []

        def actuator(k: int, tau_des: np.ndarray) -> np.ndarray:
            if not state:
                state.append(np.array(tau_des, float))
            else:
                state[0] = state[0] + kl * (np.asarray(tau_des, float) - state[0])
            return state[0].copy()

        return actuator


@dataclass(frozen=True)
class TorqueNoise:
    """Zero-mean Gaussian noise on the applied torque, per joint a share of its torque limit.

    The noise of step k is drawn from a generator seeded with ``(seed, k)``.

    Attributes:
        std_fraction: standard deviation as a fraction of each joint's torque limit [-], in [0, 1].
        seed: noise seed, integer >= 0.
        torque_limit: the arm's torque limits [N m] (None: the IRp-6's, eq. 5).
    """

    std_fraction: float = 0.0
    seed: int = 0
    torque_limit: tuple[float, ...] | None = None

    def validated(self) -> TorqueNoise:
        return TorqueNoise(
            std_fraction=check_real("torque_noise.std_fraction", self.std_fraction, 0.0, 1.0, "[0, 1] (of the limit)"),
            seed=check_count(self.seed, "torque_noise.seed", 0),
            torque_limit=self.torque_limit,
        )

    def build(self) -> Actuator:
        limit = PAPER.torque_limit if self.torque_limit is None else np.asarray(self.torque_limit, float)
        std = self.std_fraction * limit
        seed, n = self.seed, len(limit)

        def actuator(k: int, tau_des: np.ndarray) -> np.ndarray:
            return np.asarray(tau_des, float) + std * np.random.default_rng((seed, k)).standard_normal(n)

        return actuator


def chain_actuators(actuators: Sequence[Actuator]) -> Actuator | None:
    """The actuator models applied in order (None when there are none)."""
    if not actuators:
        return None
    if len(actuators) == 1:
        return actuators[0]

    def actuator(k: int, tau: np.ndarray) -> np.ndarray:
        for a in actuators:
            tau = a(k, tau)
        return tau

    return actuator
