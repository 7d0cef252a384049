"""One bench: :func:`run_bench` measures everything listed in :mod:`irp6_mj.studies.bench` and
returns the bench JSON object."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

from irp6_mj.errors import ParameterError
from irp6_mj.model.robots import Robot
from irp6_mj.studies.bench.arm import add_arm
from irp6_mj.studies.bench.heap import frozen_heap
from irp6_mj.studies.bench.machine import limit_blas_threads, load_average, machine_info
from irp6_mj.studies.bench.settings import (
    BENCH_CONTROLLERS,
    FULL,
    QUICK,
    RENDER_SIZE,
    SCENARIO,
    STEP_KEY,
)
from irp6_mj.studies.bench.stats import finite_median, finite_range, json_number, json_safe, step_summary
from irp6_mj.studies.bench.targets import evaluate_targets, target_ratios
from irp6_mj.studies.bench.timing import (
    by_linearisation,
    dynamics_states,
    lockstep_rounds,
    lockstep_totals,
    qp_run,
    time_calls,
    timed_run,
)


def run_bench(
    *,
    quick: bool = False,
    repeats: int | None = None,
    render: bool = True,
    blas_threads: int | None = None,
    progress: Callable[[str], None] | None = None,
    robot: Robot | None = None,
) -> dict[str, Any]:
    """Measure everything listed in :mod:`irp6_mj.studies.bench` and return the bench JSON object.

    Args:
        quick: small sizes (:data:`QUICK`), a smoke test; default :data:`FULL`.
        repeats: override the number of repeats (>= 1).
        render: include the rendering measurement (needs an OpenGL context).
        blas_threads: run with numpy's (and SciPy's) OpenBLAS set to this many threads
            (default: as found, recorded in ``machine.blas``).
        progress: called with one line per stage (e.g. ``print``).
        robot: also time the controllers on this arm beside the IRp-6
            (:func:`~irp6_mj.studies.bench.arm.add_arm`, the ``arm`` section and its targets).

    Raises:
        ParameterError: if ``repeats`` or ``blas_threads`` is not a positive integer.
    """
    for name, value in (("repeats", repeats), ("blas_threads", blas_threads)):
        if value is not None and (isinstance(value, bool) or not isinstance(value, int) or value < 1):
            raise ParameterError(f"{name} must be a positive integer, got {value!r}")
    with limit_blas_threads(blas_threads), frozen_heap():
        out = _measure(quick=quick, repeats=repeats, render=render, progress=progress)
        if robot is not None:
            add_arm(out, robot, say=progress)
    out["settings"]["blas_threads"] = blas_threads
    return out


def _fixed_model_qps(plant: Any, params: Any, sizes: dict[str, Any]) -> list[Any]:
    """The hard QP of every step of the fixed-model MPC's run (the first ``peer_steps``)."""
    from irp6_mj.control.overrides import with_overrides
    from irp6_mj.studies.bench.peers import capture_qps

    fixed = with_overrides(params, {"mpc.linearisation": "initial", "mpc.soft_limits": "exact"})
    return capture_qps(plant, fixed, SCENARIO, steps=sizes["peer_steps"])


def _yardsticks_and_peers(plant: Any, qps: list[Any], sizes: dict[str, Any], R: int,
                          say: Callable[[str], None]) -> dict[str, Any]:  # fmt: skip
    """The yardsticks of :mod:`~irp6_mj.studies.bench.yardsticks` and the peers of
    :mod:`~irp6_mj.studies.bench.peers` on ``qps``, the fixed-model MPC's run's."""
    from irp6_mj.studies.bench.peers import time_peers
    from irp6_mj.studies.bench.yardsticks import step_sizes, time_yardsticks

    say("yardsticks and peers on the fixed-model MPC's QPs")
    ys = [time_yardsticks(plant, qps[0], sizes["yardstick_calls"]) for _ in range(R)]
    peers = time_peers(qps, min(R, sizes["peer_repeats"]), sizes["peer_budget_s"], sizes["peer_max_iter"])
    return {
        "yardsticks_us": {k: step_summary([y[k] for y in ys]) for k in ys[0]},
        "mpc_sizes": step_sizes(qps[0]),
        "peer_qps": len(qps),
        "peers": {p: {**step_summary(v["times"]), "setup_ms": finite_median([1e3 * x for x in v["setup_s"]]),
                      "qps_reached": v["qps"], "failed": v["failed"], "disagree": v["disagree"]}
                  for p, v in peers["peers"].items()},
        "peers_skipped": peers["skipped"],
    }  # fmt: skip


def _measure(
    *, quick: bool, repeats: int | None, render: bool, progress: Callable[[str], None] | None
) -> dict[str, Any]:
    from irp6_mj.control.sets import parameter_set
    from irp6_mj.model.dynamics import MujocoDynamics
    from irp6_mj.model.mjcf import load_model
    from irp6_mj.model.rne import AnalyticDynamics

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
            res = timed_run(c, plant, params, sizes["duration_s"])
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
        out[STEP_KEY[c]] = step_summary(steps[c])

    # ---- QP solve alone (separate, instrumented runs).
    say("QP solve timing")
    qp: dict[str, dict[str, Any]] = {}
    for c in ("mpc", "hybrid"):
        calls: list[np.ndarray] = []
        per_step: list[np.ndarray] = []
        share: list[float] = []
        info: dict[str, Any] = {}
        for _ in range(R):
            info = qp_run(c, plant, params)
            calls.append(info["calls"])
            per_step.append(info["per_step"])
            if info["controller_total_s"] > 0:
                share.append(info["qp_total_s"] / info["controller_total_s"])
        summary = step_summary(calls) if info.get("wrapped") else {"median": None, "p99": None}
        qp[c] = {
            "solve_us": summary,
            "per_solved_step_us": step_summary(per_step) if info.get("wrapped") else None,
            "backend_calls_per_run": int(calls[-1].size) if calls else 0,
            "qp_solves_per_run": info.get("solves"),
            "qp_skipped_per_run": info.get("skipped"),
            "steps_per_run": info.get("steps"),
            "row_set_qps_built_per_run": info.get("row_sets"),
            "share_of_controller_time": finite_median(share),
            "timed": bool(info.get("wrapped")),
        }
    out["qp_solve_us"] = {k: qp["mpc"]["solve_us"].get(k) for k in ("median", "p99", "max", "samples", "spread")}
    out["qp"] = qp

    # ---- the MPC's step under each linearisation (mpc and the hybrid's wrist MPC).
    say("MPC step by linearisation, and the linearisations and DAQP in lockstep")
    qps = _fixed_model_qps(plant, params, sizes)
    out["mpc_step_us_by_linearisation"] = by_linearisation("mpc", plant, params, R, sizes["duration_s"])
    out["mpc_step_us_by_linearisation"]["rounds"] = lockstep_rounds(plant, params, R, sizes["duration_s"], qps)
    out["hybrid_step_us_by_linearisation"] = by_linearisation("hybrid", plant, params, R, sizes["duration_s"])
    say("MPC and hybrid controller time in lockstep")
    out["controller_time_ms_rounds"] = lockstep_totals(("mpc", "hybrid"), plant, params, R, sizes["duration_s"])

    # ---- dynamics terms, one call each.
    say("dynamics terms timing")
    states = dynamics_states()
    mj_dyn = MujocoDynamics(plant, validate=False)
    an_dyn = AnalyticDynamics()
    time_calls(mj_dyn, states, 200)  # warm-up
    time_calls(an_dyn, states, 3)
    mj_t = [time_calls(mj_dyn, states, sizes["dynamics_calls"]) for _ in range(R)]
    an_t = [time_calls(an_dyn, states, sizes["rne_calls"]) for _ in range(R)]
    out["dynamics_terms_us"] = step_summary(mj_t)
    out["analytic_rne_us"] = step_summary(an_t)
    out.update(_yardsticks_and_peers(plant, qps, sizes, R, say))

    # ---- whole runs as real-time factors.
    rtf = {c: finite_median([duration / w for w in loop_wall[c]]) for c in BENCH_CONTROLLERS}
    out["realtime_factor"] = rtf
    out["realtime_factor_cpu"] = {
        c: finite_median([duration / w for w in loop_cpu[c] if w > 0]) for c in BENCH_CONTROLLERS
    }
    out["realtime_factor_best"] = {c: max(duration / w for w in loop_wall[c]) for c in BENCH_CONTROLLERS}
    out["realtime_factor_end_to_end"] = {
        c: finite_median([duration / w for w in e2e_wall[c]]) for c in BENCH_CONTROLLERS
    }
    out["run_wall_ms"] = {c: finite_median([w * 1e3 for w in loop_wall[c]]) for c in BENCH_CONTROLLERS}
    out["controller_time_total_ms"] = {c: finite_median([w * 1e3 for w in ctrl_total[c]]) for c in BENCH_CONTROLLERS}
    out["setup_ms"] = {c: finite_median([(e - w) * 1e3 for e, w in zip(e2e_wall[c], loop_wall[c], strict=True)])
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
        from irp6_mj.studies.bench.render_speed import render_fps

        say("rendering")
        w, h = RENDER_SIZE
        try:
            for _ in range(1 if quick else R):
                fps.append(render_fps(plant, w, h, n=sizes["render_frames"]))
            out["render_fps"] = finite_median(fps)
        except RenderError as exc:
            out["render_error"] = str(exc)
    else:
        out["render_error"] = "skipped (--no-render)"

    # ---- QP statistics of the MPC (deterministic run to run) and ratios.
    mpc_m = last["mpc"]
    it = mpc_m.get("qp_iterations") or {}
    out["qp_iterations"] = {"median": json_number(it.get("median")), "max": json_number(it.get("max"))}
    out["qp_solved_steps"] = mpc_m.get("qp_solved_steps")
    out["qp_fallbacks"] = fallbacks["mpc"]
    out["qp_solver"] = mpc_m.get("qp_solver")
    hyb_m = last["hybrid"]
    hit = hyb_m.get("qp_iterations") or {}
    out["hybrid_qp"] = {"iterations": {"median": json_number(hit.get("median")), "max": json_number(hit.get("max"))},
                        "solved_steps": hyb_m.get("qp_solved_steps"), "fallbacks": fallbacks["hybrid"],
                        "solver": hyb_m.get("qp_solver")}  # fmt: skip

    def ratio(table: dict[str, list[float]], a: str, b: str) -> tuple[float | None, list[float | None]]:
        ma, mb = finite_median(table[a]), finite_median(table[b])
        per = [x / y for x, y in zip(table[a], table[b], strict=True) if y > 0]
        return (ma / mb if ma is not None and mb else None), finite_range(per)

    ratios: dict[str, dict[str, Any]] = {"controller_time": {}, "run_time": {}}
    for kind, table in (("controller_time", ctrl_total), ("run_time", loop_wall)):
        for a, b in (("mpc", "ctc-pd"), ("hybrid", "mpc"), ("hybrid", "ctc-pd")):
            value, spread = ratio(table, a, b)
            ratios[kind][f"{a}/{b}"] = {"median": value, "spread": spread}
    out["ratios"] = ratios
    out["hybrid_over_mpc_controller_time"] = ratios["controller_time"]["hybrid/mpc"]["median"]
    out["hybrid_over_mpc_run_time"] = ratios["run_time"]["hybrid/mpc"]["median"]

    out["spread"] = {
        "realtime_factor": {c: finite_range([duration / w for w in loop_wall[c]]) for c in BENCH_CONTROLLERS},
        "realtime_factor_cpu": {
            c: finite_range([duration / w for w in loop_cpu[c] if w > 0]) for c in BENCH_CONTROLLERS
        },
        "run_wall_ms": {c: finite_range([w * 1e3 for w in loop_wall[c]]) for c in BENCH_CONTROLLERS},
        "controller_time_total_ms": {c: finite_range([w * 1e3 for w in ctrl_total[c]]) for c in BENCH_CONTROLLERS},
        "render_fps": finite_range(fps),
        "hybrid_over_mpc_controller_time": ratios["controller_time"]["hybrid/mpc"]["spread"],
    }
    out["target_ratios"] = target_ratios(out)
    out["targets"] = evaluate_targets(out, judged=not quick)
    machine["load_average_end"] = load_average()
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
    return json_safe(out)
