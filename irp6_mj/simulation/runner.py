"""Run one controller on one scenario and summarise it: the engine behind ``irp6 run``."""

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
from irp6_mj.model.dynamics import MujocoDynamics
from irp6_mj.model.mjcf import load_model
from irp6_mj.simulation.closed_loop import ActuatorModel, ClosedLoop, Disturbance, RunLog, SensorModel
from irp6_mj.simulation.metrics import compute_metrics
from irp6_mj.simulation.scenarios import Scenario, get_scenario
from irp6_mj.validation import check_vector

_Q0_OFFSET: ContextVar[np.ndarray | None] = ContextVar("irp6_q0_offset", default=None)


@contextmanager
def initial_state_offset(offset: np.ndarray | None) -> Iterator[None]:
    """Within this block every :func:`run` in this thread starts its plant at the
    scenario's start pose plus ``offset`` [rad], (6,) (the reference is unchanged; None:
    no offset). Ensembles (:mod:`irp6_mj.studies.ensemble`) perturb every run of a study
    this way, however deep the study builds its runs; blocks nest, the innermost wins."""
    value = None if offset is None else np.array(offset, dtype=float)
    if value is not None:
        check_vector(value, "initial state offset", 6)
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


def run(
    controller: str,
    scenario: str | Scenario = "paper",
    params: ControllerSet | str = "paper",
    *,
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
        scenario: scenario name or object.
        params: parameter set or its name (``paper``, ``tuned``).
        plant: the simulated model (default ``models/scene.xml``).
        controller_model: the model the controller's dynamics terms read (default: the
            plant's nominal model); differs from ``plant`` in robustness studies.
        sensor: measurement model (noise, faults).
        disturbance: external torque on the plant.
        actuator: actuator model between the controller's command and the plant (lag, noise).
        params_name: label of the parameter set in the metrics.
        configure: called with the built controller before the run (e.g. fault injection).
        extra: further keys merged into the metrics.
    """
    sc = get_scenario(scenario) if isinstance(scenario, str) else scenario
    if isinstance(params, str):
        params_name = params_name or params
    params = resolve_parameter_set(params)
    plant = plant if plant is not None else load_model()
    dyn = MujocoDynamics(controller_model if controller_model is not None else plant, validate=False)
    ctrl = make_controller(controller, dyn, params)
    if configure is not None:
        configure(ctrl)
    offset = _Q0_OFFSET.get()
    q0 = None if offset is None else sc.q_start + offset
    loop = ClosedLoop(plant, ctrl, sc.trajectory(), sc.duration, sensor=sensor, disturbance=disturbance,
                      actuator=actuator, q0=q0)  # fmt: skip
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
        extra=more,
    )
    return RunResult(metrics=metrics, log=log, controller=ctrl)


def compare(
    scenario: str | Scenario = "paper",
    params: ControllerSet | str = "paper",
    controllers: tuple[str, ...] | None = None,
    params_name: str | None = None,
) -> dict[str, RunResult]:
    """Run every controller (default :data:`~irp6_mj.control.CONTROLLERS`) on one scenario."""
    from irp6_mj.control import CONTROLLERS

    plant = load_model()
    return {
        name: run(name, scenario, params, plant=plant, params_name=params_name) for name in (controllers or CONTROLLERS)
    }
