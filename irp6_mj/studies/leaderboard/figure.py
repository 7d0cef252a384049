"""The leaderboard's figures, drawn from its JSON document.

* :func:`summary_figure` (``leaderboard.png``, the README's): one panel per task, each
  row's overall score as a dot with its 95 % interval as a bar, so ties show as
  overlapping bars; a row that fails the task at nominal is written out, not drawn.
* :func:`curves_figure` (``leaderboard-<task>.png``): one panel per criterion, the share
  of successful runs at each level, one curve per (merged) row.

Rows are told apart by family and variant, not by twelve colours: each controller
family has its colour, each variant (parameter set, MPC linearisation) its line style
and marker, and identical entries are one curve (their row names the aliases).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

FAMILY_COLOURS = {"ctc-pd": "#1f77b4", "computed-torque": "#2ca02c", "mpc": "#d62728", "hybrid": "#9467bd"}
"""Colour of each controller family."""
CURVE_OFFSET = 1.5
"""Vertical shift between successive rows' curves [points], so equal curves stay visible."""
_STYLES = (("-", "o"), ("--", "s"), (":", "^"), ("-.", "D"), ((0, (5, 1, 1, 1)), "v"))


def row_styles(doc: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """Per row: ``color`` (its family's), ``linestyle`` and ``marker`` (its place in the family)."""
    out, seen = {}, {}
    for row, info in doc["rows"].items():
        family = info["controller"]
        k = seen.get(family, 0)
        seen[family] = k + 1
        ls, marker = _STYLES[k % len(_STYLES)]
        out[row] = {"color": FAMILY_COLOURS.get(family, "0.3"), "linestyle": ls, "marker": marker}
    return out


def family_order(doc: dict[str, Any]) -> list[str]:
    """The rows grouped by family (in :data:`FAMILY_COLOURS` order), each group in entry order."""
    families = list(FAMILY_COLOURS)
    rows = list(doc["rows"])

    def key(row: str) -> tuple[int, int]:
        family = doc["rows"][row]["controller"]
        return (families.index(family) if family in families else len(families), rows.index(row))

    return sorted(rows, key=key)


def _label(doc: dict[str, Any], row: str, sep: str = " ") -> str:
    aliases = doc["rows"][row]["aliases"]
    return f"{row}{sep}(= {', '.join(aliases)})" if aliases else row


def _new_figure(size: tuple[float, float]):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=size, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _save(fig: Any, path: str | Path) -> None:
    from irp6_mj.io import atomic_path

    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=100, format="png")


def summary_figure(doc: dict[str, Any], path: str | Path) -> None:
    """Each task's overall scores with 95 % intervals, one line per row (see the module)."""
    tasks, rows = list(doc["leaderboard"]["tasks"]), family_order(doc)
    styles = row_styles(doc)
    fig = _new_figure((4.2 * len(tasks) + 2.6, 0.55 * len(rows) + 1.6))
    axes = fig.subplots(1, len(tasks), sharey=True, squeeze=False)[0]
    y = np.arange(len(rows))[::-1]
    for ax, task in zip(axes, tasks, strict=True):
        for yi, row in zip(y, rows, strict=True):
            s = doc["scores"][task].get(row)
            st = styles[row]
            if s is None:
                n = doc["nominal"][task][row]
                ax.text(2, yi, "fails nominal: " + ", ".join(n["failed"]), va="center", fontsize=9, color=st["color"])
                continue
            o = s["overall"]
            ax.plot([o["lo"], o["hi"]], [yi, yi], color=st["color"], ls=st["linestyle"], lw=2.5)
            ax.plot([o["score"]], [yi], marker=st["marker"], color=st["color"], ms=8, ls="none")
        kind = " (limit keeping)" if doc["leaderboard"]["tasks"][task]["limit_keeping"] else ""
        ax.set_title(f"{task}{kind}", fontsize=11)
        ax.set_xlim(0, 100)
        ax.set_ylim(-0.6, len(rows) - 0.4)
        ax.set_xlabel("overall: successful runs [%]", fontsize=10)
        ax.grid(True, axis="x", alpha=0.3)
        ax.tick_params(labelsize=9)
    axes[0].set_yticks(y, [_label(doc, r, "\n") for r in rows], fontsize=9)
    fig.suptitle("Robustness leaderboard: overall score and 95 % interval (overlapping bars tie)", fontsize=11)
    _save(fig, path)


def curves_figure(doc: dict[str, Any], task: str, path: str | Path) -> None:
    """Share of successful runs against level, one panel per criterion, for ``task``."""
    crits = list(doc["criteria"])
    styles = row_styles(doc)
    ncol = min(5, len(crits))
    nrow = int(np.ceil(len(crits) / ncol))
    fig = _new_figure((3.3 * ncol, 2.9 * nrow + 1.2))
    axes = fig.subplots(nrow, ncol, squeeze=False).ravel()
    ranked = [row for row in family_order(doc) if row in doc["scores"][task]]
    offset = {row: CURVE_OFFSET * (i - (len(ranked) - 1) / 2) for i, row in enumerate(ranked)}
    for a, c in zip(axes, crits, strict=False):
        info, x = doc["criteria"][c], np.array(doc["levels"][c], float)
        for row in ranked:
            shares, st = doc["level_scores"][task][c][row], styles[row]
            a.plot(x, np.asarray(shares) + offset[row], color=st["color"], ls=st["linestyle"], marker=st["marker"],
                   ms=4, lw=1.5, label=_label(doc, row), alpha=0.85)  # fmt: skip
        if info["spacing"] == "log":
            from matplotlib.ticker import FormatStrFormatter, NullFormatter

            a.set_xscale("log")
            a.xaxis.set_major_formatter(FormatStrFormatter("%g"))
            a.xaxis.set_minor_formatter(NullFormatter())
        if info["max"] < info["first"]:
            a.invert_xaxis()  # severity grows to the right
        a.set_xlabel(f"{info['label']} [{info['unit']}]", fontsize=10)
        a.set_ylim(-8, 108)
        a.grid(True, alpha=0.3)
        a.tick_params(labelsize=8)
    for a in axes[len(crits) :]:
        a.set_visible(False)
    for a in axes[::ncol]:
        a.set_ylabel("successful runs [%]", fontsize=10)
    handles, labels = axes[0].get_legend_handles_labels()
    if handles:
        fig.legend(handles, labels, loc="outside lower center", ncol=min(4, len(labels)), fontsize=9)
    spread = CURVE_OFFSET * (len(ranked) - 1) / 2
    fig.suptitle(f"Task {task}: success against level, rows that pass its nominal run (curves shifted by up to "
                 f"+-{spread:.1f} points so that equal ones stay visible)", fontsize=11)  # fmt: skip
    _save(fig, path)
