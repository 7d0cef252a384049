"""Robustness: model mismatch, faults, long runs, and running a study's runs in parallel.

``irp6 robustness`` runs every controller while the simulated plant differs from the
model the controllers were built on (their nominal model, ``controller_model``):

* a payload at the flange (default 0-5 kg),
* the joints' viscous friction scaled (default 0.5x-2x),
* every link's mass perturbed by up to +-20 % (seeded, ``--seeds`` draws per level),

one factor at a time, plus a few faults on the nominal plant (a torque pulse, noise on
the measured q and qd, failing QP solves for the QP controllers). It writes
``robustness.json`` (every run's metrics, per-level summaries, what each controller
tolerates), ``robustness.md`` (the table, also printed) and ``robustness.png``
(tracking error, torque and limit violation against the size of the mismatch, one line
per controller).

The runs are independent: they run on a local process pool (``--workers``) or, with
``--backend ray``, on a Ray cluster. Results are ordered by the study's grid, never by
completion, so both backends give the same numbers for the same seeds.

Every input (grid values, seeds, parameter files, ``--set`` values, the scenario) is
validated before the first simulation starts.

:func:`long_run` drives a controller back and forth between a scenario's poses for a
minute of simulated time (:class:`PeriodicTrajectory`), recording the tracking error
and the process memory cycle by cycle.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
import tomllib
import tracemalloc
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field, replace
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from irp6_mj.cli_params import add_params_options, params_from_args
from irp6_mj.config import ControllerSet, parameter_set
from irp6_mj.errors import Irp6Error, ParameterError
from irp6_mj.faults import Fault, MeasurementNoise, QpFailure, TorquePulse, run_with_faults, validate_faults
from irp6_mj.params import PAPER
from irp6_mj.plant import (
    PlantPerturbation,
    check_count,
    check_friction_scale,
    check_mass_spread,
    check_payload,
)
from irp6_mj.trajectory import JointTrajectory, TrajectoryPoint


class BackendError(Irp6Error):
    """The requested execution backend is unavailable (Ray missing, cluster unreachable)."""


RAY_HINT = 'the ray backend needs Ray, which is not installed; install it with: pip install -e ".[ray]"'

BACKENDS = ("local", "ray")
AXES = ("payload", "friction", "mass")
AXIS_KEYS = {"payload": "payload_kg", "friction": "friction_scale", "mass": "mass_spread"}
AXIS_NOMINAL = {"payload": 0.0, "friction": 1.0, "mass": 0.0}
AXIS_LABELS = {"payload": "payload at the flange [kg]", "friction": "friction scale [-]",
               "mass": "link-mass spread [+-%]"}  # fmt: skip

DEFAULT_GRID: dict[str, tuple[float, ...]] = {
    "payload_kg": (0.0, 1.0, 2.0, 3.0, 4.0, 5.0),
    "friction_scale": (0.5, 0.75, 1.0, 1.5, 2.0),
    "mass_spread": (0.0, 0.05, 0.1, 0.15, 0.2),
}
QUICK_GRID: dict[str, tuple[float, ...]] = {
    "payload_kg": (0.0, 5.0),
    "friction_scale": (0.5, 2.0),
    "mass_spread": (0.2,),
}
DEFAULT_SEEDS, QUICK_SEEDS = 5, 1

DEFAULT_FAULTS: dict[str, tuple[Fault, ...]] = {
    "torque-pulse": (TorquePulse(joint=2, magnitude_nm=100.0, t_start_s=0.5, duration_s=0.1),),
    "sensor-noise": (MeasurementNoise(q_std_rad=1e-3, qd_std_rad_s=1e-2, seed=0),),
    "qp-failure": (QpFailure(t_start_s=0.3, steps=5),),
}
"""The study's fault cases, each run on the nominal plant (qp-failure: QP controllers only)."""

TOL_RMS_FACTOR = 2.0
"""A mismatch is tolerated if the run stays ok and its RMS error is at most this times nominal..."""
TOL_RMS_ABS = 1e-3
"""... plus this [rad], ..."""
TOL_EXCESS_RAD = 0.01
"""... and its Table 1 violation (beyond the reference's) is at most the same factor times
nominal plus this [rad]."""

TIMING_KEYS = frozenset({"controller_time_us", "controller_time_total_s", "wall_time_s"})
"""Metric keys that measure wall time (excluded when runs are compared)."""


# ====================================================================== the study
@dataclass(frozen=True)
class StudySpec:
    """What a robustness study runs.

    Attributes:
        scenario: scenario name.
        controllers: controller names.
        params: the controllers' parameter set (validated).
        params_name: its label.
        payload_kg: payload levels [kg], each in [0, 50].
        friction_scale: friction factors, each in (0, 100].
        mass_spread: link-mass spreads (fractions), each in [0, 0.9].
        seeds: mass-perturbation draws per spread level, integer >= 1.
        seed: first mass seed (draws use seed, seed + 1, ...), integer >= 0.
        faults: named fault cases run on the nominal plant (empty: none).
    """

    scenario: str = "paper"
    controllers: tuple[str, ...] = ("ctc-pd", "computed-torque", "mpc", "hybrid")
    params: ControllerSet | None = None
    params_name: str = "paper"
    payload_kg: tuple[float, ...] = DEFAULT_GRID["payload_kg"]
    friction_scale: tuple[float, ...] = DEFAULT_GRID["friction_scale"]
    mass_spread: tuple[float, ...] = DEFAULT_GRID["mass_spread"]
    seeds: int = DEFAULT_SEEDS
    seed: int = 0
    faults: dict[str, tuple[Fault, ...]] = field(default_factory=lambda: dict(DEFAULT_FAULTS))

    def validated(self) -> StudySpec:
        from irp6_mj.controllers import CONTROLLERS
        from irp6_mj.scenarios import get_scenario

        get_scenario(self.scenario)
        if isinstance(self.controllers, str) or not self.controllers:
            raise ParameterError(
                f"controllers must be a non-empty list of {list(CONTROLLERS)}, got {self.controllers!r}"
            )
        for c in self.controllers:
            if c not in CONTROLLERS:
                raise ParameterError(f"controllers: unknown controller {c!r}; expected some of {list(CONTROLLERS)}")
        if len(set(self.controllers)) != len(self.controllers):
            raise ParameterError(f"controllers lists a controller twice: {list(self.controllers)}")
        params = parameter_set("paper") if self.params is None else self.params.validated()

        def levels(key: str, check: Callable[[Any, str], float]) -> tuple[float, ...]:
            values = getattr(self, key)
            if isinstance(values, (str, bytes)) or not isinstance(values, Sequence):
                raise ParameterError(f"{key} must be a list of numbers, got {values!r}")
            out = tuple(sorted({check(v, key) for v in values}))
            return out

        faults = {}
        if not isinstance(self.faults, dict):
            raise ParameterError(f"faults must map a case name to a list of faults, got {self.faults!r}")
        for name, fs in self.faults.items():
            faults[str(name)] = validate_faults(fs)
        return replace(
            self,
            controllers=tuple(self.controllers),
            params=params,
            payload_kg=levels("payload_kg", check_payload),
            friction_scale=levels("friction_scale", check_friction_scale),
            mass_spread=levels("mass_spread", check_mass_spread),
            seeds=check_count(self.seeds, "seeds", 1),
            seed=check_count(self.seed, "seed", 0),
            faults=faults,
        )

    def describe(self) -> dict[str, Any]:
        return {
            "scenario": self.scenario,
            "controllers": list(self.controllers),
            "params": self.params_name,
            "payload_kg": list(self.payload_kg),
            "friction_scale": list(self.friction_scale),
            "mass_spread": list(self.mass_spread),
            "seeds": self.seeds,
            "mass_seeds": list(range(self.seed, self.seed + self.seeds)),
            "faults": {name: [f.describe() for f in fs] for name, fs in self.faults.items()},
            "tolerance_rule": (
                f"status ok, RMS error <= {TOL_RMS_FACTOR:g} x nominal + {TOL_RMS_ABS:g} rad (worst seed) and "
                f"limit excess <= {TOL_RMS_FACTOR:g} x nominal + {TOL_EXCESS_RAD:g} rad, at this level and every "
                "level nearer nominal"
            ),
        }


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
    from irp6_mj.controllers import make_controller
    from irp6_mj.dynamics import MujocoDynamics

    ctrl = make_controller(controller, MujocoDynamics(_nominal_model()), params)
    if not getattr(ctrl, "uses_qp", False):
        return "solves no QP"
    if not callable(getattr(ctrl, "inject_qp_failure", None)):
        return "has no inject_qp_failure hook"
    return None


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
def _nominal_model():
    from irp6_mj.model import load_model

    return load_model()


def limit_excess(q: np.ndarray, q_d: np.ndarray) -> float:
    """Largest violation of Table 1 by q beyond the reference's own violation [rad].

    (The paper's start pose has q4 = -pi, outside Table 1, so the plain violation of that
    scenario is pi/2 whatever the controller does.)
    """
    if q.size == 0:
        return 0.0

    def viol(x: np.ndarray) -> np.ndarray:
        return np.maximum(PAPER.q_min - x, 0.0) + np.maximum(x - PAPER.q_max, 0.0)

    return float(np.max(np.maximum(viol(q) - viol(q_d), 0.0)))


def execute_task(task: Task) -> dict[str, Any]:
    """Run one task (in whichever process) and return its JSON-ready record."""
    from irp6_mj.plant import perturbed_plant

    nominal = _nominal_model()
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


# ---------------------------------------------------------------- execution backends
def _worker_function() -> Callable[[Task], dict[str, Any]]:
    """:func:`execute_task` of the importable module (not ``__main__``'s copy when this
    file runs as ``python -m irp6_mj.robustness``), so other processes find it by name."""
    from irp6_mj import robustness

    return robustness.execute_task


_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def _progress(total: int, enabled: bool | None):
    from tqdm import tqdm

    enabled = sys.stderr.isatty() if enabled is None else enabled
    return tqdm(total=total, desc="robustness", unit="run", file=sys.stderr, disable=not enabled, leave=False)


def _run_local(tasks: list[Task], workers: int, progress: bool | None) -> list[dict[str, Any]]:
    results: list[dict[str, Any] | None] = [None] * len(tasks)
    with _progress(len(tasks), progress) as bar:
        if workers == 1 or len(tasks) <= 1:
            for t in tasks:
                results[t.index] = execute_task(t)
                bar.update()
            return results  # type: ignore[return-value]
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor, as_completed

        # One BLAS thread per worker (as Ray gives its workers), so both backends do the
        # same arithmetic; the children read the environment when they import numpy.
        saved = {v: os.environ.get(v) for v in _THREAD_VARS}
        os.environ.update(dict.fromkeys(_THREAD_VARS, "1"))
        try:
            with ProcessPoolExecutor(max_workers=min(workers, len(tasks)), mp_context=mp.get_context("spawn")) as pool:
                fn = _worker_function()
                futures = {pool.submit(fn, t): t.index for t in tasks}
                for fut in as_completed(futures):
                    results[futures[fut]] = fut.result()
                    bar.update()
        finally:
            for v, old in saved.items():
                if old is None:
                    os.environ.pop(v, None)
                else:
                    os.environ[v] = old
    return results  # type: ignore[return-value]


def _import_ray():
    try:
        import ray
    except ImportError:
        raise BackendError(RAY_HINT) from None
    return ray


def _one_line(exc: BaseException, limit: int = 200) -> str:
    text = " ".join(str(exc).split()) or type(exc).__name__
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _run_ray(
    tasks: list[Task], workers: int | None, address: str | None, progress: bool | None
) -> list[dict[str, Any]]:
    ray = _import_ray()
    started = False
    if not ray.is_initialized():
        kwargs: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False}
        if address is None and workers is not None:
            kwargs["num_cpus"] = workers
        try:
            ray.init(address=address, **kwargs)
        except Exception as exc:  # ConnectionError, ValueError on a bad address, ...
            where = f"the Ray cluster at {address!r}" if address else "a local Ray instance"
            raise BackendError(f"could not start or reach {where}: {_one_line(exc)}") from None
        started = True
    try:
        remote = ray.remote(num_cpus=1)(_worker_function())
        refs = [remote.remote(t) for t in tasks]
        pending = list(refs)
        try:
            with _progress(len(tasks), progress) as bar:
                while pending:
                    done, pending = ray.wait(pending, num_returns=1)
                    bar.update(len(done))
            return list(ray.get(refs))  # in task order, whatever finished first
        except ray.exceptions.RayTaskError as exc:
            cause = getattr(exc, "cause", None)
            if isinstance(cause, Irp6Error):
                raise cause from None
            raise
    finally:
        if started:
            ray.shutdown()


def execute(
    tasks: list[Task],
    *,
    backend: str = "local",
    workers: int | None = None,
    address: str | None = None,
    progress: bool | None = None,
) -> list[dict[str, Any]]:
    """Run ``tasks`` and return their records in task order.

    Args:
        tasks: from :func:`plan`.
        backend: ``"local"`` (a process pool; ``workers=1`` runs in this process) or
            ``"ray"`` (a Ray cluster at ``address``, or a local Ray instance).
        workers: processes (local) or CPUs of a local Ray instance; default all CPUs.
        address: Ray cluster address (``auto``, ``ray://host:10001``); ray only.
        progress: show a tqdm bar (default: when stderr is a terminal).
    """
    backend, workers, address = check_backend(backend, workers, address)
    if backend == "ray":
        return _run_ray(tasks, workers, address, progress)
    return _run_local(tasks, workers or (os.cpu_count() or 1), progress)


def check_backend(backend: str, workers: Any, address: Any) -> tuple[str, int | None, str | None]:
    """Validate the execution options."""
    if backend not in BACKENDS:
        raise ParameterError(f"backend must be one of {list(BACKENDS)}, got {backend!r}")
    if workers is not None:
        workers = check_count(workers, "workers", 1)
    if address is not None:
        if backend != "ray":
            raise ParameterError(f"address {address!r} is only used with backend 'ray', got backend {backend!r}")
        if not isinstance(address, str) or not address.strip():
            raise ParameterError(f"address must be a Ray address such as 'auto' or 'ray://host:10001', got {address!r}")
        address = address.strip()
    if backend == "ray":
        _import_ray()
    return backend, workers, address


# ---------------------------------------------------------------- summaries
def _scalars(m: dict[str, Any]) -> dict[str, float]:
    rms = np.asarray(m["rms_error_rad"], float)
    return {
        "rms_error_rad": float(np.sqrt(np.mean(rms**2))),
        "max_error_rad": float(np.max(m["max_error_rad"])),
        "max_torque_ratio": float(np.max(np.asarray(m["max_abs_torque_nm"]) / PAPER.torque_limit)),
        "rms_torque_ratio": float(m["rms_torque_ratio"]),
        "saturation_pct": float(100.0 * np.mean(m["saturation_fraction"])),
        "limit_excess_rad": float(m["limit_excess_rad"]),
    }


def summarise(points: list[dict[str, Any]], runs: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """One row per (controller, axis, level): seeds pooled (mean error, worst of the rest)."""
    groups: dict[tuple, list[dict[str, Any]]] = {}
    for p in points:
        groups.setdefault((p["controller"], p["axis"], p["level"]), []).append(runs[p["task"]]["metrics"])
    rows = []
    for (ctrl, axis, level), ms in groups.items():
        sc = [_scalars(m) for m in ms]
        ok = sum(m["status"] == "ok" for m in ms)
        row = {
            "controller": ctrl,
            "axis": axis,
            "level": level,
            "runs": len(ms),
            "ok": ok,
            "status": "ok" if ok == len(ms) else f"diverged {len(ms) - ok}/{len(ms)}",
            "rms_error_rad": float(np.mean([s["rms_error_rad"] for s in sc])),
            "rms_error_rad_worst": float(np.max([s["rms_error_rad"] for s in sc])),
            "max_error_rad": float(np.max([s["max_error_rad"] for s in sc])),
            "max_torque_ratio": float(np.max([s["max_torque_ratio"] for s in sc])),
            "rms_torque_ratio": float(np.mean([s["rms_torque_ratio"] for s in sc])),
            "saturation_pct": float(np.mean([s["saturation_pct"] for s in sc])),
            "limit_excess_rad": float(np.max([s["limit_excess_rad"] for s in sc])),
            "qp_fallbacks": int(sum(m["qp_fallbacks"] for m in ms)),
        }
        reasons = sorted({m["diverged_reason"] for m in ms if m.get("diverged_reason")})
        if reasons:
            row["diverged_reasons"] = reasons
        rows.append(row)
    return rows


def tolerance(summary: list[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """For each controller, the mismatch it tolerates on each axis (see ``tolerance_rule``)."""
    out: dict[str, dict[str, Any]] = {}
    by = {(r["controller"], r["axis"], r["level"]): r for r in summary}
    for ctrl in dict.fromkeys(r["controller"] for r in summary):
        nom = by[(ctrl, "nominal", None)]
        if nom["status"] != "ok":
            out[ctrl] = {"nominal": "diverged"}
            continue

        def good(r: dict[str, Any], nom: dict[str, Any] = nom) -> bool:
            return (
                r["status"] == "ok"
                and r["rms_error_rad_worst"] <= TOL_RMS_FACTOR * nom["rms_error_rad"] + TOL_RMS_ABS
                and r["limit_excess_rad"] <= TOL_RMS_FACTOR * nom["limit_excess_rad"] + TOL_EXCESS_RAD
            )

        res: dict[str, Any] = {}
        for axis in AXES:
            x0 = AXIS_NOMINAL[axis]
            levels = sorted(lv for (c, a, lv) in by if c == ctrl and a == axis)
            bounds = []
            for side in (-1, 1):
                edge = x0
                for lv in sorted((lv for lv in levels if side * (lv - x0) > 0), key=lambda v: abs(v - x0)):
                    if not good(by[(ctrl, axis, lv)]):
                        break
                    edge = lv
                bounds.append(edge)
            first_bad = {}
            for side, edge in zip((-1, 1), bounds, strict=True):
                beyond = [lv for lv in levels if side * (lv - edge) > 0]
                if beyond:
                    first_bad["below" if side < 0 else "above"] = min(beyond, key=lambda v: abs(v - edge))
            res[axis] = {
                "tolerated": bounds if axis == "friction" else bounds[1],
                "untested_or_failed_beyond": first_bad,
            }
        out[ctrl] = res
    return out


@dataclass
class StudyResult:
    """A finished study: the spec, every run's record, per-level summaries, tolerances."""

    spec: StudySpec
    points: list[dict[str, Any]]
    skipped: list[dict[str, str]]
    runs: list[dict[str, Any]]
    summary: list[dict[str, Any]]
    tolerance: dict[str, dict[str, Any]]
    backend: str
    workers: int | None
    wall_time_s: float

    def to_json(self) -> dict[str, Any]:
        return {
            "study": {**self.spec.describe(), "skipped_faults": self.skipped},
            "execution": {"backend": self.backend, "workers": self.workers, "wall_time_s": self.wall_time_s},
            "tolerance": self.tolerance,
            "summary": self.summary,
            "points": self.points,
            "runs": self.runs,
        }


def run_study(
    spec: StudySpec,
    *,
    backend: str = "local",
    workers: int | None = None,
    address: str | None = None,
    progress: bool | None = None,
) -> StudyResult:
    """Validate ``spec``, run its grid (and fault cases) and summarise it."""
    spec = spec.validated()
    backend, workers, address = check_backend(backend, workers, address)
    tasks, points, skipped = plan(spec)
    t0 = time.perf_counter()
    runs = execute(tasks, backend=backend, workers=workers, address=address, progress=progress)
    wall = time.perf_counter() - t0
    summary = summarise(points, runs)
    return StudyResult(spec, points, skipped, runs, summary, tolerance(summary), backend, workers, wall)


def strip_timing(obj: Any) -> Any:
    """``obj`` without wall-time fields (to compare two runs of a study)."""
    if isinstance(obj, dict):
        return {k: strip_timing(v) for k, v in obj.items() if k not in TIMING_KEYS and k != "execution"}
    if isinstance(obj, list):
        return [strip_timing(v) for v in obj]
    return obj


# ---------------------------------------------------------------- table, figure, files
def _fmt_level(axis: str, level: Any) -> str:
    if axis == "nominal":
        return "-"
    if axis == "mass":
        return f"+-{100 * level:g} %"
    if axis == "payload":
        return f"{level:g} kg"
    if axis == "friction":
        return f"{level:g}x"
    return str(level)


def _fmt_tolerance(axis: str, t: dict[str, Any]) -> str:
    tol = t["tolerated"]
    if axis == "friction":
        text = f"{tol[0]:g}x-{tol[1]:g}x"
    elif axis == "payload":
        text = f"<= {tol:g} kg"
    else:
        text = f"+-{100 * tol:g} %"
    bad = t["untested_or_failed_beyond"]
    if bad:
        text += " (not at " + ", ".join(_fmt_level(axis, v) for v in bad.values()) + ")"
    return text


def table(result: StudyResult) -> str:
    """The study's tables as markdown (readable as plain text)."""
    spec = result.spec
    lines = [
        f"# Robustness: scenario {spec.scenario}, parameters {spec.params_name}",
        "",
        "Plant differs from the controllers' nominal model; one factor at a time. Mass rows pool "
        f"{spec.seeds} seed(s) (mean RMS error, worst of the rest). Errors in mrad; limit excess: Table 1 "
        "violation beyond the reference's own.",
        "",
        "| mismatch | level | controller | status | RMS err | max err | RMS tau/limit | max tau/limit | sat % "
        "| limit excess | QP fb |",
        "|---|---|---|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in result.summary:
        if r["axis"] == "fault" or (r["axis"] in AXIS_NOMINAL and r["level"] == AXIS_NOMINAL[r["axis"]]):
            continue  # faults below; a nominal level repeats the nominal row
        lines.append(
            f"| {r['axis']} | {_fmt_level(r['axis'], r['level'])} | {r['controller']} | {r['status']} "
            f"| {1e3 * r['rms_error_rad']:.2f} | {1e3 * r['max_error_rad']:.2f} | {r['rms_torque_ratio']:.3f} "
            f"| {r['max_torque_ratio']:.3f} | {r['saturation_pct']:.1f} | {1e3 * r['limit_excess_rad']:.2f} "
            f"| {r['qp_fallbacks']} |"
        )
    faults = [r for r in result.summary if r["axis"] == "fault"]
    if faults:
        lines += ["", "## Faults (nominal plant)", "",
                  "| fault | controller | status | RMS err | max err | max tau/limit | QP fb | note |",
                  "|---|---|---|---:|---:|---:|---:|---|"]  # fmt: skip
        for r in faults:
            note = "; ".join(r.get("diverged_reasons", []))
            lines.append(
                f"| {r['level']} | {r['controller']} | {r['status']} | {1e3 * r['rms_error_rad']:.2f} "
                f"| {1e3 * r['max_error_rad']:.2f} | {r['max_torque_ratio']:.3f} | {r['qp_fallbacks']} | {note} |"
            )
    if result.skipped:
        lines += ["", "Not run: " + "; ".join(f"{k['fault_case']} on {k['controller']} ({k['reason']})"
                                           for k in result.skipped) + "."]  # fmt: skip
    lines += ["", "## Tolerated mismatch", "", f"Rule: {spec.describe()['tolerance_rule']}.", "",
              "| controller | payload | friction | link masses |", "|---|---|---|---|"]  # fmt: skip
    for ctrl, t in result.tolerance.items():
        if "nominal" in t:
            lines.append(f"| {ctrl} | diverges at nominal | | |")
            continue
        lines.append(f"| {ctrl} | " + " | ".join(_fmt_tolerance(a, t[a]) for a in AXES) + " |")
    return "\n".join(lines) + "\n"


def figure(result: StudyResult, path: str | Path) -> None:
    """Tracking error, torque and limit excess against each mismatch, one line per controller."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from irp6_mj.io import atomic_path

    fig = Figure(figsize=(13, 9), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(3, 3, sharex="col", squeeze=False)
    rows = [("rms_error_rad", 1e3, "RMS tracking error [mrad]"), ("rms_torque_ratio", 1.0, "RMS torque / limit"),
            ("limit_excess_rad", 1e3, "limit excess [mrad]")]  # fmt: skip
    nominal = {r["controller"]: r for r in result.summary if r["axis"] == "nominal"}
    for j, axis in enumerate(AXES):
        for ctrl in result.spec.controllers:
            pts = [r for r in result.summary if r["controller"] == ctrl and r["axis"] == axis]
            x0 = AXIS_NOMINAL[axis]
            if all(r["level"] != x0 for r in pts):
                pts.append({**nominal[ctrl], "level": x0})
            pts.sort(key=lambda r: r["level"])
            scale_x = 100.0 if axis == "mass" else 1.0
            x = np.array([r["level"] for r in pts]) * scale_x
            for i, (key, scale, label) in enumerate(rows):
                ax = axes[i][j]
                y = np.array([r[key] for r in pts]) * scale
                (line,) = ax.plot(x, y, marker="o", ms=4, label=ctrl)
                bad = np.array([r["status"] != "ok" for r in pts])
                if bad.any():
                    ax.plot(x[bad], y[bad], "x", color="red", ms=9, mew=2)
                ax.set_ylabel(label) if j == 0 else None
                ax.grid(True, alpha=0.3)
        axes[2][j].set_xlabel(AXIS_LABELS[axis])
    axes[0][0].legend(fontsize=8)
    fig.suptitle(f"Model mismatch, scenario {result.spec.scenario} (red x: diverged)")
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")


def write_json_strict(path: str | Path, obj: Any) -> None:
    """Write ``obj`` as JSON atomically, refusing NaN and infinity (``allow_nan=False``)."""
    from irp6_mj.io import write_text

    text = json.dumps(obj, indent=2, allow_nan=False)  # raises before anything is written
    write_text(path, text + "\n")


def write_outputs(result: StudyResult, out: str | Path) -> dict[str, Path]:
    """Write ``robustness.json``, ``robustness.md`` and ``robustness.png`` into ``out``."""
    from irp6_mj.io import write_text

    out = Path(out)
    paths = {"json": out / "robustness.json", "table": out / "robustness.md", "figure": out / "robustness.png"}
    write_json_strict(paths["json"], result.to_json())
    write_text(paths["table"], table(result))
    figure(result, paths["figure"])
    return paths


# ====================================================================== long runs
@dataclass(frozen=True)
class PeriodicTrajectory:
    """Back and forth between two poses: move, dwell, move back, dwell, repeated.

    Same interface as :class:`~irp6_mj.trajectory.JointTrajectory`; before t = 0 it holds
    ``q_start``.

    Args:
        q_start, q_goal: the two poses [rad], (6,).
        t_move: duration of each move [s], > 0.
        t_dwell: hold at each end [s], >= 0.
        kind: polynomial of each move.
    """

    q_start: np.ndarray
    q_goal: np.ndarray
    t_move: float = 1.0
    t_dwell: float = 1.0
    kind: str = "quintic"

    def __post_init__(self) -> None:
        fwd = JointTrajectory(self.q_start, self.q_goal, self.t_move, self.kind)  # validates
        object.__setattr__(self, "q_start", fwd.q_start)
        object.__setattr__(self, "q_goal", fwd.q_goal)
        if not (math.isfinite(self.t_dwell) and self.t_dwell >= 0):
            raise ParameterError(f"t_dwell must be a duration >= 0 s, got {self.t_dwell!r}")
        object.__setattr__(self, "_fwd", fwd)
        object.__setattr__(self, "_back", JointTrajectory(self.q_goal, self.q_start, self.t_move, self.kind))

    @property
    def half(self) -> float:
        return self.t_move + self.t_dwell

    @property
    def period(self) -> float:
        """Duration of one cycle [s] (there and back)."""
        return 2.0 * self.half

    def __call__(self, t: float | np.ndarray) -> TrajectoryPoint:
        t_arr = np.asarray(t, dtype=float)
        phase = np.where(t_arr < 0.0, t_arr, np.mod(t_arr, self.period))
        back = phase >= self.half
        a = self._fwd(np.where(back, 0.0, phase))
        b = self._back(np.where(back, phase - self.half, 0.0))
        sel = back[..., None] if back.ndim else back
        return TrajectoryPoint(*(np.where(sel, y, x) for x, y in zip(a, b, strict=True)))


def _rss_bytes() -> int:
    try:
        with open("/proc/self/statm") as fh:
            return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, IndexError):
        import resource

        return int(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss) * 1024


@dataclass
class LongRunResult:
    """A long run, cycle by cycle.

    Attributes:
        controller, scenario: what ran.
        status: ``ok`` or ``diverged``; diverged_reason: why.
        period_s: cycle length [s]; cycles: completed cycles.
        cycle_rms_error_rad: per-cycle RMS tracking error per joint, (cycles, 6).
        rss_bytes: resident set size after each cycle.
        traced_bytes: Python memory traced by tracemalloc after each cycle (if traced).
        qp_fallbacks: fallbacks over the whole run.
        wall_time_s: wall time of the run.
    """

    controller: str
    scenario: str
    status: str
    diverged_reason: str
    period_s: float
    cycles: int
    cycle_rms_error_rad: np.ndarray
    rss_bytes: list[int]
    traced_bytes: list[int]
    qp_fallbacks: int
    wall_time_s: float

    @property
    def cycle_rms(self) -> np.ndarray:
        """Overall RMS error of each cycle [rad], (cycles,)."""
        return np.sqrt(np.mean(self.cycle_rms_error_rad**2, axis=1))

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["cycle_rms_error_rad"] = self.cycle_rms_error_rad.tolist()
        return d


def long_run(
    controller: str,
    scenario: str = "paper",
    duration: float = 60.0,
    *,
    t_dwell: float | None = None,
    params: ControllerSet | str = "paper",
    trace_memory: bool = False,
) -> LongRunResult:
    """Run ``controller`` back and forth between the scenario's poses for ``duration`` s.

    Args:
        controller: controller name.
        scenario: scenario name (its poses and move time t_f).
        duration: simulated time [s]; whole cycles of 2 (t_f + t_dwell) are run.
        t_dwell: hold at each pose [s]; default the scenario's own hold (duration - t_f).
        params: parameter set or its name.
        trace_memory: also record tracemalloc's traced memory after each cycle (slower).
    """
    from irp6_mj.closed_loop import ClosedLoop
    from irp6_mj.controllers import make_controller
    from irp6_mj.dynamics import MujocoDynamics
    from irp6_mj.scenarios import get_scenario

    sc = get_scenario(scenario)
    params = parameter_set(params) if isinstance(params, str) else params.validated()
    t_dwell = sc.duration - sc.t_f if t_dwell is None else t_dwell
    traj = PeriodicTrajectory(sc.q_start, sc.q_goal, sc.t_f, t_dwell, sc.kind)
    steps_per_cycle = int(round(traj.period / params.Ts))
    cycles = int(duration // (steps_per_cycle * params.Ts) + 1e-9)
    if cycles < 1:
        raise ParameterError(f"duration must cover at least one cycle of {traj.period:g} s, got {duration!r}")
    model = _nominal_model()
    ctrl = make_controller(controller, MujocoDynamics(model, validate=False), params)
    loop = ClosedLoop(model, ctrl, traj, cycles * steps_per_cycle * params.Ts)  # type: ignore[arg-type]
    rss, traced = [], []
    started_tracing = trace_memory and not tracemalloc.is_tracing()
    if started_tracing:
        tracemalloc.start()
    t0 = time.perf_counter()
    try:
        for _ in range(cycles):
            loop.step(steps_per_cycle)
            rss.append(_rss_bytes())
            if trace_memory:
                traced.append(tracemalloc.get_traced_memory()[0])
            if loop.status != "ok":
                break
    finally:
        if started_tracing:
            tracemalloc.stop()
    wall = time.perf_counter() - t0
    log = loop.log
    done = log.t.size // steps_per_cycle
    e = (log.q_d - log.q)[: done * steps_per_cycle].reshape(done, steps_per_cycle, -1)
    return LongRunResult(
        controller=controller,
        scenario=sc.name,
        status=loop.status,
        diverged_reason=loop.diverged_reason,
        period_s=traj.period,
        cycles=done,
        cycle_rms_error_rad=np.sqrt(np.mean(e**2, axis=1)),
        rss_bytes=rss,
        traced_bytes=traced,
        qp_fallbacks=ctrl.stats.qp_fallbacks,
        wall_time_s=wall,
    )


# ====================================================================== the command
def _float_list(text: str, option: str) -> list[float]:
    out = []
    for item in text.split(","):
        item = item.strip()
        try:
            out.append(float(item))
        except ValueError:
            raise ParameterError(
                f"{option} expects comma-separated numbers such as 0,1,5; got {item!r} in {text!r}"
            ) from None
    return out


_GRID_KEYS = ("payload_kg", "friction_scale", "mass_spread", "seeds", "seed", "faults")
_FAULT_TABLES = {"torque-pulse": TorquePulse, "sensor-noise": MeasurementNoise, "qp-failure": QpFailure}


def load_grid(path: str | Path) -> dict[str, Any]:
    """Read a TOML grid file: ``payload_kg``, ``friction_scale``, ``mass_spread`` (lists),
    ``seeds``, ``seed``, and ``[faults.torque-pulse]`` / ``[faults.sensor-noise]`` /
    ``[faults.qp-failure]`` tables of fault fields (an empty ``faults = {}`` disables them).
    """
    path = Path(path)
    try:
        with path.open("rb") as fh:
            data = tomllib.load(fh)
    except FileNotFoundError:
        raise ParameterError(f"grid file {str(path)!r} not found; expected a TOML file") from None
    except tomllib.TOMLDecodeError as exc:
        raise ParameterError(f"grid file {str(path)!r} is not valid TOML: {exc}") from None
    out: dict[str, Any] = {}
    for key, value in data.items():
        if key not in _GRID_KEYS:
            raise ParameterError(f"grid file {str(path)!r}: unknown key {key!r}; allowed keys: {list(_GRID_KEYS)}")
        if key == "faults":
            if not isinstance(value, dict):
                raise ParameterError(f"grid file: faults must be a table of {list(_FAULT_TABLES)}, got {value!r}")
            faults = {}
            for name, fields_ in value.items():
                cls = _FAULT_TABLES.get(name)
                if cls is None:
                    raise ParameterError(f"grid file: unknown fault {name!r}; allowed: {list(_FAULT_TABLES)}")
                allowed = [f for f in cls.__dataclass_fields__]
                if not isinstance(fields_, dict) or any(k not in allowed for k in fields_):
                    raise ParameterError(f"grid file: faults.{name} = {fields_!r}; allowed keys: {allowed}")
                faults[name] = (cls(**fields_),)
            out["faults"] = faults
        elif key in ("payload_kg", "friction_scale", "mass_spread"):
            if not isinstance(value, list):
                raise ParameterError(f"grid file: {key} must be a list of numbers, got {value!r}")
            out[key] = value
        else:
            out[key] = value
    return out


def spec_from_args(args: argparse.Namespace) -> StudySpec:
    """Build and validate the study from parsed options (no simulation runs here)."""
    from irp6_mj.controllers import CONTROLLERS

    grid = dict(QUICK_GRID if args.quick else DEFAULT_GRID)
    settings: dict[str, Any] = {**grid, "seeds": QUICK_SEEDS if args.quick else DEFAULT_SEEDS, "seed": 0,
                                "faults": dict(DEFAULT_FAULTS)}  # fmt: skip
    if args.grid:
        settings.update(load_grid(args.grid))
    for option, key in (("payload", "payload_kg"), ("friction", "friction_scale"), ("mass_spread", "mass_spread")):
        text = getattr(args, option)
        if text is not None:
            settings[key] = _float_list(text, "--" + option.replace("_", "-"))
    if args.seeds is not None:
        settings["seeds"] = args.seeds
    if args.seed is not None:
        settings["seed"] = args.seed
    faults = dict(settings["faults"])
    if args.pulse is not None:
        v = _float_list(args.pulse, "--pulse")
        if len(v) != 4 or v[0] != int(v[0]):
            raise ParameterError(f"--pulse expects JOINT,NM,T_START,DURATION such as 2,100,0.5,0.1; got {args.pulse!r}")
        faults["torque-pulse"] = (TorquePulse(int(v[0]), v[1], v[2], v[3]),)
    if args.noise is not None:
        v = _float_list(args.noise, "--noise")
        if len(v) != 2:
            raise ParameterError(f"--noise expects Q_STD,QD_STD such as 0.001,0.01; got {args.noise!r}")
        faults["sensor-noise"] = (MeasurementNoise(v[0], v[1], 0),)
    if args.no_faults:
        faults = {}
    controllers = CONTROLLERS if args.controllers is None else tuple(c.strip() for c in args.controllers.split(","))
    params, params_name = params_from_args(args)
    spec = StudySpec(
        scenario=args.scenario,
        controllers=controllers,
        params=params,
        params_name=params_name,
        payload_kg=tuple(settings["payload_kg"]),
        friction_scale=tuple(settings["friction_scale"]),
        mass_spread=tuple(settings["mass_spread"]),
        seeds=settings["seeds"],
        seed=settings["seed"],
        faults=faults,
    )
    return spec.validated()


def _cmd_robustness(args: argparse.Namespace) -> int:
    spec = spec_from_args(args)
    backend, workers, address = check_backend(args.backend, args.workers, args.address)
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise ParameterError(f"--out {str(out)!r} is a file; expected a folder for the study's outputs")
    tasks, _, _ = plan(spec)
    where = f"ray ({address or 'local instance'})" if backend == "ray" else f"{workers or os.cpu_count()} local workers"
    print(f"robustness: {len(tasks)} runs of {', '.join(spec.controllers)} on {spec.scenario}, {where}", flush=True)
    result = run_study(spec, backend=backend, workers=workers, address=address)
    paths = write_outputs(result, out)
    print(table(result))
    print(f"wrote {paths['json']}, {paths['table']} and {paths['figure']} ({result.wall_time_s:.1f} s)")
    return 0


def add_robustness_command(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``irp6 robustness`` to an ``argparse`` sub-parser collection."""
    from irp6_mj.controllers import CONTROLLERS
    from irp6_mj.scenarios import SCENARIOS

    p = subparsers.add_parser(
        "robustness",
        help="run every controller on a plant that differs from its model, and under faults",
        description="Model-mismatch and fault study: payload, friction and link-mass mismatch, "
        "one factor at a time, plus a torque pulse, sensor noise and failing QP solves.",
    )
    p.add_argument("--scenario", default="paper", help=f"scenario, one of {sorted(SCENARIOS)} (default paper)")
    p.add_argument("--out", default="runs/robustness", help="output folder (default runs/robustness)")
    p.add_argument("--quick", action="store_true", help="a small grid (payload 0, 5 kg; friction 0.5x, 2x; "
                   "mass +-20 %%, one seed) for tests")  # fmt: skip
    p.add_argument(
        "--seeds", type=int, help=f"link-mass draws per spread level (default {DEFAULT_SEEDS}, --quick {QUICK_SEEDS})"
    )
    p.add_argument("--seed", type=int, help="first link-mass seed (default 0)")
    p.add_argument("--payload", metavar="KG,...", help="payload levels, e.g. 0,1,2,5 (each in [0, 50] kg)")
    p.add_argument("--friction", metavar="X,...", help="friction scales, e.g. 0.5,1,2 (each > 0)")
    p.add_argument(
        "--mass-spread", metavar="F,...", help="link-mass spreads as fractions, e.g. 0.1,0.2 (each in [0, 0.9])"
    )
    p.add_argument("--grid", metavar="FILE", help="TOML grid file (payload_kg, friction_scale, mass_spread, seeds, "
                   "seed, [faults.*]); options given on the command line win")  # fmt: skip
    p.add_argument("--controllers", metavar="NAME,...", help=f"subset of {','.join(CONTROLLERS)} (default all)")
    p.add_argument("--pulse", metavar="J,NM,T0,DUR", help="torque-pulse fault: joint 1-6, torque [N m], start [s], "
                   "length [s] (default 2,100,0.5,0.1)")  # fmt: skip
    p.add_argument("--noise", metavar="QSTD,QDSTD", help="sensor-noise fault: std of q [rad] and qd [rad/s] "
                   "(default 0.001,0.01)")  # fmt: skip
    p.add_argument("--no-faults", action="store_true", help="skip the fault cases")
    p.add_argument("--workers", type=int, help="parallel processes / local Ray CPUs (default: all CPUs; 1: in-process)")
    p.add_argument("--backend", default="local", choices=BACKENDS, help="local process pool (default) or a Ray cluster")
    p.add_argument("--address", help="Ray cluster address (with --backend ray), e.g. auto or ray://host:10001")
    add_params_options(p)
    p.set_defaults(func=_cmd_robustness)
    return p
