"""The read-outs of a stepped simulation (:class:`~irp6_mj.simulation.stepping.Simulation`):
the closed loop, the controller in charge and its parameters, the plant's state q [rad],
qd [rad/s], the desired state at the current step, the tracking error [rad], the last
torque commanded and applied [N m], the changes made, and a
:class:`~irp6_mj.simulation.snapshot.Snapshot` of them."""

from __future__ import annotations

import numpy as np

from irp6_mj.control.params import ControllerSet
from irp6_mj.control.reference import TrajectoryPoint
from irp6_mj.simulation.closed_loop import ClosedLoop
from irp6_mj.simulation.snapshot import Event, JointState, Snapshot


class SimulationReadouts:
    """What a :class:`~irp6_mj.simulation.stepping.Simulation` shows between steps, read from
    the closed loop it steps (``_loop``), the name of the controller in charge (``_name``),
    the parameter set (``_params``) and the changes made (``_events``), which it sets."""

    _loop: ClosedLoop
    _name: str
    _params: ControllerSet
    _events: list[Event]

    @property
    def loop(self) -> ClosedLoop:
        """The closed loop this simulation steps: its ``model``, ``data``, ``controller``,
        ``Ts``, ``k``, ``time``, ``n_steps``, ``duration``, ``done``, ``status``,
        ``diverged_reason`` and ``log`` are the run's (read them; change the run only
        through the :class:`~irp6_mj.simulation.stepping.Simulation`)."""
        return self._loop

    @property
    def controller_name(self) -> str:
        """Name of the controller in charge."""
        return self._name

    @property
    def params(self) -> ControllerSet:
        """The current (validated) parameter set."""
        return self._params

    @property
    def state(self) -> JointState:
        """Current plant state (copies)."""
        return JointState(q=self._loop.data.qpos.copy(), qd=self._loop.data.qvel.copy())

    @property
    def desired(self) -> TrajectoryPoint:
        """Desired q_d [rad], qd_d [rad/s], qdd_d [rad/s^2] at the current step, each (n,)."""
        ref, k = self._loop.ref, self._loop.k
        return TrajectoryPoint(q=ref.q[k].copy(), qd=ref.qd[k].copy(), qdd=ref.qdd[k].copy())

    @property
    def error(self) -> np.ndarray:
        """Tracking error q_d - q [rad] at the current step, (n,)."""
        return self.desired.q - self._loop.data.qpos

    @property
    def tau_cmd(self) -> np.ndarray | None:
        """Torque commanded in the last step [N m], (n,); None before the first step."""
        return self._loop.data.ctrl.copy() if self._loop.k else None

    @property
    def tau(self) -> np.ndarray | None:
        """Torque applied (saturated to eq. 5) in the last step [N m], (n,); None before the first."""
        return self._loop.data.actuator_force.copy() if self._loop.k else None

    @property
    def events(self) -> list[Event]:
        """Parameter changes and controller swaps since the last reset, in order."""
        return list(self._events)

    def snapshot(self) -> Snapshot:
        """The current step's state, desired state, last torque and status."""
        s, d = self.state, self.desired
        return Snapshot(
            k=self._loop.k,
            t=self._loop.time,
            q=s.q,
            qd=s.qd,
            q_d=d.q,
            qd_d=d.qd,
            error=d.q - s.q,
            tau_cmd=self.tau_cmd,
            tau=self.tau,
            controller=self._name,
            status=self._loop.status,
        )
