"""Cross-check of the MuJoCo dynamics terms against the analytic Newton-Euler model."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from irp6_mj.errors import ParameterError
from irp6_mj.model.dynamics import MujocoDynamics
from irp6_mj.model.mjcf import load_model
from irp6_mj.model.params import NJ
from irp6_mj.model.rne import AnalyticDynamics
from irp6_mj.model.terms import DynamicsTerms

REL_TOL = 1e-9
"""Agreement required, relative to the term's magnitude [-]."""
ABS_TOL = 1e-9
"""Agreement required where a term is near zero (magnitude below 1) [SI units]."""
MAX_SPEED = 3.0
"""Joint speeds are drawn uniformly from [-MAX_SPEED, MAX_SPEED] [rad/s]."""


class TermAgreement(NamedTuple):
    """Worst disagreement of one term over all samples.

    Attributes:
        term: ``"M"``, ``"N"``, ``"G"`` or ``"F"``.
        max_abs: largest absolute difference [SI units].
        max_rel: largest difference relative to max(|term|, 1) per sample [-].
        ok: whether every sample agrees to ``REL_TOL`` relative or ``ABS_TOL`` absolute.
    """

    term: str
    max_abs: float
    max_rel: float
    ok: bool


def cross_check(samples: int = 200, seed: int = 0, model_path: str | None = None) -> list[TermAgreement]:
    """Evaluate both dynamics at random states and compare term by term.

    Positions are drawn over the full joint circle [-pi, pi), velocities up to
    :data:`MAX_SPEED`.

    Args:
        samples: number of random states (>= 1).
        seed: seed of the random generator.
        model_path: MJCF file (default ``models/scene.xml``).
    """
    if isinstance(samples, bool) or not isinstance(samples, (int, np.integer)) or samples < 1:
        raise ParameterError(f"samples must be an integer >= 1, got {samples!r}")
    rng = np.random.default_rng(seed)
    mj = MujocoDynamics(load_model(model_path))
    an = AnalyticDynamics()
    worst = {t: [0.0, 0.0] for t in DynamicsTerms._fields}
    ok = dict.fromkeys(DynamicsTerms._fields, True)
    for _ in range(samples):
        q = rng.uniform(-np.pi, np.pi, NJ)
        qd = rng.uniform(-MAX_SPEED, MAX_SPEED, NJ)
        a, b = mj(q, qd), an(q, qd)
        for name, x, y in zip(DynamicsTerms._fields, a, b, strict=True):
            diff = float(np.max(np.abs(x - y)))
            scale = max(float(np.max(np.abs(y))), 1.0)
            worst[name][0] = max(worst[name][0], diff)
            worst[name][1] = max(worst[name][1], diff / scale)
            ok[name] &= diff <= ABS_TOL or diff <= REL_TOL * scale
    return [TermAgreement(t, worst[t][0], worst[t][1], ok[t]) for t in DynamicsTerms._fields]
