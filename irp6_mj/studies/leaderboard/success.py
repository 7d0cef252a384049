"""The success rule of one leaderboard run, and the scores (shares of successful runs).

A run succeeds when all of these hold (the same rule for every controller):

* ``status`` is ``ok`` (no divergence, and the controller raised no error);
* no QP fallback (``qp_fallbacks`` = 0; the leaderboard injects no QP failures);
* final error: every joint ends within :data:`TOL_FINAL_RAD` of its goal, or of its goal
  clipped to Table 1 (where the goal lies outside Table 1, as q_g(3) of the ``paper``
  scenario, a controller may honour either the goal or the limit: the paper's CTC-PD
  follows q_d, its MPC keeps the limit);
* limits: no joint violates Table 1 by more than :data:`TOL_LIMIT_RAD` beyond the
  reference's own violation at the same time (``limit_excess_rad``, the robustness
  study's limit excess: a reference that leaves Table 1, as the paper's start pose and
  goal do, is no fault of the controller that follows it).

The *tracking* rule drops the limit clause: it scores how robustly a controller reaches
where it aims, whether or not it keeps Table 1.
"""

from __future__ import annotations

from typing import Any

import numpy as np

TOL_FINAL_RAD = 0.02
"""Largest final error of any joint for a successful run [rad]."""
TOL_LIMIT_RAD = 0.02
"""Largest Table 1 violation beyond the reference's own, of any joint at any time, for a
successful run [rad]."""

SUCCESS_RULE = (
    f"status ok, no QP fallback, every joint's final error to its goal or to the goal clipped to Table 1 "
    f"<= {TOL_FINAL_RAD:g} rad, and no joint outside Table 1 by more than {TOL_LIMIT_RAD:g} rad beyond the "
    "reference's own violation"
)
TRACKING_RULE = (
    f"status ok, no QP fallback, every joint's final error to its goal or to the goal clipped to Table 1 "
    f"<= {TOL_FINAL_RAD:g} rad (no limit clause)"
)


def judge(summary: dict[str, Any]) -> dict[str, Any]:
    """Apply both rules to a run summary (from :func:`irp6_mj.studies.leaderboard.tasks.summarise_run`).

    Returns:
        ``{"success": bool, "tracking_success": bool, "failed": [clauses that failed]}``.
    """

    def within(key: str, tol: float) -> bool:  # a missing (non-finite) value fails
        return summary.get(key) is not None and summary[key] <= tol

    failed = []
    if summary["status"] != "ok":
        failed.append("status")
    if summary["qp_fallbacks"] > 0:
        failed.append("qp_fallback")
    reached = within("final_error_rad", TOL_FINAL_RAD) or within("final_error_unclipped_rad", TOL_FINAL_RAD)
    if not reached:
        failed.append("final_error")
    if not within("limit_excess_rad", TOL_LIMIT_RAD):
        failed.append("limits")
    base = summary["status"] == "ok" and summary["qp_fallbacks"] == 0
    tracking = base and reached
    return {"success": not failed, "tracking_success": bool(tracking), "failed": failed}


def percent(flags: list[bool]) -> float:
    """Share of true flags [%] (0 for no flags), rounded to 0.01 %."""
    return round(100.0 * float(np.mean(flags)), 2) if flags else 0.0


def scores(
    points: list[dict[str, Any]], criteria: tuple[str, ...], key: str = "success"
) -> dict[str, dict[str, float]]:
    """Per entry and criterion the share of successful points [%], and ``overall``, their mean.

    Args:
        points: one dict per (entry, criterion, level, seed) with ``entry``, ``criterion`` and ``key``.
        criteria: the criteria, in column order.
        key: ``"success"`` or ``"tracking_success"``.
    """
    out: dict[str, dict[str, float]] = {}
    for entry in dict.fromkeys(p["entry"] for p in points):
        row = {c: percent([p[key] for p in points if p["entry"] == entry and p["criterion"] == c]) for c in criteria}
        row["overall"] = round(float(np.mean([row[c] for c in criteria])), 2)
        out[entry] = row
    return out


def level_shares(points: list[dict[str, Any]], key: str = "success") -> dict[str, dict[str, list[float]]]:
    """Per criterion and entry the share of successful points [%] at each level (levels ascending in sweep order)."""
    out: dict[str, dict[str, list[float]]] = {}
    for p in points:
        out.setdefault(p["criterion"], {}).setdefault(p["entry"], {}).setdefault(p["level"], []).append(p[key])
    return {c: {e: [percent(v) for v in by_level.values()] for e, by_level in es.items()} for c, es in out.items()}
