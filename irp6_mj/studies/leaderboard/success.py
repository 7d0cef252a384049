"""The one success rule of a leaderboard run, the same for every controller and task.

A run succeeds when every clause holds:

* ``status``: the run ended ``ok`` (no divergence, and the controller raised no error);
* ``qp_fallback``: the controller never fell back from its QP (the leaderboard injects no
  QP failure, so a fallback is the controller's own);
* ``settled``: over the last :data:`SETTLE_WINDOW_S` of the run every joint lies within
  :data:`TOL_SETTLE_RAD` of its goal (``settle_error_rad``; every task's goal lies inside
  the arm's ranges);
* ``limits``: no joint leaves its range (Table 1 on the IRp-6) by more than
  :data:`TOL_LIMIT_RAD` at any time (``limit_violation_rad``; every task's start, goal and
  reference lie inside the ranges, so any violation is the controller's; a joint without
  a range cannot violate one).

:data:`SUCCESS_RULE` is this rule in one sentence, as ``leaderboard.md`` shows it.
"""

from __future__ import annotations

from typing import Any

TOL_SETTLE_RAD = 0.02
"""Largest distance of any joint from its goal over the settling window [rad]."""
TOL_LIMIT_RAD = 0.02
"""Largest Table 1 violation of any joint at any time [rad]."""
SETTLE_WINDOW_S = 0.5
"""The settling window: the run's last seconds [s]."""

CLAUSES = ("status", "qp_fallback", "settled", "limits")
"""The rule's clauses, in the order they are checked and named."""

SUCCESS_RULE = (
    f"the run ends with status ok (no divergence, no controller error) and no QP fallback, every joint stays "
    f"within {TOL_SETTLE_RAD:g} rad of its goal over the last {SETTLE_WINDOW_S:g} s (settled), and no joint "
    f"leaves its range (Table 1 on the IRp-6) by more than {TOL_LIMIT_RAD:g} rad at any time (limits)"
)


def judge(summary: dict[str, Any]) -> dict[str, Any]:
    """Apply the rule to a run summary (from :func:`irp6_mj.studies.leaderboard.tasks.summarise_run`).

    A missing (non-finite) error fails its clause.

    Returns:
        ``{"success": bool, "failed": [the clauses of :data:`CLAUSES` that failed, in order]}``.
    """

    def within(key: str, tol: float) -> bool:
        return summary.get(key) is not None and summary[key] <= tol

    failed = []
    if summary["status"] != "ok":
        failed.append("status")
    if summary["qp_fallbacks"] > 0:
        failed.append("qp_fallback")
    if not within("settle_error_rad", TOL_SETTLE_RAD):
        failed.append("settled")
    if not within("limit_violation_rad", TOL_LIMIT_RAD):
        failed.append("limits")
    return {"success": not failed, "failed": failed}
