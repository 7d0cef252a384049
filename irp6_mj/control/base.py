"""The controller interface the closed loop drives."""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from irp6_mj.control.params import PdGains
from irp6_mj.control.reference import TrajectoryPoint
from irp6_mj.model.dynamics import MujocoDynamics
from irp6_mj.model.terms import DynamicsTerms


@dataclass
class ControllerStats:
    """Counters a controller keeps over one run.

    Attributes:
        qp_iterations: solver iterations of each control step (0 where the QP was
            skipped because its unconstrained optimum was feasible, or no QP exists).
        qp_solves: QPs handed to a solver.
        qp_skipped: steps whose unconstrained optimum satisfied every constraint.
        qp_fallbacks: solves that did not succeed and fell back to a safe input.
        fallback_reasons: solver status text of each fallback.
    """

    qp_iterations: list[int] = field(default_factory=list)
    qp_solves: int = 0
    qp_skipped: int = 0
    qp_fallbacks: int = 0
    fallback_reasons: list[str] = field(default_factory=list)


class Controller(ABC):
    """A discrete-time joint-torque controller running every ``Ts`` seconds.

    The closed loop calls :meth:`reset` once with the whole sampled reference, then
    :meth:`compute` once per control step ``k``. Controllers read M, N, G, F only through
    :class:`~irp6_mj.model.dynamics.MujocoDynamics`.

    Args:
        dynamics: the dynamics-terms function (its scratch data is the controller's).
        Ts: control period [s].
    """

    name: str = "controller"

    def __init__(self, dynamics: MujocoDynamics, Ts: float) -> None:
        self.dynamics = dynamics
        self.Ts = Ts
        self.stats = ControllerStats()
        self.ref: TrajectoryPoint | None = None
        n = dynamics.model.nv
        self._zero = np.zeros(n)

    def linearisation(self, q0: np.ndarray | None = None) -> DynamicsTerms:
        """M0, N0, G0, F0 at q0 (default 0) and qd0 = 0, the paper's linearisation point."""
        q0 = self._zero if q0 is None else q0
        return self.dynamics(q0, self._zero)

    def reset(self, ref: TrajectoryPoint, q: np.ndarray, qd: np.ndarray, u_prev: np.ndarray | None = None) -> None:
        """Start a run.

        Args:
            ref: desired trajectory sampled at every control step k = 0..K-1+horizon,
                arrays (K + horizon, n).
            q: measured joint positions at k = 0 [rad], (n,).
            qd: measured joint velocities at k = 0 [rad/s], (n,).
            u_prev: torque applied before k = 0 [N m], (n,); default gravity hold G(q).
        """
        self.ref = ref
        self.stats = ControllerStats()

    @property
    def horizon(self) -> int:
        """How many reference samples beyond k the controller reads (0 for CTC)."""
        return 0

    @abstractmethod
    def compute(self, k: int, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Commanded joint torque [N m], (n,), for control step ``k`` at state (q, qd).

        The command may exceed the actuator limits; the plant saturates it and the
        closed loop records that.
        """


class QpController(Controller):
    """A controller that solves a QP every step (the MPC, the hybrid's wrist).

    Subclasses provide the members below; the closed loop, the faults, the studies and
    the bench read them through this interface.
    """

    @property
    @abstractmethod
    def solver_name(self) -> str:
        """The QP backend's name, as recorded in every metrics file."""

    @property
    @abstractmethod
    def diagnostics(self) -> Any:
        """What the QP saw over the run (solver-specific record)."""

    @abstractmethod
    def inject_qp_failure(self, steps: Iterable[int]) -> None:
        """Treat the QP solves of the given control steps as failed (fault tests).

        At each listed step ``k`` (the ``k`` passed to :meth:`compute`, counted from the
        last :meth:`reset`) no QP solution is used: the controller falls back to its
        previous plan shifted by one step, clipped to the bounds, counts
        ``stats.qp_fallbacks`` and records ``"injected failure"`` in
        ``stats.fallback_reasons``. Replaces earlier injections; kept across
        :meth:`reset` and parameter changes. ``inject_qp_failure(())`` clears them.
        """

    @abstractmethod
    def set_params(self, params: Any) -> None:
        """Replace the tuning between steps (validated; the controller keeps its state)."""


class JointPdController(Controller):
    """A controller with diagonal PD gains on every joint of the arm (CTC-PD, computed torque).

    Args:
        dynamics: the dynamics-terms function.
        Ts: control period [s].
        gains: diagonal gains Kp [1/s^2] and Kv [1/s], one per joint each.
    """

    def __init__(self, dynamics: MujocoDynamics, Ts: float, gains: PdGains) -> None:
        super().__init__(dynamics, Ts)
        self.set_gains(gains)

    def set_gains(self, gains: PdGains) -> None:
        """Replace Kp, Kv (validated: one non-negative entry per joint of
        ``dynamics.limits`` each)."""
        self.gains = gains.validated(self.dynamics.limits.n, self.name)
        self._kp = np.asarray(self.gains.kp)
        self._kv = np.asarray(self.gains.kv)
