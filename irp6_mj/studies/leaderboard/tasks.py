"""The leaderboard's entries and runs: :class:`Entry`, :class:`Task`, and
:func:`execute_task` (one run, in whichever process) with its :func:`summarise_run`."""

from __future__ import annotations

import hashlib
import json
import time
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any

import numpy as np

from irp6_mj.control.overrides import with_overrides
from irp6_mj.control.params import ControllerSet
from irp6_mj.control.sets import parameter_set
from irp6_mj.model.params import PAPER
from irp6_mj.simulation.runner import controller_parameters, run
from irp6_mj.simulation.scenarios import get_scenario
from irp6_mj.studies.leaderboard.criteria import Setup
from irp6_mj.studies.robustness.tasks import limit_excess

RECORD_VERSION = 2
"""Version of a run's summary (part of its identity, so records of another version are
not resumed from)."""


@dataclass(frozen=True)
class Entry:
    """One leaderboard row: a controller under a parameter set, with optional overrides.

    Attributes:
        name: row label, e.g. ``mpc-predicted/paper``.
        controller: controller name.
        params_name: parameter set (``paper`` or ``tuned``).
        overrides: ``--set``-style overrides applied to the set, e.g. ``{"mpc.linearisation": "current"}``.
    """

    name: str
    controller: str
    params_name: str
    overrides: tuple[tuple[str, Any], ...] = ()

    def params(self) -> ControllerSet:
        """The validated parameter set of this entry."""
        base = parameter_set(self.params_name)
        return with_overrides(base, dict(self.overrides)) if self.overrides else base


def default_entries() -> tuple[Entry, ...]:
    """Every controller under ``paper`` and ``tuned``, and the MPC's linearisations ``current`` and ``predicted``."""
    out = []
    for params in ("paper", "tuned"):
        for ctrl in ("ctc-pd", "computed-torque", "mpc", "hybrid"):
            out.append(Entry(f"{ctrl}/{params}", ctrl, params))
        for lin in ("current", "predicted"):
            out.append(Entry(f"mpc-{lin}/{params}", "mpc", params, (("mpc.linearisation", lin),)))
    return tuple(out)


@dataclass(frozen=True)
class Task:
    """One simulation (picklable: runs in another process).

    Attributes:
        index: position in the plan.
        key: identity of the run (file name of its record in ``DIR/runs/``).
        controller: controller name.
        params: the validated parameter set.
        scenario: scenario name.
        duration_s: simulated time [s].
        setup: the run's perturbations.
        identity: what the run depends on (controller, its parameters, scenario, setup), JSON-ready.
    """

    index: int
    key: str
    controller: str
    params: ControllerSet
    scenario: str
    duration_s: float
    setup: Setup
    identity: dict[str, Any] = field(compare=False)


def make_task(index: int, controller: str, params: ControllerSet, scenario: str, duration_s: float,
              setup: Setup) -> Task:  # fmt: skip
    """A task whose key is a digest of everything the run depends on (equal runs share a key)."""
    identity = {"record": RECORD_VERSION, "controller": controller, "params": controller_parameters(params, controller),
                "scenario": scenario, "duration_s": duration_s, "setup": setup.to_dict()}  # fmt: skip
    digest = hashlib.sha256(json.dumps(identity, sort_keys=True).encode()).hexdigest()[:12]
    return Task(index, f"{controller}-{setup.label()}-{digest}", controller, params, scenario, duration_s, setup,
                identity)  # fmt: skip


@lru_cache(maxsize=1)
def _nominal_model():
    from irp6_mj.model.mjcf import load_model

    return load_model()


def summarise_run(metrics: dict[str, Any], q_final: np.ndarray, q_goal: np.ndarray, q: np.ndarray,
                  q_d: np.ndarray) -> dict[str, Any]:  # fmt: skip
    """The figures the success rule reads, from a run's metrics and final state.

    Returns:
        ``status``, ``qp_fallbacks``, ``final_error_rad`` (largest |q_final - goal clipped to
        Table 1| [rad]), ``final_error_unclipped_rad`` (to the goal itself [rad]),
        ``violation_after_entry_rad`` (largest over joints [rad], a joint that never lay in
        its range counting 0), ``limit_excess_rad`` (the largest Table 1 violation beyond the
        reference's own, over joints and time [rad]), ``rms_error_rad`` (over joints and time [rad]), and
        ``diverged_reason`` where the run diverged. An error that is not finite is ``None``.
    """
    goal_in = np.clip(q_goal, PAPER.q_min, PAPER.q_max)
    q_final = np.asarray(q_final, float)
    out: dict[str, Any] = {
        "status": metrics["status"],
        "qp_fallbacks": int(metrics["qp_fallbacks"]),
        "final_error_rad": float(np.max(np.abs(q_final - goal_in))),
        "final_error_unclipped_rad": float(np.max(np.abs(q_final - q_goal))),
        "violation_after_entry_rad": float(max(v or 0.0 for v in metrics["limit_violation_after_entry_rad"])),
        "limit_excess_rad": limit_excess(np.asarray(q, float), np.asarray(q_d, float)),
        "rms_error_rad": float(np.sqrt(np.mean(np.square(metrics["rms_error_rad"])))),
    }
    for key in ("final_error_rad", "final_error_unclipped_rad", "limit_excess_rad", "rms_error_rad"):
        if not np.isfinite(out[key]):
            out[key] = None  # a non-finite end (JSON has no inf): fails the rule
    if metrics.get("diverged_reason"):
        out["diverged_reason"] = metrics["diverged_reason"]
    return out


def execute_task(task: Task) -> dict[str, Any]:
    """Run one task and return its record: ``key``, ``identity``, ``summary`` and ``wall_time_s``.

    A run whose controller raises (a solver failure mid-run) is recorded with ``status``
    ``error`` and the exception's one-line message under ``error``; it fails the rule.
    """
    from dataclasses import replace

    from irp6_mj.model.plant import perturbed_plant

    sc = replace(get_scenario(task.scenario), duration=task.duration_s)
    # Pulses land in the first half of the run, so the second half shows the recovery.
    plant_p, sensor, actuator, disturbance = task.setup.hooks(task.params.Ts, 0.5 * task.duration_s)
    nominal = _nominal_model()
    plant = nominal if plant_p.is_nominal else perturbed_plant(plant_p)
    t0 = time.perf_counter()
    try:
        result = run(task.controller, sc, task.params, plant=plant, controller_model=nominal, sensor=sensor,
                     disturbance=disturbance, actuator=actuator)  # fmt: skip
    except Exception as exc:  # the controller failed mid-run (e.g. its QP solver raised): the run fails
        summary = {"status": "error", "qp_fallbacks": 0, "final_error_rad": None, "final_error_unclipped_rad": None,
                   "violation_after_entry_rad": None, "limit_excess_rad": None, "rms_error_rad": None,
                   "error": f"{type(exc).__name__}: {' '.join(str(exc).split())}"[:300]}  # fmt: skip
    else:
        summary = summarise_run(result.metrics, result.log.q_final, sc.q_goal, result.log.q, result.log.q_d)
    return {"key": task.key, "identity": task.identity, "summary": summary, "wall_time_s": time.perf_counter() - t0}
