"""One table across arms (``irp6 leaderboard --robots A,B,...``): which controller family is
robust on which robot.

Each arm has its own leaderboard (its own tasks, entries, records and document); this
module reads their documents only. A family (``ctc-pd``, ``computed-torque``, ``mpc``,
``hybrid``) is scored on an arm's robustness task by its best row there (the highest
overall score of the rows of that controller that pass the task at nominal, with its 95 %
interval), and on the limit-keeping task by whether any of its rows keeps the limits at
nominal. A family none of whose rows passes a task at nominal is shown as failing it, with
the clauses its rows failed.
"""

from __future__ import annotations

from typing import Any

FAMILIES = ("ctc-pd", "computed-torque", "mpc", "hybrid")
"""The controller families, in the table's row order."""


def _family_rows(doc: dict[str, Any], family: str) -> list[str]:
    return [row for row, r in doc["rows"].items() if r["controller"] == family]


def family_cell(doc: dict[str, Any], family: str, task: str) -> dict[str, Any]:
    """A family's result on ``task`` of one arm's document: ``{"row", "score", "lo", "hi"}``
    of its best ranked row, ``{"passes": bool}`` on a limit-keeping task, or
    ``{"fails": [clauses]}`` where none of its rows passes the task at nominal."""
    rows = _family_rows(doc, family)
    if not rows:
        return {"absent": True}
    nominal = doc["nominal"][task]
    passing = [r for r in rows if nominal[r]["success"]]
    limit_keeping = doc["leaderboard"]["tasks"][task]["limit_keeping"]
    if not passing:
        return {"fails": sorted({c for r in rows for c in nominal[r]["failed"]})}
    if limit_keeping:
        return {"passes": True, "row": passing[0]}
    best = max(passing, key=lambda r: (doc["scores"][task][r]["overall"]["score"], r))
    s = doc["scores"][task][best]["overall"]
    return {"row": best, "score": s["score"], "lo": s["lo"], "hi": s["hi"]}


def _text(cell: dict[str, Any]) -> str:
    if cell.get("absent"):
        return "-"
    if "fails" in cell:
        return f"fails at nominal ({', '.join(cell['fails'])})"
    if cell.get("passes"):
        return "keeps them"
    if cell["lo"] == cell["hi"] == cell["score"]:  # no spread: one run per level
        return f"{cell['score']:.0f}"
    return f"{cell['score']:.0f} ({cell['lo']:.0f}-{cell['hi']:.0f})"


def across_document(docs: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """The cross-arm document: per arm, its tasks, the criteria it was not perturbed by, and
    per family and task :func:`family_cell`."""
    out: dict[str, Any] = {"families": list(FAMILIES), "arms": {}}
    for arm, doc in docs.items():
        tasks = list(doc["leaderboard"]["tasks"])
        out["arms"][arm] = {
            "tasks": tasks,
            "criteria": list(doc["criteria"]),
            "not_applicable": doc.get("not_applicable", {}),
            "fingerprint": doc["fingerprint"],
            "cells": {f: {t: family_cell(doc, f, t) for t in tasks} for f in FAMILIES},
        }
    return out


def across_markdown(across: dict[str, Any]) -> str:
    """Markdown: one table per task (each robustness task, then limit keeping), a row per
    family and a column per arm ("no such task" where an arm has none, e.g. limit keeping on
    an arm without ranges), and the criteria each arm could not be perturbed by."""
    arms = list(across["arms"])
    tasks = list(dict.fromkeys(t for a in arms for t in across["arms"][a]["tasks"]))
    lines = ["# Leaderboard across arms", "",
             "Overall robustness score [%] of each controller family's best row on each arm (95 % interval); "
             "a family whose rows all fail a task at nominal is not ranked there. Each arm's own leaderboard "
             "(its criteria, levels, rows and ties) is in its folder.", ""]  # fmt: skip
    for task in tasks:
        lines += [f"## {task}", "", "| family | " + " | ".join(arms) + " |", "|---|" + "---|" * len(arms)]
        for f in across["families"]:
            cells = [_text(across["arms"][a]["cells"][f][task]) if task in across["arms"][a]["tasks"]
                     else "no such task" for a in arms]  # fmt: skip
            lines.append(f"| {f} | " + " | ".join(cells) + " |")
        lines.append("")
    notes = [(a, c, why) for a in arms for c, why in across["arms"][a]["not_applicable"].items()]
    if notes:
        lines += ["Criteria not applied:", ""] + [f"* {a}: {c}: {why}" for a, c, why in notes] + [""]
    return "\n".join(lines)
