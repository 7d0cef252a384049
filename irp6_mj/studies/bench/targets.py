"""The performance targets (:data:`TARGETS`), recorded as pass / fail, never asserted."""

from __future__ import annotations

import math
from typing import Any

from irp6_mj.studies.bench.stats import finite_median, finite_range, get_path

SET_ON_DYNAMICS_CALL_US = 5.73
"""One MuJoCo dynamics-terms call [us] (median) on the machine where the MPC's step targets
were set in absolute time (the bench reference of 2026-12-14, an Intel Xeon with 2 cores:
fixed-model step <= 50 us, successive-linearisation step <= 100 us): the yardstick that
turns them into ratios measured in one run."""

# The targets (issue 23): ratios to what the same run measures, so that they pass or fail
# alike on a faster or slower machine; the 1 ms deadline is the control period a robot's
# interface gives. (name, description, JSON path of the measured value, op, threshold, unit).
TARGETS: tuple[tuple[str, str, tuple[str, ...], str, float, str], ...] = (
    ("fixed_over_daqp", "fixed-model MPC's whole step / DAQP alone, warm, on the same QPs (medians, in lockstep)",
     ("target_ratios", "fixed_step_over_daqp_warm"), "<=", 1.0, "x"),
    ("successive_over_fixed", "successive-linearisation MPC step / fixed-model step (medians, in lockstep)",
     ("target_ratios", "successive_over_fixed"), "<=", 2.5, "x"),
    ("fixed_over_dynamics", "fixed-model MPC step / one MuJoCo dynamics-terms call (medians, in lockstep; 50 us "
     f"where that call takes {SET_ON_DYNAMICS_CALL_US:g} us)", ("target_ratios", "fixed_step_over_dynamics_call"), "<=",
     50.0 / SET_ON_DYNAMICS_CALL_US, "x"),
    ("successive_over_dynamics", "successive-linearisation MPC step / one MuJoCo dynamics-terms call (medians, in "
     f"lockstep; 100 us where that call takes {SET_ON_DYNAMICS_CALL_US:g} us)",
     ("target_ratios", "successive_step_over_dynamics_call"), "<=", 100.0 / SET_ON_DYNAMICS_CALL_US, "x"),
    ("hybrid_over_mpc", "hybrid controller time / MPC's (whole runs, in lockstep)",
     ("target_ratios", "hybrid_over_mpc_controller_time"), "<=", 0.5, "x"),
    ("step_p999", "every controller's step, p99.9 (worst of them)", ("target_ratios", "worst_step_p99.9_us"),
     "<", 1000.0, "us"),
    ("miss_run", "longest run of steps over 1 ms in a row, every controller", ("target_ratios", "longest_miss_run"),
     "<", 20, "steps"),
    ("mpc_qp_fallbacks", "MPC: every QP solved to tolerance (fallbacks)", ("qp_fallbacks",), "==", 0, ""),
    ("mpc_by_linearisation_fallbacks", "MPC, every linearisation: every QP solved (fallbacks)",
     ("mpc_step_us_by_linearisation", "fallbacks"), "==", 0, ""),
)  # fmt: skip
"""Each target: name, description, where its value sits in the bench JSON, comparison,
threshold, unit."""


def _positive(x: Any) -> bool:
    return isinstance(x, (int, float)) and math.isfinite(x) and x > 0


def target_ratios(bench: dict[str, Any]) -> dict[str, Any]:
    """The values the targets judge, from a bench JSON object's measurements (None where
    one is missing): the fixed-model MPC's step over DAQP warm's solve on the same QPs, the
    successive-linearisation step over the fixed one (each the median over the rounds of
    ``mpc_step_us_by_linearisation`` of the round's ratio of medians, its range over rounds
    beside; a bench without rounds: the ratio of the medians over every repeat), the
    hybrid's controller time over the MPC's (the median over the rounds of
    ``controller_time_ms_rounds`` of the round's ratio; without them, that of the repeats),
    the fixed and the successive step over one MuJoCo dynamics-terms call (per round, over
    the rounds' ``dynamics-call``; without them, over ``dynamics_terms_us``), the worst p99.9 and the longest run of deadline misses over every controller's step."""

    def div(a: Any, b: Any) -> float | None:
        return a / b if a is not None and b else None

    lin = bench.get("mpc_step_us_by_linearisation") or {}
    rounds = lin.get("rounds") or {}

    def per_round(a: str, b: str, whole: float | None, table: dict = rounds) -> tuple[float | None, list[float | None]]:
        xs, ys = table.get(a) or [], table.get(b) or []
        ok = len(xs) == len(ys)  # one median of each per round
        pairs = [x / y for x, y in zip(xs, ys, strict=False) if ok and _positive(x) and _positive(y)]
        return (finite_median(pairs), finite_range(pairs)) if pairs else (whole, [None, None])

    hybrid = per_round("hybrid", "mpc", bench.get("hybrid_over_mpc_controller_time"),
                       bench.get("controller_time_ms_rounds") or {})  # fmt: skip
    fixed = get_path(lin, ("initial", "median"))
    over_daqp = per_round("initial", "daqp-warm", div(fixed, get_path(bench, ("peers", "daqp-warm", "median"))))
    successive = per_round("predicted", "initial", div(get_path(lin, ("predicted", "median")), fixed))
    dyn = get_path(bench, ("dynamics_terms_us", "median"))
    fixed_dyn = per_round("initial", "dynamics-call", div(fixed, dyn))
    successive_dyn = per_round("predicted", "dynamics-call", div(get_path(lin, ("predicted", "median")), dyn))
    steps = [bench.get(k) for k in ("ctc_pd_step_us", "computed_torque_step_us", "mpc_step_us", "hybrid_step_us")]
    for key in ("mpc_step_us_by_linearisation", "hybrid_step_us_by_linearisation"):
        steps += [v for k, v in (bench.get(key) or {}).items() if isinstance(v, dict) and k != "rounds"]
    steps = [s for s in steps if s]
    p999 = [s.get("p99.9") for s in steps if s.get("p99.9") is not None]
    runs = [s.get("longest_miss_run") for s in steps if s.get("longest_miss_run") is not None]
    return {
        "fixed_step_over_daqp_warm": over_daqp[0],
        "fixed_step_over_daqp_warm_range": over_daqp[1],
        "successive_over_fixed": successive[0],
        "successive_over_fixed_range": successive[1],
        "fixed_step_over_dynamics_call": fixed_dyn[0],
        "fixed_step_over_dynamics_call_range": fixed_dyn[1],
        "successive_step_over_dynamics_call": successive_dyn[0],
        "successive_step_over_dynamics_call_range": successive_dyn[1],
        "hybrid_over_mpc_controller_time": hybrid[0],
        "hybrid_over_mpc_controller_time_range": hybrid[1],
        "worst_step_p99.9_us": max(p999) if p999 else None,
        "longest_miss_run": max(runs) if runs else None,
    }


def evaluate_targets(bench: dict[str, Any], *, judged: bool = True) -> dict[str, Any]:
    """Each target of :data:`TARGETS` with its measured value and pass / fail (None: not
    measured, or not ``judged``: a ``--quick`` bench is a smoke test, its sizes too small
    for a verdict). ``all_pass`` is None when nothing was judged."""
    ops = {"<=": lambda a, b: a <= b, ">=": lambda a, b: a >= b, "==": lambda a, b: a == b, "<": lambda a, b: a < b}
    out: dict[str, Any] = {}
    for name, desc, path, op, threshold, unit in TARGETS:
        value = get_path(bench, path)
        ok = None if value is None or not judged else bool(ops[op](value, threshold))
        out[name] = {"description": desc, "measured": value, "op": op, "threshold": threshold, "unit": unit,
                     "source": ".".join(path), "pass": ok}  # fmt: skip
    out["all_pass"] = all(t["pass"] for t in out.values() if isinstance(t, dict)) if judged else None
    return out
