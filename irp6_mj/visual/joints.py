"""The arm's joints as the pictures show them: names, ranges and where a pose stands.

:class:`ArmJoints` is read from the compiled model (:meth:`ArmJoints.from_model`): one
entry per hinge or slide joint, its name, and its range where the model gives one
(``jnt_range``, whether or not the joint is ``limited``); a joint without a range has
infinite bounds and is never outside it. A run's pictures take their joints from the run
itself (:meth:`ArmJoints.from_limits` of the log's
:class:`~irp6_mj.model.limits.ArmLimits`, :func:`limits_of`), the model giving only which
joints slide. The overlay (:mod:`irp6_mj.visual.overlay`) and the limit tint
(:mod:`irp6_mj.visual.renderer`) take their n, names and ranges from it, so any arm is
drawn the same way. Where the ranges are the IRp-6's Table 1, the overlay says so.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import mujoco
import numpy as np

from irp6_mj.errors import ParameterError
from irp6_mj.model.limits import IRP6_LIMITS, ArmLimits
from irp6_mj.model.params import limit_violation

TINT_TOL = 1e-3
"""Excess over a joint's limit [rad] below which it does not count as outside (an MPC that
keeps its limits to the solver's accuracy rests on them)."""
SEPARATORS = "_-. "
"""Characters at which :attr:`ArmJoints.short_names` cuts a shared prefix or suffix."""
AT_LIMIT_TOL = np.deg2rad(1.0)
"""Distance [rad] from a limit within which a joint counts as held at it."""


@dataclass(frozen=True)
class ArmJoints:
    """The joints an overlay shows, in the order of ``qpos``.

    Attributes:
        names: joint names, (n,).
        lower, upper: range [rad] (or [m] for a slide joint), (n,); ``-inf``/``inf``
            where the model gives none.
        source: what the ranges are, for the overlay's words (``"Table 1"``; empty for a
            model's own ranges).
        angular: per joint, whether it turns (hinge, shown in degrees) or slides (shown
            in millimetres); default all hinges.
    """

    names: tuple[str, ...]
    lower: np.ndarray
    upper: np.ndarray
    source: str = ""
    angular: tuple[bool, ...] = ()

    def __post_init__(self) -> None:
        if not self.angular:
            object.__setattr__(self, "angular", (True,) * len(self.names))

    @property
    def n(self) -> int:
        """Number of joints."""
        return len(self.names)

    @property
    def limit_words(self) -> str:
        """The limits' name in a sentence: ``"Table 1 limit"`` or ``"its limit"``."""
        return f"{self.source} limit" if self.source else "its limit"

    @property
    def range_words(self) -> str:
        """The ranges' name in a sentence: ``"Table 1"`` or ``"its range"``."""
        return self.source or "its range"

    def validated(self) -> ArmJoints:
        """This record, checked: one name and one ``lower <= upper`` pair per joint.

        Raises:
            ParameterError: naming the field, its value and what was expected.
        """
        lo, hi = np.asarray(self.lower, float), np.asarray(self.upper, float)
        if self.n == 0:
            raise ParameterError("names must name at least one joint, got ()")
        if len(self.angular) != self.n:
            raise ParameterError(f"angular must have {self.n} entries, got {len(self.angular)}")
        if lo.shape != (self.n,) or hi.shape != (self.n,):
            raise ParameterError(f"lower and upper must have shape ({self.n},), got {lo.shape} and {hi.shape}")
        if np.any(np.isnan(lo)) or np.any(np.isnan(hi)) or np.any(lo > hi):
            raise ParameterError(f"lower must be <= upper for every joint, got lower={lo} upper={hi}")
        return self

    @classmethod
    def from_model(cls, model: mujoco.MjModel) -> ArmJoints:
        """The model's hinge and slide joints (names ``j<i>`` where unnamed) and ranges.

        The ranges are marked as Table 1 where they equal the paper's (the IRp-6 model).
        """
        kinds = (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))
        ids = [j for j in range(model.njnt) if int(model.jnt_type[j]) in kinds]
        names = tuple(mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j) or f"j{k + 1}" for k, j in enumerate(ids))
        rng = np.array([model.jnt_range[j] for j in ids], float).reshape(-1, 2)
        unset = rng[:, 0] >= rng[:, 1]  # MuJoCo's "no range": (0, 0)
        lower = np.where(unset, -np.inf, rng[:, 0])
        upper = np.where(unset, np.inf, rng[:, 1])
        angular = tuple(int(model.jnt_type[j]) == int(mujoco.mjtJoint.mjJNT_HINGE) for j in ids)
        return cls(names, lower, upper, _source(lower, upper), angular).validated()

    @classmethod
    def from_limits(cls, limits: ArmLimits, model: mujoco.MjModel | None = None) -> ArmJoints:
        """The joints of ``limits`` (a run's arm): its names and ranges (+-inf where a joint
        has none); a joint is shown sliding where ``model`` has a slide joint of its name.

        The ranges are marked as Table 1 where they are the IRp-6's.
        """
        slide = int(mujoco.mjtJoint.mjJNT_SLIDE)
        kinds = {} if model is None else {model.joint(j).name: int(model.jnt_type[j]) for j in range(model.njnt)}
        angular = tuple(kinds.get(name) != slide for name in limits.names)
        lower, upper = np.array(limits.q_min, float), np.array(limits.q_max, float)
        return cls(tuple(limits.names), lower, upper, _source(lower, upper), angular).validated()

    @property
    def short_names(self) -> tuple[str, ...]:
        """The names without the prefix and suffix they all share (``shoulder_pan_joint``,
        ``elbow_joint`` -> ``shoulder_pan``, ``elbow``; ``joint_1``... -> ``1``...), cut at a
        separator (:data:`SEPARATORS`); the names themselves where nothing is shared or a
        name would be left empty. The gauges use them where a full name does not fit."""
        names = self.names
        if len(names) < 2:
            return names
        pre = os.path.commonprefix(list(names))
        suf = os.path.commonprefix([x[::-1] for x in names])[::-1]
        pre = pre[: max((i + 1 for i, ch in enumerate(pre) if ch in SEPARATORS), default=0)]
        cut = [i for i, ch in enumerate(suf) if ch in SEPARATORS]
        suf = suf[cut[0] :] if cut else ""
        out = tuple(x[len(pre) : len(x) - len(suf)] for x in names)
        return out if all(out) and len(set(out)) == len(out) else names

    @property
    def limited(self) -> np.ndarray:
        """Per joint: whether it has a finite range (a limit line and a tint), (n,) bool."""
        return np.isfinite(self.lower) & np.isfinite(self.upper)

    def violation(self, q: np.ndarray) -> np.ndarray:
        """How far each joint of ``q`` (..., n) lies outside its range, 0 inside (:func:`limit_violation`)."""
        return limit_violation(q, self.lower, self.upper)

    def outside(self, q: np.ndarray, tol: float = TINT_TOL) -> np.ndarray:
        """Boolean mask (n,) of joints more than ``tol`` outside their range."""
        return self.violation(q) > tol

    def at_limit(self, q: np.ndarray, tol: float = AT_LIMIT_TOL) -> np.ndarray:
        """Boolean mask (n,) of joints within ``tol`` of a limit, outside included."""
        q = np.asarray(q, float)
        return (q <= self.lower + tol) | (q >= self.upper - tol)


def _source(lower: np.ndarray, upper: np.ndarray) -> str:
    """``"Table 1"`` where the ranges are the IRp-6's, else ``""``."""
    ref = IRP6_LIMITS
    same = lower.shape == ref.q_min.shape and np.allclose(lower, ref.q_min) and np.allclose(upper, ref.q_max)
    return "Table 1" if same else ""


def limits_of(log: object, limits: ArmLimits | None = None) -> ArmLimits:
    """The arm of a run: ``limits`` where given, else the log's own (``RunLog.limits``),
    else the IRp-6's (a log saved before logs carried their arm)."""
    if limits is not None:
        return limits
    own = getattr(log, "limits", None)
    return own if isinstance(own, ArmLimits) else IRP6_LIMITS
