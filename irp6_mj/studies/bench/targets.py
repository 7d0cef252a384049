"""The performance targets (:data:`TARGETS`), recorded as pass / fail, never asserted."""

from __future__ import annotations

from typing import Any

from irp6_mj.studies.bench.stats import get_path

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
    ("mpc_initial_median", "MPC step, fixed model, exact soft limits, median",
     ("mpc_step_us_by_linearisation", "initial", "median"), "<=", 50.0, "us"),
    ("mpc_initial_p99", "MPC step, fixed model, exact soft limits, p99",
     ("mpc_step_us_by_linearisation", "initial", "p99"), "<=", 1000.0, "us"),
    ("mpc_predicted_median", "MPC step, successive linearisation, median",
     ("mpc_step_us_by_linearisation", "predicted", "median"), "<=", 100.0, "us"),
    ("mpc_predicted_p99", "MPC step, successive linearisation, p99",
     ("mpc_step_us_by_linearisation", "predicted", "p99"), "<=", 1000.0, "us"),
    ("mpc_by_linearisation_fallbacks", "MPC, every linearisation: every QP solved (fallbacks)",
     ("mpc_step_us_by_linearisation", "fallbacks"), "==", 0, ""),
)  # fmt: skip
"""Each target: name, description, where its value sits in the bench JSON, comparison,
threshold, unit."""


def evaluate_targets(bench: dict[str, Any], *, judged: bool = True) -> dict[str, Any]:
    """Each target of :data:`TARGETS` with its measured value and pass / fail (None: not
    measured, or not ``judged``: a ``--quick`` bench is a smoke test, its sizes too small
    for a verdict). ``all_pass`` is None when nothing was judged."""
    ops = {"<=": lambda a, b: a <= b, ">=": lambda a, b: a >= b, "==": lambda a, b: a == b}
    out: dict[str, Any] = {}
    for name, desc, path, op, threshold, unit in TARGETS:
        value = get_path(bench, path)
        ok = None if value is None or not judged else bool(ops[op](value, threshold))
        out[name] = {"description": desc, "measured": value, "op": op, "threshold": threshold, "unit": unit,
                     "source": ".".join(path), "pass": ok}  # fmt: skip
    out["all_pass"] = all(t["pass"] for t in out.values() if isinstance(t, dict)) if judged else None
    return out
