"""Random perturbation torques on the plant: seeded rectangular pulses (``qfrc_applied``)."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from irp6_mj.model.params import PAPER
from irp6_mj.model.plant import check_count
from irp6_mj.simulation.faults import TorquePulse
from irp6_mj.studies.leaderboard.perturbations import check_real


@dataclass(frozen=True)
class RandomPerturbations:
    """``count`` rectangular external torque pulses at seeded random times and joints.

    Pulse i acts on joint j_i (uniform in 1..n) from t_i (uniform in [0, horizon_s -
    width_s]) for ``width_s``, with torque +-fraction x the joint's torque limit (sign
    uniform); pulses add where they overlap.

    Attributes:
        fraction: pulse magnitude as a fraction of the joint's torque limit [-], in [0, 10].
        seed: seed of the pulses' times, joints and signs, integer >= 0.
        count: number of pulses, integer >= 1.
        width_s: length of each pulse [s], > 0.
        horizon_s: the pulses start within [0, horizon_s - width_s] [s], >= width_s.
        torque_limit: the arm's torque limits [N m], one per joint (None: the IRp-6's, eq. 5).
    """

    fraction: float = 0.0
    seed: int = 0
    count: int = 3
    width_s: float = 0.1
    horizon_s: float = 6.0
    torque_limit: tuple[float, ...] | None = None

    def validated(self) -> RandomPerturbations:
        width = check_real("perturbations.width_s", self.width_s, 0.0, math.inf, "(0, inf) s", open_lo=True)
        return RandomPerturbations(
            fraction=check_real("perturbations.fraction", self.fraction, 0.0, 10.0, "[0, 10] (of the limit)"),
            seed=check_count(self.seed, "perturbations.seed", 0),
            count=check_count(self.count, "perturbations.count", 1),
            width_s=width,
            horizon_s=check_real("perturbations.horizon_s", self.horizon_s, width, math.inf, f"[{width:g}, inf) s"),
            torque_limit=self.torque_limit,
        )

    def pulses(self) -> tuple[TorquePulse, ...]:
        """The pulses this record stands for."""
        rng = np.random.default_rng(self.seed)
        starts = rng.uniform(0.0, self.horizon_s - self.width_s, self.count)
        limit = PAPER.torque_limit if self.torque_limit is None else np.asarray(self.torque_limit, float)
        joints = rng.integers(1, len(limit) + 1, self.count)
        signs = rng.choice((-1.0, 1.0), self.count)
        return tuple(
            TorquePulse(
                joint=int(j),
                magnitude_nm=float(s * self.fraction * limit[j - 1]),
                t_start_s=float(t),
                duration_s=self.width_s,
            )  # fmt: skip
            for t, j, s in zip(starts, joints, signs, strict=True)
        )

    def build(self) -> Callable[[float], np.ndarray]:
        pulses = self.pulses()
        n = len(PAPER.torque_limit) if self.torque_limit is None else len(self.torque_limit)

        def disturbance(t: float) -> np.ndarray:
            return np.sum([p(t, n) for p in pulses], axis=0)

        return disturbance
