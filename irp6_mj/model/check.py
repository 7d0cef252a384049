"""Cross-check of the MuJoCo dynamics terms against the analytic Newton-Euler model."""

from __future__ import annotations

from typing import NamedTuple

import mujoco
import numpy as np

from irp6_mj.errors import ModelError, ParameterError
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


MAX_SAMPLES = 10_000
"""Most random states a cross-check draws (the numpy Newton-Euler takes some 7 ms a state:
about a minute)."""


def check_sampling(samples: int, seed: int) -> None:
    """``samples`` an integer in 1 .. :data:`MAX_SAMPLES` and ``seed`` one >= 0 (numpy's
    generators take no negative seed).

    Raises:
        ParameterError: naming the value and its range.
    """
    if isinstance(samples, bool) or not isinstance(samples, (int, np.integer)) or not 1 <= samples <= MAX_SAMPLES:
        raise ParameterError(f"samples must be an integer in 1 .. {MAX_SAMPLES}, got {samples!r}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ParameterError(f"seed must be an integer >= 0, got {seed!r}")


def cross_check(samples: int = 200, seed: int = 0, model_path: str | None = None) -> list[TermAgreement]:
    """Evaluate both dynamics at random states and compare term by term.

    Positions are drawn over the full joint circle [-pi, pi), velocities up to
    :data:`MAX_SPEED`.

    Args:
        samples: number of random states (1 .. :data:`MAX_SAMPLES`).
        seed: seed of the random generator (>= 0).
        model_path: MJCF file of the IRp-6 (default ``models/scene.xml``).

    Raises:
        ParameterError: ``samples`` or ``seed`` out of range (:func:`check_sampling`).
        ModelError: the model is not the IRp-6's (not six hinges on bodies ``link1`` ..
            ``link6``): the analytic side is the IRp-6's alone; another arm goes through
            :func:`~irp6_mj.model.arm_check.cross_check_arm`.
    """
    check_sampling(samples, seed)
    rng = np.random.default_rng(seed)
    model = load_model(model_path)
    _check_irp6(model, model_path)
    mj = MujocoDynamics(model)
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


def _check_irp6(model: mujoco.MjModel, model_path: str | None) -> None:
    """The IRp-6's structure: six hinge joints, on bodies ``link1`` .. ``link6``."""
    names = {model.body(i).name for i in range(model.nbody)}
    links = [f"link{i}" for i in range(1, NJ + 1)]
    hinges = model.njnt == NJ and all(int(t) == int(mujoco.mjtJoint.mjJNT_HINGE) for t in model.jnt_type)
    if not (hinges and all(link in names for link in links)):
        raise ModelError(f"the model {model_path!r} is not the IRp-6 (expected {NJ} hinge joints on bodies "
                         f"{links[0]} .. {links[-1]}); another arm is checked with --robot FILE")  # fmt: skip
