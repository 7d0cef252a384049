"""``irp6 bench --robot``: the controllers timed on another arm, beside the IRp-6, in one run.

Every controller of :data:`~irp6_mj.studies.bench.settings.BENCH_CONTROLLERS` runs on the
arm's ``reach`` scenario (the runner's default for an arm that is not the IRp-6) with the
arm's default parameters (:func:`irp6_mj.control.defaults.default_parameters`), and the
fixed-model MPC (``mpc.linearisation = initial``) runs on the arm and on the IRp-6 (the
bench's ``paper`` scenario, the paper set) round-robin in the same repeats, so load falls
on both alike.

The target is the ratio of the two fixed-model steps' medians over the steps that solve a
QP (``qp_iterations > 0``): the MPC's dense parts (prediction, condensing, the QP) grow as
n^3, so a seven-joint arm's step may take at most :data:`ARM_STEP_RATIO_MAX` times the
IRp-6's six (judged for arms of up to :data:`ARM_TARGET_JOINTS` joints; recorded for any),
with no QP fallback on the arm. A step whose unconstrained optimum is feasible skips the
QP and costs little; the share of such steps depends on the move, not on n (the IRp-6's
``paper`` run solves a QP at every step, an arm's reach at fewer), so the all-steps
medians are recorded beside it but not judged, and so are the QPs' median iteration counts
(an active-set solver's iterations depend on how many limits the move touches). Each run
is built by :func:`irp6_mj.simulation.runner.run`, the step times its log's
``compute_time``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from irp6_mj.model.robots import Robot
from irp6_mj.studies.bench.settings import BENCH_CONTROLLERS, SCENARIO, STEP_KEY
from irp6_mj.studies.bench.stats import finite_median, finite_range, step_summary

ARM_STEP_RATIO_MAX = 1.6
"""Largest fixed-model MPC step on the arm over the IRp-6's, medians in one run [-]
((7/6)^3 = 1.59: the dense parts' n^3 growth from six joints to seven)."""
ARM_TARGET_JOINTS = 7
"""Arms of up to this many joints are judged against :data:`ARM_STEP_RATIO_MAX`."""
ARM_SCENARIO = "reach"
"""The arm's scenario the bench runs (:func:`irp6_mj.simulation.scenarios.scenarios_for`)."""
FIXED = {"mpc.linearisation": "initial"}
"""The fixed-model MPC: the model linearised once, at the start."""


def _timed(controller: str, scenario: Any, params: Any, robot: Robot | None) -> tuple[np.ndarray, np.ndarray, int, str]:
    """Step times [s], QP iterations per step, QP fallbacks and status of one run built as the runner builds it."""
    from irp6_mj.simulation.runner import run

    res = run(controller, scenario, params, robot=robot)
    return (np.asarray(res.log.compute_time, float), np.asarray(res.log.qp_iterations),
            int(res.metrics.get("qp_fallbacks") or 0), str(res.metrics.get("status")))  # fmt: skip


def measure_arm(robot: Robot, repeats: int, say: Callable[[str], None] | None = None,
                duration: float | None = None) -> dict[str, Any]:  # fmt: skip
    """Time every controller on ``robot`` and the fixed-model MPC on it and on the IRp-6.

    Args:
        robot: the arm (:func:`irp6_mj.model.robots.load_robot`).
        repeats: measured rounds (>= 1); one warm-up round before them.
        say: called with one line per round.
        duration: the runs' simulated time [s] (default the scenarios' own).

    Returns:
        The bench's ``arm`` section: ``robot``, ``joints``, ``scenario``, per controller
        its step summary [us] (``steps_us``) and status, ``fixed_mpc_step_us`` and
        ``irp6_fixed_mpc_step_us`` (summaries over every step), ``..._qp_step_us`` (over the
        steps that solve a QP), ``fixed_mpc_step_over_irp6`` (ratio of the latter's
        medians) with its ``spread`` over repeats, the share of steps that solve a QP and
        the QPs' median iterations, ``fallbacks`` (the arm's MPC runs,
        largest over repeats), ``judged`` (whether the ratio target applies).
    """
    from irp6_mj.control.defaults import default_parameters
    from irp6_mj.control.overrides import with_overrides
    from irp6_mj.control.sets import parameter_set
    from irp6_mj.simulation.scenarios import scenarios_for

    sc = scenarios_for(robot)[ARM_SCENARIO]
    irp6_sc = SCENARIO
    if duration is not None:
        from dataclasses import replace

        from irp6_mj.simulation.scenarios import get_scenario

        sc = replace(sc, duration=float(duration), t_f=min(sc.t_f, float(duration)))
        base = get_scenario(SCENARIO)
        irp6_sc = replace(base, duration=float(duration), t_f=min(base.t_f, float(duration)))
    params = default_parameters(robot)
    fixed = with_overrides(params, FIXED)
    irp6_fixed = with_overrides(parameter_set("paper"), FIXED)
    steps: dict[str, list[np.ndarray]] = {c: [] for c in (*BENCH_CONTROLLERS, "fixed", "irp6_fixed")}
    qp_steps: dict[str, list[np.ndarray]] = {"fixed": [], "irp6_fixed": []}
    iterations: dict[str, list[float]] = {"fixed": [], "irp6_fixed": []}
    status: dict[str, str] = {}
    fallbacks = 0
    for r in range(repeats + 1):
        if say is not None:
            say(f"{robot.name}: warm-up round" if r == 0 else f"{robot.name}: controller runs, repeat {r}/{repeats}")
        for c in BENCH_CONTROLLERS:
            t, _, fb, st = _timed(c, sc, params, robot)
            if r:
                steps[c].append(t)
                status[c] = st
                fallbacks = max(fallbacks, fb) if c == "mpc" else fallbacks
        for key, p, s, rb in (("fixed", fixed, sc, robot), ("irp6_fixed", irp6_fixed, irp6_sc, None)):
            t, it, fb, _ = _timed("mpc", s, p, rb)
            if r:
                steps[key].append(t)
                qp_steps[key].append(t[it > 0])
                iterations[key].append(float(np.median(it[it > 0])) if np.any(it > 0) else 0.0)
                fallbacks = max(fallbacks, fb) if key == "fixed" else fallbacks
    arm_med = [float(np.median(x)) if x.size else float("nan") for x in qp_steps["fixed"]]
    irp6_med = [float(np.median(x)) if x.size else float("nan") for x in qp_steps["irp6_fixed"]]
    a, b = finite_median(arm_med), finite_median(irp6_med)
    return {
        "robot": robot.name,
        "source": robot.source,
        "joints": robot.n,
        "joint_names": list(robot.limits.names),
        "scenario": sc.name,
        "steps_us": {STEP_KEY[c]: step_summary(steps[c]) for c in BENCH_CONTROLLERS},
        "status": status,
        "irp6_scenario": irp6_sc if isinstance(irp6_sc, str) else irp6_sc.name,
        "fixed_mpc_step_us": step_summary(steps["fixed"]),
        "irp6_fixed_mpc_step_us": step_summary(steps["irp6_fixed"]),
        "fixed_mpc_qp_step_us": step_summary(qp_steps["fixed"]),
        "irp6_fixed_mpc_qp_step_us": step_summary(qp_steps["irp6_fixed"]),
        "qp_steps_share": {
            k: float(np.mean([x.size / max(y.size, 1) for x, y in zip(qp_steps[k], steps[k], strict=True)]))
            for k in qp_steps
        },
        "qp_iterations_median": {k: finite_median(v) for k, v in iterations.items()},
        "fixed_mpc_step_over_irp6": a / b if a is not None and b else None,
        "spread": finite_range([x / y for x, y in zip(arm_med, irp6_med, strict=True) if y > 0]),
        "fallbacks": fallbacks,
        "judged": robot.n <= ARM_TARGET_JOINTS,
    }


def arm_targets(bench: dict[str, Any], *, judged: bool = True) -> dict[str, Any]:
    """The arm's targets (as :func:`~irp6_mj.studies.bench.targets.evaluate_targets` records
    them) from a bench's ``arm`` section: the fixed-model step ratio (judged for arms of up
    to :data:`ARM_TARGET_JOINTS` joints) and no QP fallback."""
    arm = bench.get("arm") or {}
    ratio, fb = arm.get("fixed_mpc_step_over_irp6"), arm.get("fallbacks")
    n = arm.get("joints")
    ok_ratio = None if ratio is None or not judged or not arm.get("judged") else bool(ratio <= ARM_STEP_RATIO_MAX)
    return {
        "arm_fixed_over_irp6": {
            "description": f"fixed-model MPC step on {arm.get('robot')} ({n} joints) / on the IRp-6 (6), medians "
            "over the steps that solve a QP, same run", "measured": ratio, "op": "<=", "threshold": ARM_STEP_RATIO_MAX, "unit": "x",
            "source": "arm.fixed_mpc_step_over_irp6", "pass": ok_ratio},
        "arm_mpc_fallbacks": {
            "description": f"MPC on {arm.get('robot')}: every QP solved to tolerance (fallbacks)", "measured": fb,
            "op": "==", "threshold": 0, "unit": "", "source": "arm.fallbacks",
            "pass": None if fb is None or not judged else fb == 0},
    }  # fmt: skip


def arm_lines(bench: dict[str, Any]) -> str:
    """The arm section as lines of text for the terminal and the bench's table (empty
    without one): each controller's median step and the fixed-model ratio."""
    arm = bench.get("arm")
    if not arm:
        return ""
    steps = arm["steps_us"]
    cells = ", ".join(f"{c} {steps[STEP_KEY[c]].get('median') or float('nan'):.1f}" for c in BENCH_CONTROLLERS)
    ratio = arm.get("fixed_mpc_step_over_irp6")
    fixed, irp6 = arm["fixed_mpc_qp_step_us"].get("median"), arm["irp6_fixed_mpc_qp_step_us"].get("median")
    share, its = arm["qp_steps_share"], arm["qp_iterations_median"]
    verdict = "" if not arm.get("judged") else f" (target <= {ARM_STEP_RATIO_MAX:g})"
    return (f"\n{arm['robot']} ({arm['joints']} joints, scenario {arm['scenario']}): median step [us]: {cells}\n"
            f"fixed-model MPC step with a QP: {arm['robot']} {_us(fixed)} us ({100 * share['fixed']:.0f} % of its "
            f"steps, {its['fixed']:g} iterations), IRp-6 on {arm['irp6_scenario']} {_us(irp6)} us "
            f"({100 * share['irp6_fixed']:.0f} %, {its['irp6_fixed']:g} iterations): ratio "
            f"{'n/a' if ratio is None else f'{ratio:.2f}'}{verdict}, {arm['fallbacks']} QP fallbacks\n")  # fmt: skip


def _us(x: float | None) -> str:
    return "n/a" if x is None else f"{x:.1f}"


def add_arm(bench: dict[str, Any], robot: Robot, *, say: Callable[[str], None] | None = None) -> None:
    """Measure ``robot`` (:func:`measure_arm`, the bench's repeats) into ``bench["arm"]`` and
    add its targets to ``bench["targets"]`` (judged unless the bench is ``--quick``)."""
    import time

    from irp6_mj.studies.bench.stats import json_safe

    settings = bench["settings"]
    t0 = time.perf_counter()
    bench["arm"] = json_safe(measure_arm(robot, int(settings["repeats"]), say))
    bench["bench_wall_s"] = bench.get("bench_wall_s", 0.0) + time.perf_counter() - t0
    judged = not settings["quick"]
    targets = bench["targets"]
    targets.update(arm_targets(bench, judged=judged))
    rows = [t for t in targets.values() if isinstance(t, dict)]
    # A target not judged (pass None: e.g. the ratio on an arm of more than seven joints) is recorded only.
    targets["all_pass"] = all(t["pass"] for t in rows if t["pass"] is not None) if judged else None
