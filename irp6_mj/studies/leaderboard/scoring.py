"""From the runs' summaries to the leaderboard's document: every run judged by the one rule,
identical entries merged, the nominal table, each task's scores with intervals and
tolerances, the ranking and its ties; and :func:`run_rows`, one row per run for the CSV.

* **Merging**: entries whose every run has the same summary (compared by value, so
  entries that differ in name or in a parameter that changes nothing) are one row, named
  after the first, its aliases listed.
* **Nominal**: each (task, row) has one nominal run, reported once; a row that fails it
  is listed with the clauses it failed and not ranked on that task.
* **Scores** (:mod:`~irp6_mj.studies.leaderboard.stats`): per task, row and criterion
  the share of successful runs over the levels off nominal, with its 95 % interval and
  its tolerance (the first level, in severity order, at which a run failed; ``None``:
  none failed); ``overall``, the mean over criteria, ranks the rows of the task.
"""

from __future__ import annotations

import json
from typing import Any

from irp6_mj.studies.leaderboard import records
from irp6_mj.studies.leaderboard.criteria import BY_NAME
from irp6_mj.studies.leaderboard.stats import CONFIDENCE, RESAMPLES, interval, rank
from irp6_mj.studies.leaderboard.success import CLAUSES, SUCCESS_RULE, judge

MID_RANGE = (25.0, 75.0)
"""Scores [%] counted as mid-range when reporting the widest interval."""


def merge_entries(points: list[dict[str, Any]], summaries: list[dict[str, Any]]) -> dict[str, list[str]]:
    """Rows of identical entries: row name (its first entry) -> the other entries (aliases).

    Two entries are identical when the summaries of their runs, point for point, are equal.
    """
    runs_of: dict[str, list[str]] = {}
    for p in points:
        runs_of.setdefault(p["entry"], []).append(json.dumps(summaries[p["run"]], sort_keys=True))
    rows: dict[str, list[str]] = {}
    first_of: dict[tuple[str, ...], str] = {}
    for entry, signature in runs_of.items():
        sig = tuple(signature)
        if sig in first_of:
            rows[first_of[sig]].append(entry)
        else:
            first_of[sig] = entry
            rows[entry] = []
    return rows


def _tolerance(levels: list[float], outcomes: list[list[bool]]) -> float | None:
    for level, flags in zip(levels, outcomes, strict=True):
        if not all(flags):
            return level
    return None


def _half_width(s: dict[str, float]) -> float:
    return round(max(s["hi"] - s["score"], s["score"] - s["lo"]), 1)


def document(spec: Any, runs: list[Any], points: list[dict[str, Any]], levels: dict[str, list[float]],
             summaries: list[dict[str, Any]]) -> dict[str, Any]:  # fmt: skip
    """The leaderboard's JSON document (deterministic: no timings).

    Args:
        spec: the validated :class:`~irp6_mj.studies.leaderboard.study.LeaderboardSpec`.
        runs: the distinct runs; ``summaries[i]`` is the summary of ``runs[i]``.
        points: from :func:`~irp6_mj.studies.leaderboard.study.plan`.
        levels: per criterion, its levels off nominal.
    """
    rows = merge_entries(points, summaries)
    crits = list(spec.criteria)
    verdict = [judge(s) for s in summaries]
    nominal: dict[str, dict[str, Any]] = {}
    flags: dict[tuple[str, str, str], list[list[bool]]] = {}
    for p in points:
        if p["entry"] not in rows:
            continue
        v = verdict[p["run"]]
        if p["criterion"] == "nominal":
            nominal.setdefault(p["task"], {})[p["entry"]] = {**v, "summary": summaries[p["run"]]}
            continue
        by_level = flags.setdefault((p["task"], p["entry"], p["criterion"]), [[] for _ in levels[p["criterion"]]])
        by_level[levels[p["criterion"]].index(p["level"])].append(v["success"])
    scores: dict[str, dict[str, Any]] = {}
    level_scores: dict[str, dict[str, dict[str, list[float]]]] = {}
    ranking: dict[str, list[dict[str, Any]]] = {}
    widest = {"criterion": 0.0, "overall": 0.0}
    for task in spec.tasks:
        t = task.name
        scores[t], level_scores[t] = {}, {c: {} for c in crits}
        for row in rows:
            if not nominal[t][row]["success"]:
                continue
            outcomes = {c: flags[(t, row, c)] for c in crits}
            cells: dict[str, Any] = {}
            for c in crits:
                cells[c] = {**interval({c: outcomes[c]}, f"{t}/{row}/{c}"),
                            "tolerance": _tolerance(levels[c], outcomes[c])}  # fmt: skip
                level_scores[t][c][row] = [round(100.0 * sum(f) / len(f), 1) for f in outcomes[c]]
                if MID_RANGE[0] <= cells[c]["score"] <= MID_RANGE[1] and BY_NAME[c].random:
                    widest["criterion"] = max(widest["criterion"], _half_width(cells[c]))
            cells["overall"] = interval(outcomes, f"{t}/{row}/overall")
            if MID_RANGE[0] <= cells["overall"]["score"] <= MID_RANGE[1]:
                widest["overall"] = max(widest["overall"], _half_width(cells["overall"]))
            scores[t][row] = cells
        ranking[t] = rank({row: s["overall"] for row, s in scores[t].items()})
    return {
        "leaderboard": spec.describe(),
        "fingerprint": records.fingerprint(),
        "success_rule": SUCCESS_RULE,
        "clauses": list(CLAUSES),
        "criteria": {c: BY_NAME[c].describe() for c in crits},
        "levels": levels,
        "rows": {row: {"aliases": aliases, **spec.describe()["entries"][row]} for row, aliases in rows.items()},
        "nominal": nominal,
        "scores": scores,
        "ranking": ranking,
        "level_scores": level_scores,
        "interval": {
            "confidence": CONFIDENCE,
            "resamples": RESAMPLES,
            "mid_range": list(MID_RANGE),
            "widest_mid_range_half_width": widest,
        },  # fmt: skip
        "unique_runs": len(runs),
        "points": len(points),
    }


CSV_COLUMNS = ("task", "arm", "criterion", "level", "seed", "entry", "row", "controller", "params", "outcome",
               "success", "status", "qp_fallbacks", "final_error_rad", "settle_error_rad", "limit_violation_rad",
               "rms_error_rad", "run")  # fmt: skip
"""The columns of ``leaderboard.csv``, one row per run point."""


def run_rows(doc: dict[str, Any], runs: list[Any], points: list[dict[str, Any]],
             summaries: list[dict[str, Any]]) -> list[dict[str, Any]]:  # fmt: skip
    """One row per (task, entry, criterion, level, seed) with :data:`CSV_COLUMNS`.

    ``row`` is the merged row the entry belongs to; ``outcome`` is ``success`` or the
    failed clauses joined by ``+``; ``level`` and ``seed`` are empty for the nominal run
    (and ``seed`` for a criterion without a random draw).
    """
    row_of = {e: row for row, info in doc["rows"].items() for e in (row, *info["aliases"])}
    entries = doc["leaderboard"]["entries"]
    out = []
    for p in points:
        s = summaries[p["run"]]
        v = judge(s)
        out.append({"task": p["task"], "arm": p["arm"], "criterion": p["criterion"], "level": p["level"],
                    "seed": p["seed"], "entry": p["entry"], "row": row_of[p["entry"]],
                    "controller": entries[p["entry"]]["controller"], "params": entries[p["entry"]]["params"],
                    "outcome": "success" if v["success"] else "+".join(v["failed"]), "success": v["success"],
                    **{k: s[k] for k in CSV_COLUMNS[11:17]}, "run": runs[p["run"]].key})  # fmt: skip
    return out
