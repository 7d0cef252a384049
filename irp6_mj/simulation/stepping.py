"""Interactive stepping: run a controller a few control periods at a time, look, change.

:class:`Simulation` wraps one :class:`~irp6_mj.simulation.closed_loop.ClosedLoop` (MuJoCo steps the
plant, the controller runs every Ts with a zero-order hold) and adds what a notebook or
a viewer needs between steps: the current and desired state, the last torque, the log
so far, parameter changes validated exactly as at construction, and a controller swap
that continues the run. Off-screen frames of a simulation come from
:class:`irp6_mj.visual.recording.FrameRecorder`; the read-outs (state, desired state,
torques, snapshot) are :class:`~irp6_mj.simulation.readouts.SimulationReadouts`'.

Example::

    sim = Simulation.from_scenario("paper", controller="ctc-pd", duration=1.5)
    sim.step(50)                      # 0.5 s
    sim.set_params(kp=[650.0] * 6)    # halve Kp of the running controller
    sim.set_controller("mpc")         # the MPC takes over from here
    log = sim.run()                   # to the end

A run is deterministic: :meth:`Simulation.step` with ``n`` steps gives the same log as
``n`` calls of ``step()``, and :meth:`Simulation.reset` followed by the same calls
reproduces it.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import replace
from typing import TYPE_CHECKING, Any

import mujoco
import numpy as np

from irp6_mj.control import CONTROLLERS, Controller, QpController, make_controller
from irp6_mj.control.base import JointPdController
from irp6_mj.control.overrides import with_overrides
from irp6_mj.control.params import ControllerSet
from irp6_mj.errors import ParameterError
from irp6_mj.model.dynamics import MujocoDynamics
from irp6_mj.model.mjcf import load_model
from irp6_mj.simulation.closed_loop import ClosedLoop, Disturbance, SensorModel
from irp6_mj.simulation.metrics import compute_metrics
from irp6_mj.simulation.run_log import RunLog
from irp6_mj.simulation.scenarios import Scenario, get_scenario

if TYPE_CHECKING:
    from irp6_mj.model.robots import Robot
from irp6_mj.simulation.readouts import SimulationReadouts
from irp6_mj.simulation.snapshot import Event, Snapshot, describe_value, same_parameters


# ----------------------------------------------------------------------- simulation
class Simulation(SimulationReadouts):
    """A closed-loop run that can be stepped, inspected and re-tuned.

    Args:
        controller: one of :data:`irp6_mj.control.CONTROLLERS`.
        scenario: scenario name or object (:mod:`irp6_mj.simulation.scenarios`; the
            robot's, :func:`~irp6_mj.simulation.scenarios.scenarios_for`); None: ``paper``
            on the IRp-6, ``reach`` on another arm.
        params: parameter set or its name (``"paper"``, ``"tuned"``: the IRp-6's); validated;
            None: the robot's default set (:func:`~irp6_mj.simulation.runner.robot_parameters`).
        duration: simulated time [s]; default the scenario's.
        robot: the arm (default None: the IRp-6): its plant, limits and scenarios.
        plant: the simulated model (default the robot's, ``models/scene.xml`` for the IRp-6).
        controller_model: the model the controllers' dynamics terms read (default the
            plant).
        sensor: measurement model (noise, faults).
        disturbance: external joint torque on the plant [N m].

    Raises:
        ParameterError: on an unknown controller, scenario or parameter set, a bad
            parameter value, or a non-positive duration.
    """

    def __init__(
        self,
        controller: str = "ctc-pd",
        scenario: str | Scenario | None = None,
        params: ControllerSet | str | None = None,
        *,
        duration: float | None = None,
        robot: Robot | None = None,
        plant: mujoco.MjModel | None = None,
        controller_model: mujoco.MjModel | None = None,
        sensor: SensorModel | None = None,
        disturbance: Disturbance | None = None,
    ) -> None:
        from irp6_mj.simulation.runner import robot_parameters

        if scenario is None:
            scenario = "paper" if robot is None or robot.is_irp6 else "reach"
        self.scenario = get_scenario(scenario, robot) if isinstance(scenario, str) else scenario
        self.robot = robot
        if duration is not None:
            try:
                duration = float(duration)
            except (TypeError, ValueError):
                raise ParameterError(f"duration must be a number of seconds, got {duration!r}") from None
            self.scenario = replace(self.scenario, duration=duration)
        self._params = robot_parameters(robot, params)[0]
        self.plant = plant if plant is not None else robot.plant if robot is not None else load_model()
        model = controller_model if controller_model is not None else self.plant
        self._dyn = MujocoDynamics(model, limits=robot.limits if robot is not None else None, validate=False)
        self._name = self._check_name(controller)
        ctrl = make_controller(self._name, self._dyn, self._params)
        self._loop = ClosedLoop(
            self.plant, ctrl, self.scenario.trajectory(), self.scenario.duration, sensor=sensor, disturbance=disturbance,
            limits=self._dyn.limits,
        )  # fmt: skip
        self._initial = (self._name, self._params)
        self._events: list[Event] = []
        self._history: list[str] = [self._name]
        self._wall = 0.0
        self._fallbacks_before = 0

    @classmethod
    def from_scenario(
        cls,
        scenario: str | Scenario | None = None,
        controller: str = "ctc-pd",
        params: ControllerSet | str | None = None,
        **kwargs: Any,
    ) -> Simulation:
        """Build a simulation of ``controller`` on ``scenario``; kwargs as in the constructor."""
        return cls(controller, scenario, params, **kwargs)

    @staticmethod
    def _check_name(name: str) -> str:
        if name not in CONTROLLERS:
            raise ParameterError(f"unknown controller {name!r}; expected one of {list(CONTROLLERS)}")
        return name

    # ------------------------------------------------------------------ stepping
    def step(self, n: int = 1) -> Snapshot:
        """Advance ``n`` control periods (fewer at the end of the run or on divergence).

        Args:
            n: control periods [-], >= 0.

        Returns:
            The snapshot after the last step taken.
        """
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
            raise ParameterError(f"n must be an integer number of control steps >= 0, got {n!r}")
        t0 = time.perf_counter()
        self._loop.step(int(n))
        self._wall += time.perf_counter() - t0
        return self.snapshot()

    def step_until(self, t: float) -> Snapshot:
        """Step until the simulation time reaches ``t`` [s] (rounded to a whole step)."""
        target = min(int(round(float(t) / self._loop.Ts)), self._loop.n_steps)
        return self.step(max(0, target - self._loop.k))

    def run(self) -> RunLog:
        """Step to the end of the run (or divergence) and return the whole log."""
        self.step(self._loop.n_steps - self._loop.k)
        return self._loop.log

    def reset(self, *, initial: bool = False) -> None:
        """Go back to t = 0 at the scenario's start pose, at rest; the log is cleared.

        The controller is rebuilt from the parameters, so the run repeats exactly as a new
        :class:`Simulation` would (QP warm starts and estimates do not carry over).

        Args:
            initial: also restore the controller and parameters the simulation was built
                with (default: keep the current ones, so a re-tuned run can be compared).
        """
        if initial:
            self._name, self._params = self._initial
        # A fresh controller, so that no solver warm start or estimate survives the reset.
        self._loop.controller = make_controller(self._name, self._dyn, self._params)
        self._loop.reset()  # attaches it at k = 0
        self._events = []
        self._history = [self._name]
        self._wall = 0.0
        self._fallbacks_before = 0

    # ------------------------------------------------------------------ changes
    def _u_prev(self) -> np.ndarray | None:
        """The torque applied in the last step [N m], the new controller's u(k-1)."""
        return self.tau

    def _attach(self, ctrl: Controller) -> None:
        self._fallbacks_before += self._loop.controller.stats.qp_fallbacks
        self._loop.attach(ctrl, u_prev=self._u_prev())

    def _sampled_horizon(self) -> int:
        return len(self._loop.ref.q) - 1 - self._loop.n_steps

    def _apply(self, new: ControllerSet) -> None:
        """Hand the changed parameters of the running controller to it (or rebuild it)."""
        name, old, ctrl = self._name, self._params, self._loop.controller
        a, b = old.section(name), new.section(name)
        if same_parameters(a, b):
            return
        if isinstance(ctrl, JointPdController):
            ctrl.set_gains(b)
            return
        if isinstance(ctrl, QpController):
            Np = b.Np if name == "mpc" else b.mpc.Np
            if Np <= self._sampled_horizon():
                ctrl.set_params(b)  # the MPC keeps its previous input and disturbance estimate
                return
        # Otherwise (a horizon beyond the sampled reference) a new controller takes over at
        # this step from the last applied torque.
        self._attach(make_controller(name, self._dyn, new))

    def set_params(self, overrides: Mapping[str, Any] | None = None, /, **kwargs: Any) -> ControllerSet:
        """Change controller parameters from the next step on.

        Keys are those of :func:`irp6_mj.control.overrides.with_overrides` (``"mpc.psi"``,
        ``"hybrid.gains.kp"``, ``"ctc-pd.kv"`` ...) in ``overrides``; keyword arguments
        name fields of the running controller's section (``kp=...`` for CTC-PD,
        ``psi=...``, ``Np=...`` for MPC, ``pd_joints=...`` or ``gains__kp=...`` (``__``
        for ``.``) for the hybrid). The whole set is validated as at construction before
        anything changes: on a bad value :class:`ParameterError` is raised and the
        simulation is left as it was. The running controller takes the change in place
        (its ``set_gains`` / ``set_params``: gains, weights, horizons, the hybrid's split);
        only an MPC horizon longer than the reference sampled at its start builds a new
        controller, which continues from the last applied torque. Sections of controllers
        not running are stored for a later :meth:`set_controller`.

        Args:
            overrides: dotted keys -> values.
            **kwargs: keys relative to the running controller's section.

        Returns:
            The new parameter set.

        Raises:
            ParameterError: on an unknown key, a bad value, or a change of Ts.
        """
        changes: dict[str, Any] = dict(overrides or {})
        for key, value in kwargs.items():
            changes[f"{self._name}.{key.replace('__', '.')}"] = value
        if not changes:
            return self._params
        new = with_overrides(self._params, changes)
        if new.Ts != self._params.Ts:
            raise ParameterError(
                f"Ts cannot change during a run (it is {self._params.Ts} s); build a new Simulation instead"
            )
        self._apply(new)
        self._params = new
        detail = ", ".join(f"{k}={describe_value(v)}" for k, v in changes.items())
        self._events.append(Event(k=self._loop.k, t=self._loop.time, kind="params", detail=detail))
        return new

    def set_controller(self, name: str) -> None:
        """Hand the run to controller ``name`` from the current step on.

        The new controller is built from the current parameter set and starts from the
        last applied torque (its u(k-1)); the plant state and the log continue.

        Raises:
            ParameterError: on an unknown name.
        """
        name = self._check_name(name)
        ctrl = make_controller(name, self._dyn, self._params)
        self._attach(ctrl)
        self._events.append(
            Event(k=self._loop.k, t=self._loop.time, kind="controller", detail=f"{self._name} -> {name}")
        )
        self._name = name
        self._history.append(name)

    # ------------------------------------------------------------------ summary
    def metrics(self) -> dict[str, Any]:
        """Metrics of the log so far (:func:`irp6_mj.simulation.metrics.compute_metrics`).

        The controller is named by its history (``"ctc-pd>mpc"`` after a swap).
        """
        extra: dict[str, Any] = {"events": [e.__dict__ for e in self._events]}
        if self._loop.status != "ok":
            extra["diverged_reason"] = self._loop.diverged_reason
        return compute_metrics(
            self._loop.log,
            self.scenario,
            ">".join(self._history),
            status=self._loop.status,
            wall_time_s=self._wall,
            qp_fallbacks=self._fallbacks_before + self._loop.controller.stats.qp_fallbacks,
            qp_solver=self._loop.controller.solver_name if isinstance(self._loop.controller, QpController) else None,
            params="custom" if self._events else "initial",
            robot=self.robot.name if self.robot is not None else "irp6",
            extra=extra,
        )

    def __repr__(self) -> str:
        return (
            f"Simulation({self._name!r} on {self.scenario.name!r}, t = {self._loop.time:.3f} / {self._loop.duration:.3f} s, "
            f"status {self._loop.status!r})"
        )
