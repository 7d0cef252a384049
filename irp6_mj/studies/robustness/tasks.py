"""A study as independent simulations: :class:`Task`, :func:`plan` (the grid as tasks)
and :func:`execute_task` (one task, in whichever process)."""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np

from irp6_mj.control import QpController
from irp6_mj.control.params import ControllerSet
from irp6_mj.model.params import PAPER, limit_violation
from irp6_mj.model.plant import PlantPerturbation
from irp6_mj.simulation.faults import Fault, QpFailure, run_with_faults
from irp6_mj.studies.robustness.spec import AXES, AXIS_KEYS, StudySpec


@dataclass(frozen=True)
class Task:
    """One independent simulation of a study (picklable: runs in another process)."""

    index: int
    controller: str
    scenario: str
    params: ControllerSet
    params_name: str
    perturbation: PlantPerturbation
    faults: tuple[Fault, ...] = ()
    fault_case: str | None = None


def _qp_failure_skip_reason(controller: str, params: ControllerSet) -> str | None:
    """Why a qp_failure fault does not apply to ``controller`` (None: it does)."""
    from irp6_mj.control import make_controller
    from irp6_mj.model.dynamics import MujocoDynamics

    ctrl = make_controller(controller, MujocoDynamics(nominal_model()), params)
    return None if isinstance(ctrl, QpController) else "solves no QP"


def plan(spec: StudySpec) -> tuple[list[Task], list[dict[str, Any]], list[dict[str, str]]]:
    """The study's tasks and, for every grid point, which task it reads.

    Returns:
        ``(tasks, points, skipped)``: unique simulations; one entry per (controller, axis,
        level, seed) or (controller, fault case) with ``task`` the index into ``tasks``;
        the fault cases left out for a controller, with the reason.
    """
    spec = spec.validated()
    tasks: list[Task] = []
    points: list[dict[str, Any]] = []
    skipped: list[dict[str, str]] = []
    index: dict[tuple, int] = {}

    def task_for(ctrl: str, p: PlantPerturbation, faults: tuple[Fault, ...] = (), case: str | None = None) -> int:
        key = (ctrl, p, case)  # equal plants (payload 0 kg, friction 1x, ...) share one run
        if key not in index:
            index[key] = len(tasks)
            tasks.append(Task(len(tasks), ctrl, spec.scenario, spec.params, spec.params_name, p, faults, case))
        return index[key]

    for ctrl in spec.controllers:
        nominal = PlantPerturbation()
        points.append({"controller": ctrl, "axis": "nominal", "level": None, "seed": None,
                       "task": task_for(ctrl, nominal)})  # fmt: skip
        for axis in AXES:
            for level in getattr(spec, AXIS_KEYS[axis]):
                seeds = range(spec.seed, spec.seed + spec.seeds) if axis == "mass" and level > 0 else [None]
                for seed in seeds:
                    if axis == "payload":
                        p = PlantPerturbation(payload_kg=level)
                    elif axis == "friction":
                        p = PlantPerturbation(friction_scale=level)
                    else:
                        p = PlantPerturbation(mass_spread=level, mass_seed=seed or 0)
                    points.append({"controller": ctrl, "axis": axis, "level": level, "seed": seed,
                                   "task": task_for(ctrl, p)})  # fmt: skip
        reason: str | None = ""
        for case, faults in spec.faults.items():
            if any(isinstance(f, QpFailure) for f in faults):
                reason = _qp_failure_skip_reason(ctrl, spec.params) if reason == "" else reason
                if reason:
                    skipped.append({"controller": ctrl, "fault_case": case, "reason": f"{ctrl} {reason}"})
                    continue
            points.append({"controller": ctrl, "axis": "fault", "level": case, "seed": None,
                           "task": task_for(ctrl, nominal, faults, case)})  # fmt: skip
    return tasks, points, skipped


@lru_cache(maxsize=1)
def nominal_model():
    from irp6_mj.model.mjcf import load_model

    return load_model()


def limit_excess(q: np.ndarray, q_d: np.ndarray) -> float:
    """Largest violation of Table 1 by q beyond the reference's own violation [rad].

    (The paper's start pose has q4 = -pi, outside Table 1, so the plain violation of that
    scenario is pi/2 whatever the controller does.)
    """
    if q.size == 0:
        return 0.0

    return float(np.max(np.maximum(limit_violation(q) - limit_violation(q_d), 0.0)))


def execute_task(task: Task) -> dict[str, Any]:
    """Run one task (in whichever process) and return its JSON-ready record."""
    from irp6_mj.model.plant import perturbed_plant

    nominal = nominal_model()
    plant = nominal if task.perturbation.is_nominal else perturbed_plant(task.perturbation)
    result = run_with_faults(task.controller, task.scenario, task.params, task.faults, plant=plant,
                             controller_model=nominal, params_name=task.params_name)  # fmt: skip
    m = result.metrics
    m["limit_excess_rad"] = limit_excess(result.log.q, result.log.q_d)
    tau = result.log.tau / PAPER.torque_limit
    m["rms_torque_ratio"] = float(np.sqrt(np.mean(tau**2))) if tau.size else 0.0
    return {
        "task": task.index,
        "controller": task.controller,
        "perturbation": task.perturbation.to_dict(),
        "fault_case": task.fault_case,
        "metrics": m,
    }
