"""Run one controller on one scenario and summarise it: the engine behind ``irp6 run``,
on the IRp-6 (the default) or any arm (``robot=``, a :class:`~irp6_mj.model.robots.Robot`)."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from contextvars import ContextVar
from dataclasses import asdict, dataclass
from typing import Any

import mujoco
import numpy as np

from irp6_mj.control import Controller, QpController, make_controller
from irp6_mj.control.params import ControllerSet
from irp6_mj.control.sets import resolve_parameter_set
from irp6_mj.errors import ParameterError
from irp6_mj.model.dynamics import MujocoDynamics
from irp6_mj.model.mjcf import load_model
from irp6_mj.model.robots import Robot
from irp6_mj.simulation.closed_loop import ActuatorModel, ClosedLoop, Disturbance, SensorModel
from irp6_mj.simulation.metrics import compute_metrics
from irp6_mj.simulation.run_log import RunLog
from irp6_mj.simulation.scenarios import Scenario, get_scenario
from irp6_mj.validation import check_vector

_Q0_OFFSET: ContextVar[np.ndarray | None] = ContextVar("irp6_q0_offset", default=None)


@contextmanager
def initial_state_offset(offset: np.ndarray | None) -> Iterator[None]:
    """Within this block every :func:`run` in this thread starts its plant at the
    scenario's start pose plus ``offset`` [rad], (n,) (the reference is unchanged; None:
    no offset). Ensembles (:mod:`irp6_mj.studies.ensemble`) perturb every run of a study
    this way, however deep the study builds its runs; blocks nest, the innermost wins."""
    value = None if offset is None else np.array(offset, dtype=float)
    if value is not None:
        check_vector(value, "initial state offset", value.size)
    token = _Q0_OFFSET.set(value)
    try:
        yield
    finally:
        _Q0_OFFSET.reset(token)


def software_versions() -> dict[str, str]:
    """Versions of this package, Python, MuJoCo, numpy and the QP solvers."""
    import platform
    from importlib.metadata import PackageNotFoundError, version

    out = {"python": platform.python_version(), "mujoco": mujoco.__version__, "numpy": np.__version__}
    for dist, key in (("irp6-mj", "irp6_mj"), ("daqp", "daqp"), ("osqp", "osqp")):
        try:
            out[key] = version(dist)
        except PackageNotFoundError:
            out[key] = "not installed"
    return out


def controller_parameters(params: ControllerSet, controller: str) -> dict[str, Any]:
    """The validated parameters ``controller`` ran with, JSON-ready (arrays as lists), and Ts."""

    def plain(x: Any) -> Any:
        if isinstance(x, np.ndarray):
            return x.tolist()
        if isinstance(x, dict):
            return {k: plain(v) for k, v in x.items()}
        if isinstance(x, (list, tuple)):
            return [plain(v) for v in x]
        return x

    return {"Ts": params.Ts, **plain(asdict(params.section(controller)))}


@dataclass
class RunResult:
    """A finished run: its metrics dict, its log and the controller (with its stats)."""

    metrics: dict[str, Any]
    log: RunLog
    controller: Controller | None = None


def robot_parameters(robot: Robot | None, params: ControllerSet | str | None) -> tuple[ControllerSet, str | None]:
    """The validated parameter set a run of ``robot`` (None: the IRp-6) uses, and its
    label: ``None`` is the robot's default set (the paper's for the IRp-6,
    :func:`~irp6_mj.control.defaults.default_parameters` for any other arm, ``"defaults"``);
    a name (``paper``, ``tuned``) is the IRp-6's; a record must name the robot's joints.

    Raises:
        ParameterError: a named IRp-6 set for another arm, or a set for other joints.
    """
    irp6 = robot is None or robot.is_irp6
    if params is None:
        if irp6:
            return resolve_parameter_set("paper"), "paper"
        from irp6_mj.control.defaults import default_parameters

        return default_parameters(robot), "defaults"
    if isinstance(params, str):
        if not irp6:
            raise ParameterError(f"parameter set {params!r} is the IRp-6's; {robot.name!r} runs with the defaults "
                                 "derived from its model (leave --params out; docs/your-own-arm.md)")  # fmt: skip
        return resolve_parameter_set(params), params
    params = params.validated()
    names = (robot.limits.names if not irp6 else None) or resolve_parameter_set("paper").joints
    if params.joints != tuple(names):
        raise ParameterError(f"the parameter set is for joints {list(params.joints)}; the robot "
                             f"{robot.name if robot else 'irp6'!r} has {list(names)} (its params.toml, or "
                             "the defaults of its model, fit it)")  # fmt: skip
    return params, None


def run(
    controller: str,
    scenario: str | Scenario | None = None,
    params: ControllerSet | str | None = None,
    *,
    robot: Robot | None = None,
    plant: mujoco.MjModel | None = None,
    controller_model: mujoco.MjModel | None = None,
    sensor: SensorModel | None = None,
    disturbance: Disturbance | None = None,
    actuator: ActuatorModel | None = None,
    params_name: str | None = None,
    configure: Callable[[Controller], None] | None = None,
    extra: dict[str, Any] | None = None,
) -> RunResult:
    """Simulate ``controller`` on ``scenario``.

    Args:
        controller: one of :data:`irp6_mj.control.CONTROLLERS`.
        scenario: scenario name (of ``robot``'s, :func:`~irp6_mj.simulation.scenarios.scenarios_for`)
            or object; None: the robot's first (``paper`` for the IRp-6, ``reach`` for another arm).
        params: parameter set or its name (``paper``, ``tuned``: the IRp-6's); None: the
            robot's default set (:func:`robot_parameters`).
        robot: the arm (default None: the IRp-6); its plant, limits (torque, rate and
            ranges: the actuators' and the controllers') and scenarios.
        plant: the simulated model (default the robot's, ``models/scene.xml`` for the IRp-6).
        controller_model: the model the controller's dynamics terms read (default: the
            plant's nominal model); differs from ``plant`` in robustness studies.
        sensor: measurement model (noise, faults).
        disturbance: external torque on the plant.
        actuator: actuator model between the controller's command and the plant (lag, noise).
        params_name: label of the parameter set in the metrics.
        configure: called with the built controller before the run (e.g. fault injection).
        extra: further keys merged into the metrics.
    """
    if scenario is None:
        scenario = "paper" if robot is None or robot.is_irp6 else "reach"
    sc = get_scenario(scenario, robot) if isinstance(scenario, str) else scenario
    params, label = robot_parameters(robot, params)
    params_name = params_name or label
    if plant is None:
        plant = robot.plant if robot is not None else load_model()
    limits = robot.limits if robot is not None else None
    dyn = MujocoDynamics(controller_model if controller_model is not None else plant, limits=limits, validate=False)
    ctrl = make_controller(controller, dyn, params)
    if configure is not None:
        configure(ctrl)
    offset = _Q0_OFFSET.get()
    if offset is not None and offset.shape != sc.q_start.shape:
        raise ParameterError(f"the initial state offset has {offset.size} entries; expected {sc.q_start.size}, "
                             f"one per joint of the scenario {sc.name!r}")  # fmt: skip
    q0 = None if offset is None else sc.q_start + offset
    loop = ClosedLoop(plant, ctrl, sc.trajectory(), sc.duration, sensor=sensor, disturbance=disturbance,
                      actuator=actuator, q0=q0, limits=dyn.limits)  # fmt: skip
    t0 = time.perf_counter()
    log = loop.run()
    wall = time.perf_counter() - t0
    more: dict[str, Any] = {"diverged_reason": loop.diverged_reason} if loop.status != "ok" else {}
    if ctrl.stats.fallback_reasons:
        more["qp_fallback_reasons"] = sorted(set(ctrl.stats.fallback_reasons))
    more["controller_params"] = controller_parameters(params, controller)
    more["scenario_definition"] = sc.to_dict()
    more["versions"] = software_versions()
    if offset is not None:
        more["initial_state_offset_rad"] = offset.tolist()
    more.update(extra or {})
    metrics = compute_metrics(
        log,
        sc,
        controller,
        status=loop.status,
        wall_time_s=wall,
        qp_fallbacks=ctrl.stats.qp_fallbacks,
        qp_solver=ctrl.solver_name if isinstance(ctrl, QpController) else None,
        params=params_name or "custom",
        robot=robot.name if robot is not None else "irp6",
        extra=more,
    )
    return RunResult(metrics=metrics, log=log, controller=ctrl)


def compare(
    scenario: str | Scenario | None = None,
    params: ControllerSet | str | None = None,
    controllers: tuple[str, ...] | None = None,
    params_name: str | None = None,
    robot: Robot | None = None,
) -> dict[str, RunResult]:
    """Run every controller (default :data:`~irp6_mj.control.CONTROLLERS`) on one scenario
    of ``robot`` (None: the IRp-6), each as :func:`run`."""
    from irp6_mj.control import CONTROLLERS

    plant = robot.plant if robot is not None else load_model()
    return {
        name: run(name, scenario, params, robot=robot, plant=plant, params_name=params_name)
        for name in (controllers or CONTROLLERS)
    }
