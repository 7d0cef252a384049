"""``irp6 bench``: execution-time measurements on the ``paper`` scenario, in one run.

What is measured (all on the same machine, in one process, after a warm-up):

* per control step, the controller's compute time (median and 99th percentile over the
  run's steps, from :attr:`RunLog.compute_time <irp6_mj.closed_loop.RunLog>`) of CTC-PD,
  computed torque, MPC and the hybrid;
* the MPC's QP solve alone: every call of the QP backend's ``solve`` (the classes of
  :mod:`irp6_mj.controllers.qp`), timed by a shim installed around the method for one
  extra run of the MPC (and one of the hybrid) and removed afterwards. The step-time runs
  carry no shim;
* one call of the MuJoCo dynamics terms (:class:`~irp6_mj.dynamics.MujocoDynamics`,
  ``validate=False``, the controllers' hot path) and one of the analytic Newton-Euler
  (:class:`~irp6_mj.rne.AnalyticDynamics`), each call timed on its own at random states;
* the whole ``paper`` run of each controller as a real-time factor, simulated seconds
  per wall-clock second of :meth:`ClosedLoop.run <irp6_mj.closed_loop.ClosedLoop.run>`
  (physics, controller, logging: what :func:`irp6_mj.runner.run` reports as
  ``wall_time_s``, the run built as it builds it); beside it the factor by this thread's
  CPU time (free of time slices lost to other processes: on a shared machine a 4 ms
  slice is a large part of a 10 ms run) and the end-to-end factor including the
  construction of controller and loop;
* rendering throughput at 640 x 480 (:func:`irp6_mj.render.render_fps`, the video
  pipeline with ghost and overlay, encoder excluded);
* the hybrid's total controller time over the MPC's (and the other ratios the paper's
  execution times allow, NOTES 22).

The controllers run round-robin, one run of each per repeat, so load from other
processes falls on all of them alike; medians over repeats are reported with their
spread (minimum and maximum over repeats). :func:`run_bench` returns the JSON object,
:func:`bench_table` the markdown table, :func:`performance_markdown` the README
"Performance" section. Targets (:data:`TARGETS`) are recorded as pass / fail, never
asserted: timings depend on the machine and its load.
"""

from __future__ import annotations

import argparse
import gc
import importlib.metadata
import importlib.util
import math
import os
import platform
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from irp6_mj.errors import ParameterError

BENCH_CONTROLLERS = ("ctc-pd", "computed-torque", "mpc", "hybrid")
"""Controllers timed, in the order they run within a repeat."""
SCENARIO = "paper"
"""The scenario every run uses."""
RENDER_SIZE = (640, 480)
"""Image size [px] of the rendering measurement."""

FULL = {"repeats": 5, "dynamics_calls": 5000, "rne_calls": 100, "render_frames": 60}
"""Sizes of a full bench: repeats of everything, calls timed per repeat, frames per repeat."""
QUICK = {"repeats": 2, "dynamics_calls": 1000, "rne_calls": 10, "render_frames": 10}
"""Sizes of ``--quick`` (a smoke test of the bench, not a measurement to quote)."""

PAPER_EXECUTION_TIME_S = {"ctc-pd": 11.05, "mpc": 16.50, "hybrid": 13.40}
"""The paper's MATLAB execution times [s] (simulated duration not stated; NOTES 22)."""
PAPER_CLAIMED_SAVING = 0.26
"""The paper's conclusion: the hybrid "saves over 26%" of MPC's computation effort."""

_KEY = {"ctc-pd": "ctc_pd_step_us", "computed-torque": "computed_torque_step_us", "mpc": "mpc_step_us",
        "hybrid": "hybrid_step_us"}  # fmt: skip
_LABEL = {"ctc-pd": "CTC-PD", "computed-torque": "computed torque", "mpc": "MPC", "hybrid": "hybrid"}

# The targets of issue 6: (name, description, JSON path of the measured value, op, threshold, unit).
TARGETS: tuple[tuple[str, str, tuple[str, ...], str, float, str], ...] = (
    ("mpc_step_median", "MPC step, median", ("mpc_step_us", "median"), "<=", 50.0, "us"),
    ("mpc_step_p99", "MPC step, p99", ("mpc_step_us", "p99"), "<=", 1000.0, "us"),
    ("mpc_qp_fallbacks", "MPC: every QP solved to tolerance (fallbacks)", ("qp_fallbacks",), "==", 0, ""),
    ("hybrid_over_mpc", "hybrid controller time / MPC's", ("hybrid_over_mpc_controller_time",), "<=", 0.5, "x"),
    ("mpc_realtime", "whole paper run under MPC, real-time factor", ("realtime_factor", "mpc"), ">=", 50.0, "x"),
    (
        "ctc_pd_realtime",
        "whole paper run under CTC-PD, real-time factor",
        ("realtime_factor", "ctc-pd"),
        ">=",
        200.0,
        "x",
    ),  # fmt: skip
    ("dynamics_terms", "MuJoCo dynamics terms, one call, median", ("dynamics_terms_us", "median"), "<=", 10.0, "us"),
)
"""Each target: name, description, where its value sits in the bench JSON, comparison,
threshold, unit."""


# --------------------------------------------------------------------------- helpers
def _num(x: Any) -> float | None:
    """A JSON-safe float (None for NaN / inf / missing)."""
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


def _spread(values: list[float]) -> list[float | None]:
    v = [float(x) for x in values if x is not None and math.isfinite(x)]
    return [min(v), max(v)] if v else [None, None]


def _median(values: list[float]) -> float | None:
    v = [float(x) for x in values if x is not None and math.isfinite(x)]
    return float(np.median(v)) if v else None


def _step_summary(per_repeat: list[np.ndarray]) -> dict[str, Any]:
    """Median and p99 [us] of each repeat's samples [s]; the medians over repeats, with spreads."""
    med = [float(np.median(x)) * 1e6 for x in per_repeat if x.size]
    p99 = [float(np.percentile(x, 99)) * 1e6 for x in per_repeat if x.size]
    mx = [float(np.max(x)) * 1e6 for x in per_repeat if x.size]
    return {
        "median": _median(med),
        "p99": _median(p99),
        "max": max(mx) if mx else None,
        "samples": int(sum(x.size for x in per_repeat)),
        "spread": {"median": _spread(med), "p99": _spread(p99)},
    }


def _version(dist: str) -> str | None:
    try:
        return importlib.metadata.version(dist)
    except importlib.metadata.PackageNotFoundError:
        return None


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.lower().startswith(("model name", "hardware", "processor\t: arm")):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown"


def _load_average() -> list[float] | None:
    try:
        return [round(x, 2) for x in os.getloadavg()]
    except (OSError, AttributeError):
        return None


def machine_info(*, gl: bool = True) -> dict[str, Any]:
    """The machine and software the bench runs on.

    Args:
        gl: also create a small OpenGL context to name the GL renderer.
    """
    from irp6_mj.render import gl_backend

    try:
        usable = len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not on Linux
        usable = os.cpu_count()
    info: dict[str, Any] = {
        "cpu_model": _cpu_model(),
        "cpu_count": os.cpu_count(),
        "cpu_usable": usable,
        "platform": platform.platform(),
        "python": platform.python_version(),
        "python_implementation": platform.python_implementation(),
        "numpy": _version("numpy"),
        "scipy": _version("scipy"),
        "mujoco": _version("mujoco"),
        "osqp": _version("osqp"),
        "daqp": _version("daqp"),
        "mujoco_gl": gl_backend(),
        "blas": blas_info(),
        "gl_renderer": None,
        "load_average_start": _load_average(),
    }
    if gl:
        from irp6_mj.errors import RenderError
        from irp6_mj.render import check_gl

        try:
            line = check_gl()  # "MUJOCO_GL=egl: <renderer> / OpenGL <version>"
            info["gl_renderer"] = line.split(": ", 1)[1] if ": " in line else None
        except RenderError as exc:
            info["gl_renderer"] = f"unavailable: {exc}"
    return info


_OPENBLAS_SYMBOLS = (
    ("scipy_openblas_get_num_threads64_", "scipy_openblas_set_num_threads64_", "scipy_openblas_get_config64_"),
    ("scipy_openblas_get_num_threads", "scipy_openblas_set_num_threads", "scipy_openblas_get_config"),
    ("openblas_get_num_threads64_", "openblas_set_num_threads64_", "openblas_get_config64_"),
    ("openblas_get_num_threads", "openblas_set_num_threads", "openblas_get_config"),
)


def _openblas_libraries() -> list[tuple[str, Any, Any, str]]:
    """The OpenBLAS builds bundled with numpy and SciPy: (file name, get, set, config)."""
    import ctypes
    import glob

    found = []
    for pkg in ("numpy", "scipy"):
        try:
            spec = importlib.util.find_spec(pkg)
        except (ImportError, ValueError):
            continue
        if spec is None or not spec.origin:
            continue
        libdir = Path(spec.origin).parent.parent / f"{pkg}.libs"
        for path in sorted(glob.glob(str(libdir / "*openblas*.so*"))):
            try:
                lib = ctypes.CDLL(path)
            except OSError:
                continue
            for get, set_, cfg in _OPENBLAS_SYMBOLS:
                if hasattr(lib, get) and hasattr(lib, set_):
                    config = ""
                    if hasattr(lib, cfg):
                        f = getattr(lib, cfg)
                        f.restype = ctypes.c_char_p
                        config = (f() or b"").decode(errors="replace").strip()
                    found.append((Path(path).name, getattr(lib, get), getattr(lib, set_), config))
                    break
    return found


def blas_info() -> dict[str, Any]:
    """The BLAS numpy uses, the thread count of each bundled OpenBLAS, and the thread variables."""
    info: dict[str, Any] = {"numpy_blas": None, "openblas": {}, "env": {}}
    try:
        cfg = np.show_config(mode="dicts")  # type: ignore[call-arg]
        blas = cfg.get("Build Dependencies", {}).get("blas", {})
        info["numpy_blas"] = f"{blas.get('name')} {blas.get('version')}".strip()
    except Exception:  # an older numpy without mode="dicts": the name stays unknown
        pass
    for name, get, _set, config in _openblas_libraries():
        info["openblas"][name] = {"threads": int(get()), "config": config}
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        info["env"][var] = os.environ.get(var)
    return info


@contextmanager
def limit_blas_threads(n: int | None) -> Iterator[None]:
    """Run the block with every bundled OpenBLAS set to ``n`` threads (None: unchanged)."""
    if n is None:
        yield
        return
    libs = _openblas_libraries()
    before = [(get(), set_) for _name, get, set_, _cfg in libs]
    for _old, set_ in before:
        set_(int(n))
    try:
        yield
    finally:
        for old, set_ in before:
            set_(int(old))


@contextmanager
def time_qp_solves(record: list[tuple[int, float]], step: list[int]) -> Iterator[int]:
    """Time every QP backend ``solve`` call while the block runs.

    Wraps ``solve`` on each class of :mod:`irp6_mj.controllers.qp` that defines it (the
    backends the MPC builds), appending ``(step[0], seconds)`` to ``record`` per call;
    the original methods are restored on exit. Yields the number of classes wrapped (0:
    nothing to time, e.g. the module has no backend classes).
    """
    from irp6_mj.controllers import qp as qp_module

    base = getattr(qp_module, "QpBackend", None)
    classes: list[type] = []
    if isinstance(base, type):
        todo = [base]
        while todo:
            cls = todo.pop()
            classes.append(cls)
            todo.extend(cls.__subclasses__())
    classes.extend(c for c in getattr(qp_module, "BACKENDS", {}).values() if isinstance(c, type) and c not in classes)
    saved: list[tuple[type, Any]] = []
    clock = time.perf_counter
    for cls in classes:
        orig = cls.__dict__.get("solve")
        if orig is None or getattr(orig, "__isabstractmethod__", False):
            continue

        def timed(self: Any, *args: Any, _orig: Any = orig, **kwargs: Any) -> Any:
            t0 = clock()
            out = _orig(self, *args, **kwargs)
            record.append((step[0], clock() - t0))
            return out

        saved.append((cls, orig))
        cls.solve = timed  # type: ignore[attr-defined]
    try:
        yield len(saved)
    finally:
        for cls, orig in saved:
            cls.solve = orig  # type: ignore[attr-defined]


# --------------------------------------------------------------------------- measurements
def _qp_run(name: str, plant: Any, params: Any) -> dict[str, Any]:
    """One run of ``name`` with the QP backends timed; per-call and per-step QP times."""
    from irp6_mj.closed_loop import ClosedLoop
    from irp6_mj.controllers import make_controller
    from irp6_mj.dynamics import MujocoDynamics
    from irp6_mj.scenarios import get_scenario

    sc = get_scenario(SCENARIO)
    ctrl = make_controller(name, MujocoDynamics(plant, validate=False), params)
    record: list[tuple[int, float]] = []
    step = [0]
    compute = ctrl.compute

    def tagged(k: int, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        step[0] = k
        return compute(k, q, qd)

    ctrl.compute = tagged  # type: ignore[method-assign]  # instance attribute: this run only
    loop = ClosedLoop(plant, ctrl, sc.trajectory(), sc.duration)
    gc.collect()
    with time_qp_solves(record, step) as wrapped:
        log = loop.run()
    calls = np.array([dt for _, dt in record])
    per_step: dict[int, float] = {}
    for k, dt in record:
        per_step[k] = per_step.get(k, 0.0) + dt
    stats = ctrl.stats
    diag = getattr(ctrl, "diagnostics", None)
    return {
        "wrapped": wrapped,
        "row_sets": getattr(diag, "row_sets", None),
        "calls": calls,
        "per_step": np.array(list(per_step.values())),
        "qp_total_s": float(calls.sum()),
        "controller_total_s": float(np.sum(log.compute_time)),
        "solves": int(getattr(stats, "qp_solves", 0)),
        "skipped": int(getattr(stats, "qp_skipped", 0)),
        "fallbacks": int(getattr(stats, "qp_fallbacks", 0)),
        "steps": int(log.t.size),
    }


def _timed_run(name: str, plant: Any, params: Any) -> dict[str, Any]:
    """One whole run of ``name``, built exactly as :func:`irp6_mj.runner.run` builds it.

    Times :meth:`ClosedLoop.run` by the wall clock (the runner's ``wall_time_s``) and by
    this thread's CPU time (which time slices lost to other processes do not inflate),
    and the construction of controller and loop by the wall clock.
    """
    from irp6_mj.closed_loop import ClosedLoop
    from irp6_mj.controllers import make_controller
    from irp6_mj.dynamics import MujocoDynamics
    from irp6_mj.metrics import compute_metrics
    from irp6_mj.scenarios import get_scenario

    sc = get_scenario(SCENARIO)
    gc.collect()
    t_setup = time.perf_counter()
    ctrl = make_controller(name, MujocoDynamics(plant, validate=False), params)
    loop = ClosedLoop(plant, ctrl, sc.trajectory(), sc.duration)
    t0, c0 = time.perf_counter(), time.thread_time()
    log = loop.run()
    c1, t1 = time.thread_time(), time.perf_counter()
    metrics = compute_metrics(log, sc, name, status=loop.status, wall_time_s=t1 - t0,
                              qp_fallbacks=ctrl.stats.qp_fallbacks, qp_solver=getattr(ctrl, "solver_name", None),
                              params="paper")  # fmt: skip
    return {"metrics": metrics, "log": log, "wall": t1 - t0, "cpu": c1 - c0, "setup": t0 - t_setup}


def _time_calls(f: Callable[[np.ndarray, np.ndarray], Any], states: np.ndarray, n: int) -> np.ndarray:
    """Seconds of each of ``n`` calls ``f(q, qd)``, cycling through ``states`` (S, 2, 6)."""
    clock = time.perf_counter
    out = np.empty(n)
    S = len(states)
    gc.collect()
    for i in range(n):
        q, qd = states[i % S]
        t0 = clock()
        f(q, qd)
        out[i] = clock() - t0
    return out


def run_bench(
    *,
    quick: bool = False,
    repeats: int | None = None,
    render: bool = True,
    blas_threads: int | None = None,
    progress: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Measure everything of the module docstring and return the bench JSON object.

    Args:
        quick: small sizes (:data:`QUICK`), a smoke test; default :data:`FULL`.
        repeats: override the number of repeats (>= 1).
        render: include the rendering measurement (needs an OpenGL context).
        blas_threads: run with numpy's (and SciPy's) OpenBLAS set to this many threads
            (default: as found, recorded in ``machine.blas``).
        progress: called with one line per stage (e.g. ``print``).

    Raises:
        ParameterError: if ``repeats`` or ``blas_threads`` is not a positive integer.
    """
    for name, value in (("repeats", repeats), ("blas_threads", blas_threads)):
        if value is not None and (isinstance(value, bool) or not isinstance(value, int) or value < 1):
            raise ParameterError(f"{name} must be a positive integer, got {value!r}")
    with limit_blas_threads(blas_threads):
        out = _measure(quick=quick, repeats=repeats, render=render, progress=progress)
    out["settings"]["blas_threads"] = blas_threads
    return out


def _measure(
    *, quick: bool, repeats: int | None, render: bool, progress: Callable[[str], None] | None
) -> dict[str, Any]:
    from irp6_mj.config import parameter_set
    from irp6_mj.dynamics import MujocoDynamics
    from irp6_mj.model import load_model
    from irp6_mj.rne import AnalyticDynamics

    sizes = dict(QUICK if quick else FULL)
    if repeats is not None:
        sizes["repeats"] = repeats
    R = sizes["repeats"]
    say = progress or (lambda _msg: None)
    t_start = time.perf_counter()
    machine = machine_info(gl=render)
    plant = load_model()
    params = parameter_set("paper")

    # ---- whole runs, round-robin; the first round is the warm-up.
    steps: dict[str, list[np.ndarray]] = {c: [] for c in BENCH_CONTROLLERS}
    loop_wall: dict[str, list[float]] = {c: [] for c in BENCH_CONTROLLERS}
    e2e_wall: dict[str, list[float]] = {c: [] for c in BENCH_CONTROLLERS}
    loop_cpu: dict[str, list[float]] = {c: [] for c in BENCH_CONTROLLERS}
    ctrl_total: dict[str, list[float]] = {c: [] for c in BENCH_CONTROLLERS}
    last: dict[str, dict[str, Any]] = {}
    fallbacks: dict[str, int] = {c: 0 for c in BENCH_CONTROLLERS}
    duration = None
    for r in range(R + 1):
        say("warm-up round" if r == 0 else f"controller runs, repeat {r}/{R}")
        for c in BENCH_CONTROLLERS:
            res = _timed_run(c, plant, params)
            if r == 0:
                continue
            m = res["metrics"]
            duration = float(m["duration_s"])
            steps[c].append(np.asarray(res["log"].compute_time, float))
            loop_wall[c].append(res["wall"])
            loop_cpu[c].append(res["cpu"])
            e2e_wall[c].append(res["wall"] + res["setup"])
            ctrl_total[c].append(float(m["controller_time_total_s"]))
            fallbacks[c] = max(fallbacks[c], int(m.get("qp_fallbacks") or 0))
            last[c] = m
    assert duration is not None

    out: dict[str, Any] = {"schema": "irp6-bench/1", "scenario": SCENARIO, "params": "paper"}
    for c in BENCH_CONTROLLERS:
        out[_KEY[c]] = _step_summary(steps[c])

    # ---- QP solve alone (separate, instrumented runs).
    say("QP solve timing")
    qp: dict[str, dict[str, Any]] = {}
    for c in ("mpc", "hybrid"):
        calls: list[np.ndarray] = []
        per_step: list[np.ndarray] = []
        share: list[float] = []
        info: dict[str, Any] = {}
        for _ in range(R):
            info = _qp_run(c, plant, params)
            calls.append(info["calls"])
            per_step.append(info["per_step"])
            if info["controller_total_s"] > 0:
                share.append(info["qp_total_s"] / info["controller_total_s"])
        summary = _step_summary(calls) if info.get("wrapped") else {"median": None, "p99": None}
        qp[c] = {
            "solve_us": summary,
            "per_solved_step_us": _step_summary(per_step) if info.get("wrapped") else None,
            "backend_calls_per_run": int(calls[-1].size) if calls else 0,
            "qp_solves_per_run": info.get("solves"),
            "qp_skipped_per_run": info.get("skipped"),
            "steps_per_run": info.get("steps"),
            "row_set_qps_built_per_run": info.get("row_sets"),
            "share_of_controller_time": _median(share),
            "timed": bool(info.get("wrapped")),
        }
    out["qp_solve_us"] = {k: qp["mpc"]["solve_us"].get(k) for k in ("median", "p99", "max", "samples", "spread")}
    out["qp"] = qp

    # ---- dynamics terms, one call each.
    say("dynamics terms timing")
    rng = np.random.default_rng(0)
    states = np.stack([rng.uniform(-np.pi, np.pi, (64, 6)), rng.uniform(-2.0, 2.0, (64, 6))], axis=1)
    mj_dyn = MujocoDynamics(plant, validate=False)
    an_dyn = AnalyticDynamics()
    _time_calls(mj_dyn, states, 200)  # warm-up
    _time_calls(an_dyn, states, 3)
    mj_t = [_time_calls(mj_dyn, states, sizes["dynamics_calls"]) for _ in range(R)]
    an_t = [_time_calls(an_dyn, states, sizes["rne_calls"]) for _ in range(R)]
    out["dynamics_terms_us"] = _step_summary(mj_t)
    out["analytic_rne_us"] = _step_summary(an_t)

    # ---- whole runs as real-time factors.
    rtf = {c: _median([duration / w for w in loop_wall[c]]) for c in BENCH_CONTROLLERS}
    out["realtime_factor"] = rtf
    out["realtime_factor_cpu"] = {c: _median([duration / w for w in loop_cpu[c] if w > 0]) for c in BENCH_CONTROLLERS}
    out["realtime_factor_best"] = {c: max(duration / w for w in loop_wall[c]) for c in BENCH_CONTROLLERS}
    out["realtime_factor_end_to_end"] = {c: _median([duration / w for w in e2e_wall[c]]) for c in BENCH_CONTROLLERS}
    out["run_wall_ms"] = {c: _median([w * 1e3 for w in loop_wall[c]]) for c in BENCH_CONTROLLERS}
    out["controller_time_total_ms"] = {c: _median([w * 1e3 for w in ctrl_total[c]]) for c in BENCH_CONTROLLERS}
    out["setup_ms"] = {c: _median([(e - w) * 1e3 for e, w in zip(e2e_wall[c], loop_wall[c], strict=True)])
                       for c in BENCH_CONTROLLERS}  # fmt: skip
    out["duration_s"] = duration
    out["control_steps"] = int(steps["ctc-pd"][0].size) if steps["ctc-pd"] else 0
    out["status"] = {c: last[c].get("status") for c in BENCH_CONTROLLERS}

    # ---- rendering.
    out["render_fps"] = None
    out["render_error"] = None
    fps: list[float] = []
    if render:
        from irp6_mj.errors import RenderError
        from irp6_mj.render import render_fps

        say("rendering")
        w, h = RENDER_SIZE
        try:
            for _ in range(1 if quick else R):
                fps.append(render_fps(plant, w, h, n=sizes["render_frames"]))
            out["render_fps"] = _median(fps)
        except RenderError as exc:
            out["render_error"] = str(exc)
    else:
        out["render_error"] = "skipped (--no-render)"

    # ---- QP statistics of the MPC (deterministic run to run) and ratios.
    mpc_m = last["mpc"]
    it = mpc_m.get("qp_iterations") or {}
    out["qp_iterations"] = {"median": _num(it.get("median")), "max": _num(it.get("max"))}
    out["qp_solved_steps"] = mpc_m.get("qp_solved_steps")
    out["qp_fallbacks"] = fallbacks["mpc"]
    out["qp_solver"] = mpc_m.get("qp_solver")
    hyb_m = last["hybrid"]
    hit = hyb_m.get("qp_iterations") or {}
    out["hybrid_qp"] = {"iterations": {"median": _num(hit.get("median")), "max": _num(hit.get("max"))},
                        "solved_steps": hyb_m.get("qp_solved_steps"), "fallbacks": fallbacks["hybrid"],
                        "solver": hyb_m.get("qp_solver")}  # fmt: skip

    def ratio(table: dict[str, list[float]], a: str, b: str) -> tuple[float | None, list[float | None]]:
        ma, mb = _median(table[a]), _median(table[b])
        per = [x / y for x, y in zip(table[a], table[b], strict=True) if y > 0]
        return (ma / mb if ma is not None and mb else None), _spread(per)

    ratios: dict[str, dict[str, Any]] = {"controller_time": {}, "run_time": {}}
    for kind, table in (("controller_time", ctrl_total), ("run_time", loop_wall)):
        for a, b in (("mpc", "ctc-pd"), ("hybrid", "mpc"), ("hybrid", "ctc-pd")):
            value, spread = ratio(table, a, b)
            ratios[kind][f"{a}/{b}"] = {"median": value, "spread": spread}
    out["ratios"] = ratios
    out["hybrid_over_mpc_controller_time"] = ratios["controller_time"]["hybrid/mpc"]["median"]
    out["hybrid_over_mpc_run_time"] = ratios["run_time"]["hybrid/mpc"]["median"]

    out["spread"] = {
        "realtime_factor": {c: _spread([duration / w for w in loop_wall[c]]) for c in BENCH_CONTROLLERS},
        "realtime_factor_cpu": {c: _spread([duration / w for w in loop_cpu[c] if w > 0]) for c in BENCH_CONTROLLERS},
        "run_wall_ms": {c: _spread([w * 1e3 for w in loop_wall[c]]) for c in BENCH_CONTROLLERS},
        "controller_time_total_ms": {c: _spread([w * 1e3 for w in ctrl_total[c]]) for c in BENCH_CONTROLLERS},
        "render_fps": _spread(fps),
        "hybrid_over_mpc_controller_time": ratios["controller_time"]["hybrid/mpc"]["spread"],
    }
    out["targets"] = evaluate_targets(out)
    machine["load_average_end"] = _load_average()
    out["machine"] = machine
    out["settings"] = {
        "quick": bool(quick),
        "repeats": R,
        "warmup_rounds": 1,
        "controllers": list(BENCH_CONTROLLERS),
        "dynamics_calls_per_repeat": sizes["dynamics_calls"],
        "rne_calls_per_repeat": sizes["rne_calls"],
        "render_frames_per_repeat": sizes["render_frames"] if render else 0,
        "render_repeats": len(fps),
        "render_size": list(RENDER_SIZE),
        "spread": "minimum and maximum over repeats",
    }
    out["bench_wall_s"] = time.perf_counter() - t_start
    return _json_safe(out)


def _json_safe(x: Any) -> Any:
    if isinstance(x, dict):
        return {str(k): _json_safe(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_json_safe(v) for v in x]
    if isinstance(x, bool | int | str) or x is None:
        return x
    if isinstance(x, float | np.floating):
        return _num(x)
    if isinstance(x, np.integer):
        return int(x)
    return str(x)


def _get(bench: dict[str, Any], path: tuple[str, ...]) -> Any:
    x: Any = bench
    for key in path:
        if not isinstance(x, dict) or key not in x:
            return None
        x = x[key]
    return x


def evaluate_targets(bench: dict[str, Any]) -> dict[str, Any]:
    """Each target of :data:`TARGETS` with its measured value and pass / fail (None: not measured)."""
    ops = {"<=": lambda a, b: a <= b, ">=": lambda a, b: a >= b, "==": lambda a, b: a == b}
    out: dict[str, Any] = {}
    for name, desc, path, op, threshold, unit in TARGETS:
        value = _get(bench, path)
        ok = None if value is None else bool(ops[op](value, threshold))
        out[name] = {"description": desc, "measured": value, "op": op, "threshold": threshold, "unit": unit,
                     "source": ".".join(path), "pass": ok}  # fmt: skip
    out["all_pass"] = all(t["pass"] for t in out.values() if isinstance(t, dict))
    return out


# --------------------------------------------------------------------------- markdown
def _f(x: Any, digits: int = 3) -> str:
    """A number with ``digits`` significant digits (integers in full); '-' if missing."""
    if x is None:
        return "-"
    x = float(x)
    if abs(x) >= 10 ** (digits - 1):
        return f"{x:,.0f}"
    return f"{x:.{digits}g}"


def _range(sp: Any, digits: int = 3) -> str:
    if not sp or sp[0] is None:
        return ""
    return f" ({_f(sp[0], digits)}-{_f(sp[1], digits)})"


def _pct(x: float | None) -> str:
    return "-" if x is None else f"{100.0 * x:.1f}%"


def bench_table(bench: dict[str, Any]) -> str:
    """Markdown tables of a bench JSON object: per controller, components, targets."""
    s = bench.get("settings", {})
    lines = [
        f"Per controller, `{bench.get('scenario', SCENARIO)}` scenario ({_f(bench.get('duration_s'))} s simulated, "
        f"{bench.get('control_steps')} control steps), median over {s.get('repeats')} repeats "
        f"(min-max over repeats in parentheses):",
        "",
        "| controller | step median [us] | step p99 [us] | controller time per run [ms] | whole run [ms] "
        "| real-time factor [x] | real-time factor, thread CPU time [x] | end to end incl. set-up [x] |",
        "|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    sp = bench.get("spread", {})
    for c in BENCH_CONTROLLERS:
        st = bench.get(_KEY[c]) or {}
        ssp = st.get("spread", {})
        lines.append(
            f"| {_LABEL[c]} | {_f(st.get('median'))}{_range(ssp.get('median'))} "
            f"| {_f(st.get('p99'))}{_range(ssp.get('p99'))} "
            f"| {_f(_get(bench, ('controller_time_total_ms', c)))}{_range(_get(sp, ('controller_time_total_ms', c)))} "
            f"| {_f(_get(bench, ('run_wall_ms', c)))}{_range(_get(sp, ('run_wall_ms', c)))} "
            f"| {_f(_get(bench, ('realtime_factor', c)))}{_range(_get(sp, ('realtime_factor', c)))} "
            f"| {_f(_get(bench, ('realtime_factor_cpu', c)))}{_range(_get(sp, ('realtime_factor_cpu', c)))} "
            f"| {_f(_get(bench, ('realtime_factor_end_to_end', c)))} |"
        )
    qs = bench.get("qp_solve_us") or {}
    dyn = bench.get("dynamics_terms_us") or {}
    rne = bench.get("analytic_rne_us") or {}
    mpcq = _get(bench, ("qp", "mpc")) or {}
    hq = _get(bench, ("qp", "hybrid")) or {}
    it = bench.get("qp_iterations") or {}
    size = "x".join(str(v) for v in s.get("render_size", RENDER_SIZE))
    render = _f(bench.get("render_fps")) + _range(sp.get("render_fps")) if bench.get("render_fps") is not None else (
        f"not measured: {bench.get('render_error')}")  # fmt: skip
    lines += [
        "",
        "| quantity | median | p99 | note |",
        "|---|---:|---:|---|",
        f"| MPC QP solve, one backend call [us] | {_f(qs.get('median'))}{_range(_get(qs, ('spread', 'median')))} "
        f"| {_f(qs.get('p99'))} | {bench.get('qp_solver')}; {mpcq.get('backend_calls_per_run')} calls per run, "
        f"{mpcq.get('qp_skipped_per_run')} of {mpcq.get('steps_per_run')} steps skip the solver; "
        f"QP share of MPC controller time {_pct(mpcq.get('share_of_controller_time'))} |",
        f"| hybrid QP solve, one backend call [us] | {_f(_get(hq, ('solve_us', 'median')))} "
        f"| {_f(_get(hq, ('solve_us', 'p99')))} | {hq.get('backend_calls_per_run')} calls per run; "
        f"QP share of hybrid controller time {_pct(hq.get('share_of_controller_time'))} |",
        f"| MuJoCo dynamics terms, one call [us] | {_f(dyn.get('median'))}{_range(_get(dyn, ('spread', 'median')))} "
        f"| {_f(dyn.get('p99'))} | `MujocoDynamics(validate=False)`, M, N, G, F |",
        f"| analytic Newton-Euler, one call [us] | {_f(rne.get('median'))}{_range(_get(rne, ('spread', 'median')))} "
        f"| {_f(rne.get('p99'))} | `AnalyticDynamics`, numpy |",
        f"| rendering {size} [frames/s] | {render} | | ghost and overlay, encoder excluded; "
        f"MUJOCO_GL={_get(bench, ('machine', 'mujoco_gl'))} |",
        f"| MPC QP iterations per solved step | {_f(it.get('median'))} | max {_f(it.get('max'))} "
        f"| {bench.get('qp_solved_steps')} solved steps; fallbacks {bench.get('qp_fallbacks')} |",
        f"| hybrid / MPC controller time | {_f(bench.get('hybrid_over_mpc_controller_time'))}"
        f"{_range(sp.get('hybrid_over_mpc_controller_time'))} | | whole run: "
        f"{_f(bench.get('hybrid_over_mpc_run_time'))} |",
        "",
        "| target | threshold | measured | result |",
        "|---|---:|---:|---|",
    ]
    for name, t in (bench.get("targets") or {}).items():
        if not isinstance(t, dict):
            continue
        unit = f" {t['unit']}" if t.get("unit") else ""
        res = {True: "pass", False: "**fail**", None: "not measured"}[t.get("pass")]
        lines.append(f"| {t.get('description', name)} | {t['op']} {_f(t['threshold'])}{unit} "
                     f"| {_f(t.get('measured'))}{unit} | {res} |")  # fmt: skip
    return "\n".join(lines) + "\n"


def machine_line(bench: dict[str, Any]) -> str:
    """One sentence naming the machine and software of a bench JSON object."""
    m = bench.get("machine") or {}
    load = m.get("load_average_start")
    load_end = m.get("load_average_end")
    text = (
        f"{m.get('cpu_model')}, {m.get('cpu_count')} cores ({m.get('cpu_usable')} usable), {m.get('platform')}; "
        f"Python {m.get('python')}, numpy {m.get('numpy')}, SciPy {m.get('scipy')}, MuJoCo {m.get('mujoco')}, "
        f"OSQP {m.get('osqp')}, DAQP {m.get('daqp')}; MUJOCO_GL={m.get('mujoco_gl')}"
    )
    if m.get("gl_renderer"):
        text += f" ({m['gl_renderer']})"
    blas = m.get("blas") or {}
    if blas.get("numpy_blas"):
        text += f"; numpy's BLAS {blas['numpy_blas']}"
        n = _numpy_blas_threads(bench)
        if n is not None:
            text += f" with {n} thread{'s' if n != 1 else ''}"
    if load:
        text += f"; 1/5/15-minute load average {'/'.join(_f(x) for x in load)} at the start"
        if load_end:
            text += f", {'/'.join(_f(x) for x in load_end)} at the end"
    return text


def _numpy_blas_threads(bench: dict[str, Any]) -> int | None:
    """Threads of numpy's bundled OpenBLAS in a bench JSON object (the first library listed)."""
    libs = _get(bench, ("machine", "blas", "openblas")) or {}
    for v in libs.values():
        return v.get("threads")
    return None


def performance_markdown(bench: dict[str, Any]) -> str:
    """The README "Performance" section from a bench JSON object.

    Every number is read from ``bench`` or is one of the paper's stated values
    (:data:`PAPER_EXECUTION_TIME_S`, :data:`PAPER_CLAIMED_SAVING`).
    """
    s = bench.get("settings", {})
    p = PAPER_EXECUTION_TIME_S
    paper = {"mpc/ctc-pd": p["mpc"] / p["ctc-pd"], "hybrid/mpc": p["hybrid"] / p["mpc"],
             "hybrid/ctc-pd": p["hybrid"] / p["ctc-pd"]}  # fmt: skip
    rt = _get(bench, ("ratios", "run_time")) or {}
    ct = _get(bench, ("ratios", "controller_time")) or {}
    quick = " This was a `--quick` run (a smoke test): do not quote it." if s.get("quick") else ""
    out = [
        "## Performance",
        "",
        f"Measured by `irp6 bench` ({s.get('repeats')} repeats after {s.get('warmup_rounds')} warm-up round, "
        f"controllers run round-robin; medians, min-max over repeats in parentheses) on: {machine_line(bench)}. "
        f"The MPC's QP backend: {bench.get('qp_solver')}.{quick} Wall-clock times include the time slices "
        "lost to other processes on the machine (a whole run takes milliseconds, a slice several); the "
        "real-time factor by thread CPU time leaves those out.",
        "",
        bench_table(bench).rstrip("\n"),
        "",
        "### Against the paper",
        "",
        f"The paper reports MATLAB execution times of {p['ctc-pd']:.2f} s (CTC-PD), {p['mpc']:.2f} s (MPC) and "
        f"{p['hybrid']:.2f} s (hybrid), for a simulated duration it does not state, on unstated hardware. The "
        "language and the machine differ, so the seconds do not compare; the ratios do. The paper's times are "
        "presumably whole simulations, closest to the whole-run column here; the controller-time column counts "
        "the control law alone.",
        "",
        "| ratio | paper (MATLAB execution time) | here: whole run | here: controller time |",
        "|---|---:|---:|---:|",
    ]
    for key, label in (("mpc/ctc-pd", "MPC / CTC-PD"), ("hybrid/mpc", "hybrid / MPC"),
                       ("hybrid/ctc-pd", "hybrid / CTC-PD")):  # fmt: skip
        out.append(f"| {label} | {paper[key]:.3f} | {_f(_get(rt, (key, 'median')))}{_range(_get(rt, (key, 'spread')))} "
                   f"| {_f(_get(ct, (key, 'median')))}{_range(_get(ct, (key, 'spread')))} |")  # fmt: skip
    paper_saving = 1.0 - paper["hybrid/mpc"]
    h_ct = _get(ct, ("hybrid/mpc", "median"))
    h_rt = _get(rt, ("hybrid/mpc", "median"))
    claim = f"over {PAPER_CLAIMED_SAVING * 100:.0f}%"
    out += [
        "",
        f'The paper\'s conclusion says the hybrid "saves {claim} of the computation effort" of MPC; its own '
        f"times give {p['hybrid']:.2f} / {p['mpc']:.2f} = {paper['hybrid/mpc']:.3f}, a saving of "
        f"{_pct(paper_saving)} (NOTES 22), so the claim presumably counts something other than the whole "
        "execution time.",
    ]
    if h_ct is not None and h_rt is not None:
        verdict = "more than" if 1.0 - h_ct > PAPER_CLAIMED_SAVING else "less than"
        out[-1] += (
            f" Here the hybrid saves {_pct(1.0 - h_ct)} of the MPC's controller time ({verdict} the claimed "
            f"{PAPER_CLAIMED_SAVING * 100:.0f}%) and {_pct(1.0 - h_rt)} of its whole-run time; the physics "
            f"and the loop cost the same under every controller, which dilutes the whole-run saving."
        )
    mpc_ct = _get(ct, ("mpc/ctc-pd", "median"))
    if mpc_ct is not None:
        out += [
            "",
            f"MPC / CTC-PD: the paper's whole-run ratio is {paper['mpc/ctc-pd']:.3f}; here the MPC's controller "
            f"costs {_f(mpc_ct)} times CTC-PD's, because CTC-PD is a handful of vector operations "
            f"({_f(_get(bench, ('ctc_pd_step_us', 'median')))} us a step) while the MPC forms a QP every step and "
            f"hands it to the solver at {_get(bench, ('qp', 'mpc', 'qp_solves_per_run'))} of "
            f"{_get(bench, ('qp', 'mpc', 'steps_per_run'))} steps "
            f"({_f(_get(bench, ('mpc_step_us', 'median')))} us a step, of which the solver takes "
            f"{_pct(_get(bench, ('qp', 'mpc', 'share_of_controller_time')))}).",
        ]
    n = _numpy_blas_threads(bench)
    if n is not None and n > 1:
        out += [
            "",
            f"numpy's OpenBLAS ran with {n} threads. Where other processes load the cores, its worker threads "
            "compete with the loop, which shows as wall-clock time above thread CPU time (compare the two "
            "real-time-factor columns); `irp6 bench --blas-threads 1` measures with one.",
        ]
    return "\n".join(out) + "\n"


# --------------------------------------------------------------------------- CLI
def _cmd_bench(args: argparse.Namespace) -> int:
    from irp6_mj.io import write_json, write_text

    bench = run_bench(
        quick=args.quick,
        repeats=args.repeats,
        render=not args.no_render,
        blas_threads=args.blas_threads,
        progress=lambda msg: print(f"bench: {msg}", file=sys.stderr, flush=True),
    )
    table = bench_table(bench)
    write_json(args.json, bench)
    written = [str(args.json)]
    if args.table:
        write_text(args.table, table)
        written.append(str(args.table))
    if args.section:
        write_text(args.section, performance_markdown(bench))
        written.append(str(args.section))
    print(f"machine: {machine_line(bench)}")
    print(table, end="")
    print(f"wrote {', '.join(written)} ({bench['bench_wall_s']:.1f} s)")
    return 0


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    return value


def add_bench_command(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``irp6 bench`` to the CLI's sub-parsers (``argparse`` ``add_subparsers()`` result).

    Returns:
        The new sub-parser.
    """
    p = subparsers.add_parser(
        "bench",
        help="time the controllers, QP, dynamics terms, whole runs and rendering; write JSON and a table",
        description="Measure per-step controller time (CTC-PD, computed torque, MPC, hybrid), the MPC's QP solve, "
        "the dynamics terms, whole paper runs as real-time factors and rendering speed, on this machine, and "
        "record the performance targets as pass / fail.",
    )
    p.add_argument("--json", type=Path, default=Path("runs/bench.json"), help="output JSON (default runs/bench.json)")
    p.add_argument("--table", type=Path, default=Path("runs/bench.md"),
                   help="output markdown table (default runs/bench.md)")  # fmt: skip
    p.add_argument("--section", type=Path, default=None, help="also write the README Performance section here")
    p.add_argument("--quick", action="store_true", help="small sizes, 2 repeats: a smoke test, not a measurement")
    p.add_argument("--repeats", type=_positive_int, default=None, help="repeats (default 5, --quick 2)")
    p.add_argument("--blas-threads", type=_positive_int, default=None,
                   help="set numpy's OpenBLAS to this many threads for the bench (default: as found)")  # fmt: skip
    p.add_argument("--no-render", action="store_true", help="skip the rendering measurement (no OpenGL needed)")
    p.set_defaults(func=_cmd_bench)
    return p
