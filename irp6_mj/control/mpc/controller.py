"""The ``mpc`` controller: the linear MPC of eq. 8-13 on all six joints (or a subset)."""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from irp6_mj.control.base import QpController
from irp6_mj.control.mpc.core import LinearMpc, ProblemSpec
from irp6_mj.control.mpc.fixed import FixedModelMpc
from irp6_mj.control.mpc.records import MpcDiagnostics
from irp6_mj.control.mpc.varying import VaryingModelMpc
from irp6_mj.control.params import MpcParams
from irp6_mj.control.reference import TrajectoryPoint
from irp6_mj.model.dynamics import MujocoDynamics


def build_mpc(dynamics: MujocoDynamics, Ts: float, params: MpcParams, joints: Iterable[int],
              known_torque: bool = False, problem: ProblemSpec = None) -> LinearMpc:  # fmt: skip
    """The MPC engine for validated ``params`` on ``joints``.

    :class:`~irp6_mj.control.mpc.fixed.FixedModelMpc` for the fixed model (the paper's
    set-up) with exact soft limits (or hard ones) and no known torque;
    :class:`~irp6_mj.control.mpc.varying.VaryingModelMpc` otherwise. Both solve
    ``problem`` (:class:`~irp6_mj.control.mpc.core.LinearMpc`).
    """
    staged, fixed = params.soft_limits != "penalty", params.linearisation == "initial"  # exact or hard rows
    if staged and fixed and not known_torque:
        return FixedModelMpc(dynamics, Ts, params, joints, problem)
    return VaryingModelMpc(dynamics, Ts, params, joints, problem)


class MpcBackedController(QpController):
    """The :class:`~irp6_mj.control.base.QpController` members of a controller whose
    QPs are those of the engine in :attr:`mpc` (the ``mpc`` controller, the hybrid)."""

    mpc: LinearMpc

    @property
    def solver_name(self) -> str:
        return self.mpc.solver_name

    @property
    def horizon(self) -> int:
        return self.mpc.Np

    @property
    def diagnostics(self) -> MpcDiagnostics:
        return self.mpc.diagnostics

    def inject_qp_failure(self, steps: Iterable[int]) -> None:
        self.mpc.inject.clear()
        self.mpc.inject.update(int(k) for k in steps)


class MpcController(MpcBackedController):
    """Linear MPC on all six joints (the paper's ``mpc``), or on a subset ``joints``.

    Args:
        dynamics: the dynamics-terms function (the controller's model).
        Ts: control period [s].
        params: MPC tuning (validated here for the joints).
        joints: controlled joints, 0-based (default all the arm's); the others get zero torque.
        problem: the problem to solve, or a function of the default one returning it
            (:class:`~irp6_mj.control.mpc.core.LinearMpc`).
    """

    name = "mpc"

    def __init__(
        self,
        dynamics: MujocoDynamics,
        Ts: float,
        params: MpcParams,
        joints: Iterable[int] | None = None,
        problem: ProblemSpec = None,
    ) -> None:
        super().__init__(dynamics, Ts)
        n = self._n = dynamics.limits.n
        self.joints = tuple(range(n)) if joints is None else tuple(int(j) for j in joints)
        self._idx = np.array(self.joints)
        self._full = self.joints == tuple(range(n))
        self.mpc: LinearMpc | None = None
        self._ref: TrajectoryPoint | None = None
        self.problem_of = problem
        self.set_params(params)

    def set_params(self, params: MpcParams) -> None:
        """Replace the tuning (validated as at construction) and rebuild the QP.

        May be called between steps: the previous input, the disturbance estimate, the
        reference, the statistics, the diagnostics and injected failures carry over (and,
        between engines that keep them, the last step's model and predicted trajectory);
        the previous plan (used by a fallback) and the set of active rows are dropped. A larger ``Np`` reads the reference further
        ahead; beyond the samples given to :meth:`reset` the last one is held.

        Raises:
            ParameterError: if a value is out of range (the controller is unchanged).
        """
        params = params.validated(self.joints, self.name)
        new = build_mpc(self.dynamics, self.Ts, params, self.joints, problem=self.problem_of)
        if self.mpc is not None:
            new.carry_state_from(self.mpc)
        if self._ref is not None:
            new.set_reference(self._ref.q, self._ref.qd)
        self.mpc = new
        self.params = params

    def reset(self, ref: TrajectoryPoint, q: np.ndarray, qd: np.ndarray, u_prev: np.ndarray | None = None) -> None:
        super().reset(ref, q, qd, u_prev)
        u_prev = self.dynamics.gravity(q) if u_prev is None else np.asarray(u_prev, float)
        self._ref = ref
        self.mpc.set_reference(ref.q, ref.qd)
        self.mpc.stats = self.stats
        self.mpc.reset_diagnostics()
        self.mpc.reset_state(u_prev[self._idx])

    def compute(self, k: int, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        u = self.mpc.step(k, q, qd)
        if self._full:
            return u
        tau = np.zeros(self._n)
        tau[self._idx] = u
        return tau
