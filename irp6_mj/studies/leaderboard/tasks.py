"""The leaderboard's entries, tasks and runs: :class:`Entry` (a row), :class:`Task` (a move
on an arm), :class:`Run` (one simulation), and :func:`execute_task` (one run, in whichever
process) with its :func:`summarise_run`."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any

import numpy as np

from irp6_mj.control.overrides import with_overrides
from irp6_mj.control.params import ControllerSet
from irp6_mj.control.sets import parameter_set
from irp6_mj.errors import ParameterError
from irp6_mj.model.params import PAPER, limit_violation
from irp6_mj.simulation.runner import controller_parameters, run
from irp6_mj.simulation.scenarios import Scenario
from irp6_mj.studies.leaderboard.arms import ArmRef, arm_robot, perturbed_arm
from irp6_mj.studies.leaderboard.criteria import Setup
from irp6_mj.studies.leaderboard.records import content_key, make_record
from irp6_mj.studies.leaderboard.success import SETTLE_WINDOW_S

ARMS = ("irp6",)
"""The arm a task names without an :class:`~irp6_mj.studies.leaderboard.arms.ArmRef` (any
other arm's tasks carry theirs, :func:`~irp6_mj.studies.leaderboard.arm_tasks.arm_tasks`)."""


@dataclass(frozen=True)
class Entry:
    """One leaderboard row: a controller under a parameter set, with optional overrides.

    Attributes:
        name: row label, e.g. ``mpc-predicted/paper``.
        controller: controller name.
        params_name: parameter set (``paper`` or ``tuned``).
        overrides: ``--set``-style overrides applied to the set, e.g. ``{"mpc.linearisation": "current"}``.
        arm: the arm of an entry whose set is ``default``, the defaults derived from that arm's
            model (:func:`irp6_mj.control.defaults.default_parameters`); None for the IRp-6's sets.
    """

    name: str
    controller: str
    params_name: str
    overrides: tuple[tuple[str, Any], ...] = ()
    arm: ArmRef | None = None

    def params(self) -> ControllerSet:
        """The validated parameter set of this entry."""
        if self.arm is not None and not self.arm.is_irp6:
            from irp6_mj.control.defaults import default_parameters

            base = default_parameters(arm_robot(self.arm))
        else:
            base = parameter_set(self.params_name)
        return with_overrides(base, dict(self.overrides)) if self.overrides else base


def default_entries(arm: ArmRef | None = None) -> tuple[Entry, ...]:
    """Every controller and the MPC's linearisations ``current`` and ``predicted``: under
    ``paper`` and ``tuned`` on the IRp-6 (``arm`` None), under the arm's ``default`` set
    on any other arm."""
    sets = ("paper", "tuned") if arm is None or arm.is_irp6 else ("default",)
    ref = None if arm is None or arm.is_irp6 else arm
    out = []
    for params in sets:
        for ctrl in ("ctc-pd", "computed-torque", "mpc", "hybrid"):
            out.append(Entry(f"{ctrl}/{params}", ctrl, params, (), ref))
        for lin in ("current", "predicted"):
            out.append(Entry(f"mpc-{lin}/{params}", "mpc", params, (("mpc.linearisation", lin),), ref))
    return tuple(out)


@dataclass(frozen=True)
class Task:
    """A leaderboard task: a point-to-point move of an arm, start and goal inside its limits.

    The reference is the scenario's quintic from ``q_start`` to ``q_goal`` in ``t_f``, then
    the goal held until ``duration_s``, long enough for every controller to settle.

    Attributes:
        name: task name, e.g. ``reach``.
        arm: the arm it runs on (one of :data:`ARMS`).
        q_start: start pose [rad], at rest.
        q_goal: goal pose [rad].
        t_f: move duration [s].
        duration_s: simulated time [s].
        limit_keeping: whether it is the limit-keeping task (goals next to the limits,
            scored on its own), not a robustness task.
        description: one line for the tables.
        ref: the arm of a task that is not the IRp-6's (None: the IRp-6).
    """

    name: str
    arm: str
    q_start: tuple[float, ...]
    q_goal: tuple[float, ...]
    t_f: float
    duration_s: float
    limit_keeping: bool = False
    description: str = ""
    ref: ArmRef | None = None

    def limits(self) -> tuple[np.ndarray, np.ndarray]:
        """The arm's position range [rad or m], (n,) each (+-inf where a joint has none)."""
        if self.ref is None or self.ref.is_irp6:
            return PAPER.q_min, PAPER.q_max
        lim = arm_robot(self.ref).limits
        return lim.q_min, lim.q_max

    def validated(self) -> Task:
        own = ARMS if self.ref is None or self.ref.is_irp6 else (self.ref.name,)
        if self.arm not in own:
            raise ParameterError(f"task {self.name!r}: arm = {self.arm!r}; expected one of {list(own)}")
        lo, hi = self.limits()
        where = "Table 1" if self.ref is None or self.ref.is_irp6 else f"{self.arm}'s ranges"
        for what, q in (("q_start", self.q_start), ("q_goal", self.q_goal)):
            q = np.asarray(q, float)
            if q.shape != lo.shape or not np.all(np.isfinite(q)) or np.any(q < lo) or np.any(q > hi):
                raise ParameterError(f"task {self.name!r}: {what} = {list(np.round(q, 4))}; expected "
                                     f"{lo.size} joints inside {where}")  # fmt: skip
        if not (0.0 < self.t_f < self.duration_s - SETTLE_WINDOW_S):
            raise ParameterError(f"task {self.name!r}: t_f = {self.t_f!r}, duration_s = {self.duration_s!r}; "
                                 f"expected 0 < t_f < duration_s - {SETTLE_WINDOW_S:g} s")  # fmt: skip
        return self

    def scenario(self) -> Scenario:
        """This move as a :class:`~irp6_mj.simulation.scenarios.Scenario`."""
        return Scenario(self.name, np.array(self.q_start, float), np.array(self.q_goal, float), self.t_f,
                        self.duration_s, description=self.description)  # fmt: skip

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "arm": self.arm, "q_start": list(self.q_start), "q_goal": list(self.q_goal),
                "t_f": self.t_f, "duration_s": self.duration_s, "limit_keeping": self.limit_keeping,
                "description": self.description}  # fmt: skip


_START = (0.0, -1.0, 0.2, -0.5, 0.0, 0.0)
_GOAL = (0.8, -0.3, 0.4, 0.6, 1.0, 1.0)

IRP6_TASKS: tuple[Task, ...] = (
    Task("reach", "irp6", _START, _GOAL, 1.5, 5.0, False,
         "every joint moves 0.2-1.1 rad in 1.5 s, well inside Table 1"),
    Task("fast_reach", "irp6", _START, _GOAL, 0.6, 5.0, False, "the same move in 0.6 s"),
    Task("limits", "irp6", (0.0, -1.5, 0.5, -1.3, 0.0, 0.0), (0.6, 0.8, -0.4, 1.5, 1.5, 1.5), 1.0, 6.0, True,
         "joints 2-4 move in 1 s to goals 0.04-0.07 rad inside their Table 1 limits: overshoot leaves Table 1"),
)  # fmt: skip
"""The IRp-6's tasks: two robustness tasks (a reach and a fast reach) and the limit-keeping task."""


@dataclass(frozen=True)
class Run:
    """One simulation (picklable: runs in another process).

    Attributes:
        key: content key of the run (:func:`~irp6_mj.studies.leaderboard.records.content_key`),
            the file name of its record in ``DIR/runs/``.
        controller: controller name.
        params: the validated parameter set.
        task: the task (the move, on its arm).
        setup: the run's perturbations.
        spec: the run's full specification, JSON-ready (what the key digests).
    """

    key: str
    controller: str
    params: ControllerSet
    task: Task
    setup: Setup
    spec: dict[str, Any] = field(compare=False)


def make_run(controller: str, params: ControllerSet, task: Task, setup: Setup) -> Run:
    """A run whose key digests everything it depends on (equal runs share a key)."""
    arm = task.arm if task.ref is None else task.ref.identity()
    spec = {"arm": arm, "task": task.to_dict(), "controller": controller,
            "params": controller_parameters(params, controller), "setup": setup.to_dict()}  # fmt: skip
    return Run(content_key(spec), controller, params, task, setup, spec)


@lru_cache(maxsize=1)
def _nominal_model():
    from irp6_mj.model.mjcf import load_model

    return load_model()


def summarise_run(metrics: dict[str, Any], t: np.ndarray, q: np.ndarray, q_goal: np.ndarray,
                  duration_s: float, limits: tuple[np.ndarray, np.ndarray] | None = None) -> dict[str, Any]:  # fmt: skip
    """The figures the success rule reads, from a run's metrics and logged positions.

    Args:
        metrics: the run's metrics (``status``, ``qp_fallbacks``, ``rms_error_rad``).
        t: log times [s], (n,).
        q: logged joint positions [rad], (K, n).
        q_goal: the goal [rad], (n,).
        duration_s: the run's length [s].
        limits: the arm's range ``(q_min, q_max)`` [rad or m] (None: Table 1).

    Returns:
        ``status``, ``qp_fallbacks``, ``final_error_rad`` (largest |q - goal| of the last
        sample [rad]), ``settle_error_rad`` (largest |q - goal| over joints and the samples
        of the last :data:`~irp6_mj.studies.leaderboard.success.SETTLE_WINDOW_S` [rad]),
        ``limit_violation_rad`` (largest violation of the arm's ranges over joints and samples [rad]),
        ``rms_error_rad`` (over joints and time [rad]), and ``diverged_reason`` where the run
        diverged. An error that is not finite is ``None``; a run that logged no sample in
        the window (it stopped early) has ``settle_error_rad`` ``None``.
    """
    q = np.asarray(q, float).reshape(-1, len(q_goal))
    t = np.asarray(t, float)
    lo, hi = (None, None) if limits is None else limits
    err = np.abs(q - np.asarray(q_goal, float))
    window = t >= duration_s - SETTLE_WINDOW_S - 1e-9
    out: dict[str, Any] = {
        "status": metrics["status"],
        "qp_fallbacks": int(metrics["qp_fallbacks"]),
        "final_error_rad": float(np.max(err[-1])) if len(err) else None,
        "settle_error_rad": float(np.max(err[window])) if np.any(window) else None,
        "limit_violation_rad": float(np.max(limit_violation(q, lo, hi))) if len(q) else 0.0,
        "rms_error_rad": float(np.sqrt(np.mean(np.square(metrics["rms_error_rad"])))),
    }
    for key in ("final_error_rad", "settle_error_rad", "limit_violation_rad", "rms_error_rad"):
        if out[key] is not None and not np.isfinite(out[key]):
            out[key] = None  # a non-finite end (JSON has no inf): fails the rule
    if metrics.get("diverged_reason"):
        out["diverged_reason"] = str(metrics["diverged_reason"])
    return out


def execute_task(run_: Run) -> dict[str, Any]:
    """Run one simulation and return its record (:func:`~irp6_mj.studies.leaderboard.records.make_record`).

    A run whose controller raises (a solver failure mid-run) is recorded with ``status``
    ``error`` and the exception's one-line message under ``error``; it fails the rule.
    """
    from irp6_mj.model.plant import perturbed_plant

    sc = run_.task.scenario()
    ref = run_.task.ref
    robot = None if ref is None or ref.is_irp6 else arm_robot(ref)
    # Pulses land in the first half of the run, so the second half shows the recovery.
    limit = None if robot is None else tuple(float(x) for x in robot.limits.torque_limit)
    plant_p, sensor, actuator, disturbance = run_.setup.hooks(run_.params.Ts, 0.5 * run_.task.duration_s, limit)
    if robot is None:
        nominal = _nominal_model()
        plant = nominal if plant_p.is_nominal else perturbed_plant(plant_p)
        arm_kw: dict[str, Any] = {}
    else:
        nominal = robot.plant
        plant = nominal if plant_p.is_nominal else perturbed_arm(robot, plant_p)
        arm_kw = {"robot": robot}
    t0 = time.perf_counter()
    try:
        result = run(run_.controller, sc, run_.params, plant=plant, controller_model=nominal, sensor=sensor,
                     disturbance=disturbance, actuator=actuator, **arm_kw)  # fmt: skip
    except Exception as exc:  # the controller failed mid-run (e.g. its QP solver raised): the run fails
        summary = {"status": "error", "qp_fallbacks": 0, "final_error_rad": None, "settle_error_rad": None,
                   "limit_violation_rad": None, "rms_error_rad": None,
                   "error": f"{type(exc).__name__}: {' '.join(str(exc).split())}"[:300]}  # fmt: skip
    else:
        log = result.log  # the samples at each step's start, then the state after the last step
        t = np.append(log.t, log.t[-1] + run_.params.Ts if len(log.t) else 0.0)
        q = np.vstack([np.reshape(log.q, (-1, len(sc.q_goal))), log.q_final])
        summary = summarise_run(result.metrics, t, q, sc.q_goal, run_.task.duration_s, run_.task.limits())
    return make_record(run_.key, run_.spec, summary, time.perf_counter() - t0)
