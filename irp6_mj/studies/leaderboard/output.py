"""A leaderboard's outputs, all rendered from its JSON document (and the per-run rows):
``leaderboard.json``, ``leaderboard.md`` (:func:`markdown`; its body, :func:`readme_section`,
is what the README shows), ``leaderboard.csv`` (one row per run) and the figures
(:mod:`~irp6_mj.studies.leaderboard.figure`)."""

from __future__ import annotations

import csv
import io
from pathlib import Path
from typing import Any

from irp6_mj.studies.leaderboard.scoring import CSV_COLUMNS


def _interval(s: dict[str, float]) -> str:
    return (
        f"{s['score']:.0f}" if s["lo"] == s["hi"] == s["score"] else f"{s['score']:.0f} ({s['lo']:.0f}-{s['hi']:.0f})"
    )


def _row_name(doc: dict[str, Any], row: str) -> str:
    aliases = doc["rows"][row]["aliases"]
    return f"{row} (= {', '.join(aliases)})" if aliases else row


def _cell(doc: dict[str, Any], cell: dict[str, Any]) -> str:
    tol = cell["tolerance"]
    return f"{_interval(cell)} / {'-' if tol is None else f'{tol:g}'}"


def ranked_table(doc: dict[str, Any], task: str) -> str:
    """Markdown table of ``task``'s ranked rows: rank, overall score (95 % interval), the
    rows it ties with, and per criterion ``score (interval) / tolerance``."""
    crits = list(doc["criteria"])
    head = [f"{doc['criteria'][c]['label']} [{doc['criteria'][c]['unit']}]" for c in crits]
    lines = ["| rank | controller/params | overall [%] | ties with | " + " | ".join(head) + " |",
             "|---:|---|---:|---|" + "---:|" * len(crits)]  # fmt: skip
    for r in doc["ranking"][task]:
        s = doc["scores"][task][r["name"]]
        lines.append(f"| {r['rank']} | {_row_name(doc, r['name'])} | {_interval(s['overall'])} | "
                     f"{', '.join(r['ties']) or '-'} | " + " | ".join(_cell(doc, s[c]) for c in crits) + " |")  # fmt: skip
    return "\n".join(lines)


_CLAUSE_VALUE = {"settled": ("settle_error_rad", "rad off the goal"), "limits": ("limit_violation_rad",
                 "rad outside the ranges"), "qp_fallback": ("qp_fallbacks", "QP fallbacks")}  # fmt: skip


def _verdict(n: dict[str, Any]) -> str:
    if n["success"]:
        return "passes"
    parts = []
    for clause in n["failed"]:
        key, what = _CLAUSE_VALUE.get(clause, ("status", ""))
        value = n["summary"].get(key)
        parts.append(f"{clause} ({n['summary']['status']})" if clause == "status" else
                     f"{clause} ({value:.3g} {what})" if value is not None else clause)  # fmt: skip
    return "fails: " + ", ".join(parts)


def nominal_table(doc: dict[str, Any]) -> str:
    """Markdown table: each row's nominal run on every task, passed or the clauses it failed."""
    tasks = list(doc["nominal"])
    lines = ["| controller/params | " + " | ".join(tasks) + " |", "|---|" + "---|" * len(tasks)]
    for row in doc["rows"]:
        lines.append(f"| {_row_name(doc, row)} | " + " | ".join(_verdict(doc["nominal"][t][row]) for t in tasks) + " |")
    return "\n".join(lines)


def tasks_table(doc: dict[str, Any]) -> str:
    """Markdown table of the tasks: arm, move time, duration, what each is."""
    lines = ["| task | arm | t_f [s] | duration [s] | scored | what |", "|---|---|---:|---:|---|---|"]
    for name, t in doc["leaderboard"]["tasks"].items():
        kind = "on its own (limit keeping)" if t["limit_keeping"] else "robustness"
        lines.append(f"| {name} | {t['arm']} | {t['t_f']:g} | {t['duration_s']:g} | {kind} | {t['description']} |")
    return "\n".join(lines)


def criteria_table(doc: dict[str, Any]) -> str:
    """Markdown table of the criteria: unit, nominal, the levels, seeds, what each perturbs."""
    lines = ["| criterion | unit | nominal | levels | seeds | perturbs |", "|---|---|---:|---|---|---|"]
    lb = doc["leaderboard"]
    seeds = f"{lb['seeds_per_random_level']} ({lb['seeds_per_mixed_level']} where they disagree)"
    for c, info in doc["criteria"].items():
        levels = ", ".join(f"{x:g}" for x in doc["levels"][c])
        lines.append(f"| {c} | {info['unit']} | {info['nominal']:g} | {levels} ({info['spacing']}) "
                     f"| {seeds if info['random'] else 1} | {info['description']} |")  # fmt: skip
    return "\n".join(lines)


def readme_section(doc: dict[str, Any], figure: str | None = "leaderboard.png", heading: str = "###") -> str:
    """The leaderboard as markdown: the rule, the nominal table, one ranked table per task,
    the intervals' method, the tasks and criteria, and ``figure`` (a path or URL, or None)
    with links to the per-task curves (``leaderboard-<task>.png`` in the same folder).

    This is the body of ``leaderboard.md`` and the README's leaderboard section.
    """
    lb, iv, fp = doc["leaderboard"], doc["interval"], doc["fingerprint"]
    widest = iv["widest_mid_range_half_width"]
    lines = [
        f"`irp6 leaderboard`: {len(doc['rows'])} distinct controllers ({len(lb['entries'])} entries, identical ones "
        f"merged by their results) on {len(lb['tasks'])} tasks; each criterion swept from its first level off "
        f"nominal to its maximum in {lb['levels_per_criterion']} levels, {lb['seeds_per_random_level']} seeds per "
        f"level where random, {lb['seeds_per_mixed_level']} at a level whose first runs disagree "
        f"({doc['unique_runs']} distinct runs). Made by irp6-mj {fp['version']}, source "
        f"{fp['source'][:12]}, model {fp['model'][:12]}.", "",
        f"**Success rule** (every run, every controller, every task): {doc['success_rule']}.", "",
        f"{heading} Nominal runs", "",
        "A row that fails a task's nominal run is not ranked on that task.", "", nominal_table(doc), "",
    ]  # fmt: skip
    for task, t in lb["tasks"].items():
        kind = "limit keeping, scored on its own" if t["limit_keeping"] else "robustness"
        table = ranked_table(doc, task) if doc["ranking"][task] else "No row passes this task's nominal run."
        lines += [f"{heading} Task `{task}` ({kind})", "", table, ""]
    lines += [
        f"Cells: the share of successful runs [%] over the levels off nominal (95 % interval) / the tolerance, the "
        f"first level at which a run failed (- : none up to the maximum); overall: the mean over criteria. "
        f"Intervals: percentile bootstrap, {iv['resamples']} resamples of the seeds within each level (seeded; "
        f"a criterion without a random draw has one run per level and no spread). Rank: 1 + the rows whose "
        f"interval lies wholly above; rows whose intervals overlap tie. Widest interval of a mid-range score "
        f"({iv['mid_range'][0]:g}-{iv['mid_range'][1]:g} %): overall +-{widest['overall']:g}, "
        f"one random criterion +-{widest['criterion']:g} points.", "",
        f"{heading} Tasks", "", tasks_table(doc), "", f"{heading} Criteria", "", criteria_table(doc),
    ]  # fmt: skip
    skipped = doc.get("not_applicable") or {}
    if skipped:
        lines += ["", f"Not applied on {lb.get('arm', 'this arm')}: "
                  + "; ".join(f"{c} ({why})" for c, why in skipped.items()) + "."]  # fmt: skip
    if figure:
        folder = figure.rsplit("/", 1)[0] + "/" if "/" in figure else ""
        curves = " · ".join(f"[{t}]({folder}leaderboard-{t}.png)" for t in lb["tasks"])
        lines += ["", f"![leaderboard: each row's overall score and interval per task]({figure})", "",
                  f"Success against level, per criterion and task: {curves}."]  # fmt: skip
    return "\n".join(lines)


def markdown(doc: dict[str, Any], figure: str | None = "leaderboard.png") -> str:
    """The whole ``leaderboard.md``."""
    return "# Robustness leaderboard\n\n" + readme_section(doc, figure, "##") + "\n"


def csv_text(rows: list[dict[str, Any]]) -> str:
    """``leaderboard.csv``: :data:`~irp6_mj.studies.leaderboard.scoring.CSV_COLUMNS`, one line per run
    (empty cells for a missing value)."""
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=CSV_COLUMNS, lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: "" if r[k] is None else r[k] for k in CSV_COLUMNS})
    return buf.getvalue()


def write_outputs(doc: dict[str, Any], rows: list[dict[str, Any]], out: str | Path) -> dict[str, Path]:
    """Write ``leaderboard.json``, ``.md``, ``.csv``, ``.png`` and one ``leaderboard-<task>.png``
    per task into ``out`` (each atomically)."""
    from irp6_mj.io import write_text
    from irp6_mj.studies.leaderboard.figure import curves_figure, summary_figure
    from irp6_mj.studies.robustness.output import write_json_strict

    out = Path(out)
    paths = {"json": out / "leaderboard.json", "table": out / "leaderboard.md", "csv": out / "leaderboard.csv",
             "figure": out / "leaderboard.png"}  # fmt: skip
    summary_figure(doc, paths["figure"])
    for task in doc["leaderboard"]["tasks"]:
        paths[f"figure-{task}"] = out / f"leaderboard-{task}.png"
        curves_figure(doc, task, paths[f"figure-{task}"])
    write_text(paths["csv"], csv_text(rows))
    write_text(paths["table"], markdown(doc))
    write_json_strict(paths["json"], doc)
    return paths
