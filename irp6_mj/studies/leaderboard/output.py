"""A leaderboard's outputs, all rendered from its JSON document: the ranked markdown
table, the figure (heat map and success against level) and ``leaderboard.json``."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np


def _header(doc: dict[str, Any], c: str) -> str:
    info = doc["criteria"][c]
    return f"{info['label']} [%] (to {info['max']:g} {info['unit']})"


def ranked_table(doc: dict[str, Any], key: str = "scores") -> str:
    """Markdown table of ``doc[key]`` (``scores`` or ``tracking_scores``), best overall first.

    Cells are the share of successful runs [%]; each criterion's header names its maximum.
    """
    crits = list(doc["criteria"])
    table = doc[key]
    order = sorted(table, key=lambda e: (-table[e]["overall"], list(table).index(e)))
    lines = ["| rank | controller/params | overall [%] | " + " | ".join(_header(doc, c) for c in crits) + " |",
             "|---:|---|---:|" + "---:|" * len(crits)]  # fmt: skip
    for i, e in enumerate(order, 1):
        row = table[e]
        lines.append(f"| {i} | {e} | {row['overall']:.1f} | " + " | ".join(f"{row[c]:.0f}" for c in crits) + " |")
    return "\n".join(lines)


def criteria_table(doc: dict[str, Any]) -> str:
    """Markdown table of the criteria: unit, nominal, maximum, levels, what each perturbs."""
    lines = ["| criterion | unit | nominal | max | levels | seeds | perturbs |", "|---|---|---:|---:|---:|---:|---|"]
    seeds = doc["leaderboard"]["seeds_per_random_level"]
    for c, info in doc["criteria"].items():
        lines.append(f"| {c} | {info['unit']} | {info['nominal']:g} | {info['max']:g} | {len(doc['levels'][c])} "
                     f"| {seeds if info['random'] else 1} | {info['description']} |")  # fmt: skip
    return "\n".join(lines)


def markdown(doc: dict[str, Any], figure: str | None = "leaderboard.png") -> str:
    """The whole ``leaderboard.md``: rules, ranked tables, criteria, and the figure."""
    lb = doc["leaderboard"]
    lines = [f"# Robustness leaderboard: scenario {lb['scenario']} ({lb['duration_s']:g} s)", "",
             f"Score: share of successful runs [%] per criterion, swept from nominal to its maximum in "
             f"{lb['levels_per_criterion']} levels ({lb['seeds_per_random_level']} seeds per level where random), "
             f"one criterion at a time; overall: the mean over criteria. {doc['unique_runs']} distinct runs.", "",
             f"Success rule: {doc['success_rule']}.", "", ranked_table(doc), "",
             "## Tracking only", "", f"Rule: {doc['tracking_rule']}.", "", ranked_table(doc, "tracking_scores"), "",
             "## Criteria", "", criteria_table(doc)]  # fmt: skip
    if figure:
        lines += ["", f"![leaderboard]({figure})"]
    return "\n".join(lines) + "\n"


def figure(doc: dict[str, Any], path: str | Path) -> None:
    """Heat map entry x criterion of the scores, and success share against level per criterion."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from irp6_mj.io import atomic_path

    crits = list(doc["criteria"])
    scores = doc["scores"]
    entries = sorted(scores, key=lambda e: (-scores[e]["overall"], list(scores).index(e)))
    ncol = 5
    nrow = 1 + int(np.ceil(len(crits) / ncol))
    fig = Figure(figsize=(16, 3.2 * nrow + 1.5), layout="constrained")
    FigureCanvasAgg(fig)
    grid = fig.add_gridspec(nrow, ncol, height_ratios=[1.6] + [1] * (nrow - 1))
    top = grid[0, :].subgridspec(1, 2)
    for n, (key, title) in enumerate((("scores", "success rule"), ("tracking_scores", "tracking only"))):
        ax = fig.add_subplot(top[0, n])
        data = np.array([[doc[key][e][c] for c in crits + ["overall"]] for e in entries])
        im = ax.imshow(data, cmap="RdYlGn", vmin=0, vmax=100, aspect="auto")
        ax.set_xticks(range(len(crits) + 1), [doc["criteria"][c]["label"] for c in crits] + ["overall"],
                      rotation=35, ha="right", fontsize=8)  # fmt: skip
        ax.set_yticks(range(len(entries)), entries if n == 0 else [""] * len(entries), fontsize=8)
        for i in range(data.shape[0]):
            for j in range(data.shape[1]):
                ax.text(j, i, f"{data[i, j]:.0f}", ha="center", va="center", fontsize=7)
        ax.set_title(f"successful runs [%], {title} (rows ranked by the success rule)", fontsize=9)
    fig.colorbar(im, ax=ax, label="successful runs [%]", shrink=0.9)
    fig.suptitle(f"Robustness leaderboard, scenario {doc['leaderboard']['scenario']}", fontsize=11)
    from matplotlib import colormaps

    cmap = colormaps["tab20"]
    for k, c in enumerate(crits):
        a = fig.add_subplot(grid[1 + k // ncol, k % ncol])
        info = doc["criteria"][c]
        x = np.array(doc["levels"][c])
        for n, e in enumerate(entries):
            a.plot(x, doc["level_scores"][c][e], marker="o", ms=3, lw=1, label=e, color=cmap(n % 20))
        a.set_xlabel(f"{info['label']} [{info['unit']}]")
        a.set_ylim(-5, 105)
        if info["max"] < info["nominal"]:
            a.invert_xaxis()  # severity grows to the right
        a.grid(True, alpha=0.3)
        if k % ncol == 0:
            a.set_ylabel("successful runs [%]")
    handles, labels = fig.axes[-1].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncol=min(6, len(labels)), fontsize=8)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=100, format="png")


def write_outputs(doc: dict[str, Any], out: str | Path) -> dict[str, Path]:
    """Write ``leaderboard.json``, ``leaderboard.md`` and ``leaderboard.png`` into ``out`` (each atomically)."""
    from irp6_mj.io import write_text
    from irp6_mj.studies.robustness.output import write_json_strict

    out = Path(out)
    paths = {"json": out / "leaderboard.json", "table": out / "leaderboard.md", "figure": out / "leaderboard.png"}
    figure(doc, paths["figure"])
    write_text(paths["table"], markdown(doc))
    write_json_strict(paths["json"], doc)
    return paths
