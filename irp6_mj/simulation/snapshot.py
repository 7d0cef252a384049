"""What a stepped simulation reports between steps: the state, a snapshot of the step,
and the changes made (:class:`Event`)."""

from __future__ import annotations

from dataclasses import dataclass, fields, is_dataclass
from typing import Any

import numpy as np


@dataclass(frozen=True)
class JointState:
    """A joint state.

    Attributes:
        q: joint positions [rad], (n,).
        qd: joint velocities [rad/s], (n,).
    """

    q: np.ndarray
    qd: np.ndarray


@dataclass(frozen=True)
class Snapshot:
    """Where a simulation stands at control step ``k`` (before that step is computed).

    Attributes:
        k: control step [-] (0 at the start; ``n_steps`` at the end).
        t: simulation time k Ts [s].
        q, qd: plant state [rad], [rad/s], (n,).
        q_d, qd_d: desired state at step k [rad], [rad/s], (n,).
        error: q_d - q [rad], (n,).
        tau_cmd: torque commanded in the last step [N m], (n,); None before the first step.
        tau: torque applied (saturated to eq. 5) in the last step [N m], (n,); None
            before the first step.
        controller: name of the controller in charge.
        status: ``"ok"`` or ``"diverged"``.
    """

    k: int
    t: float
    q: np.ndarray
    qd: np.ndarray
    q_d: np.ndarray
    qd_d: np.ndarray
    error: np.ndarray
    tau_cmd: np.ndarray | None
    tau: np.ndarray | None
    controller: str
    status: str


@dataclass(frozen=True)
class Event:
    """A change made between steps.

    Attributes:
        k: control step from which the change acts [-].
        t: its time k Ts [s].
        kind: ``"params"`` (parameter change) or ``"controller"`` (controller swap).
        detail: what changed, e.g. ``"ctc-pd.kp=[650, ...]"`` or ``"ctc-pd -> mpc"``.
    """

    k: int
    t: float
    kind: str
    detail: str


def same_parameters(a: Any, b: Any) -> bool:
    """Equality of parameter records whose fields may be numpy arrays."""
    if is_dataclass(a) and is_dataclass(b):
        return type(a) is type(b) and all(same_parameters(getattr(a, f.name), getattr(b, f.name)) for f in fields(a))
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return np.shape(a) == np.shape(b) and bool(np.array_equal(a, b))
    return a == b


def describe_value(value: Any) -> str:
    """A parameter value, short, for an :class:`Event`'s detail (``[650, 650, ...]``)."""
    if isinstance(value, (list, tuple, np.ndarray)):
        return "[" + ", ".join(f"{float(v):g}" if np.isscalar(v) else str(v) for v in value) + "]"
    return repr(value)
