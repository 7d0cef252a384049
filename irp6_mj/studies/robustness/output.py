"""A finished study's outputs: the markdown table, the figure and the strict JSON file."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from irp6_mj.studies.robustness.spec import AXES, AXIS_LABELS, AXIS_NOMINAL
from irp6_mj.studies.robustness.study import StudyResult


def _fmt_level(axis: str, level: Any) -> str:
    if axis == "nominal":
        return "-"
    if axis == "mass":
        return f"+-{100 * level:g} %"
    if axis == "payload":
        return f"{level:g} kg"
    if axis == "friction":
        return f"{level:g}x"
    return str(level)


def format_tolerance(axis: str, t: dict[str, Any]) -> str:
    """One axis of a tolerance record as the study's table writes it, e.g. "<= 3 kg (not at 5 kg)"."""
    tol = t["tolerated"]
    if axis == "friction":
        text = f"{tol[0]:g}x-{tol[1]:g}x"
    elif axis == "payload":
        text = f"<= {tol:g} kg"
    else:
        text = f"+-{100 * tol:g} %"
    bad = t["untested_or_failed_beyond"]
    if bad:
        text += " (not at " + ", ".join(_fmt_level(axis, v) for v in bad.values()) + ")"
    return text


def mismatch_table(data: dict[str, Any]) -> list[str]:
    """The per-level rows of a study's JSON record (:meth:`StudyResult.to_json`), markdown."""
    lines = ["| mismatch | level | controller | status | RMS err [mrad] | max err [mrad] | RMS tau/limit [-] "
             "| max tau/limit [-] | saturated [%] | limit excess [mrad] | QP fallbacks |",
             "|---|---|---|---|---:|---:|---:|---:|---:|---:|---:|"]  # fmt: skip
    for r in data["summary"]:
        if r["axis"] == "fault" or (r["axis"] in AXIS_NOMINAL and r["level"] == AXIS_NOMINAL[r["axis"]]):
            continue  # faults below; a nominal level repeats the nominal row
        lines.append(
            f"| {r['axis']} | {_fmt_level(r['axis'], r['level'])} | {r['controller']} | {r['status']} "
            f"| {1e3 * r['rms_error_rad']:.2f} | {1e3 * r['max_error_rad']:.2f} | {r['rms_torque_ratio']:.3f} "
            f"| {r['max_torque_ratio']:.3f} | {r['saturation_pct']:.1f} | {1e3 * r['limit_excess_rad']:.2f} "
            f"| {r['qp_fallbacks']} |"
        )
    return lines


def faults_table(data: dict[str, Any]) -> list[str]:
    """The fault runs of a study's JSON record, markdown (empty without fault runs)."""
    faults = [r for r in data["summary"] if r["axis"] == "fault"]
    if not faults:
        return []
    lines = ["| fault | controller | status | RMS err [mrad] | max err [mrad] | max tau/limit [-] | QP fallbacks "
             "| note |", "|---|---|---|---:|---:|---:|---:|---|"]  # fmt: skip
    for r in faults:
        note = "; ".join(r.get("diverged_reasons", []))
        lines.append(
            f"| {r['level']} | {r['controller']} | {r['status']} | {1e3 * r['rms_error_rad']:.2f} "
            f"| {1e3 * r['max_error_rad']:.2f} | {r['max_torque_ratio']:.3f} | {r['qp_fallbacks']} | {note} |"
        )
    skipped = data["study"].get("skipped_faults") or []
    if skipped:
        lines += ["", "Not run: " + "; ".join(f"{k['fault_case']} on {k['controller']} ({k['reason']})"
                                           for k in skipped) + "."]  # fmt: skip
    return lines


def tolerance_table(data: dict[str, Any]) -> list[str]:
    """What each controller tolerates, from a study's JSON record, markdown."""
    lines = [f"Rule: {data['study']['tolerance_rule']}.", "",
             "| controller | payload | friction | link masses |", "|---|---|---|---|"]  # fmt: skip
    for ctrl, t in data["tolerance"].items():
        if "nominal" in t:
            lines.append(f"| {ctrl} | diverges at nominal | | |")
            continue
        lines.append(f"| {ctrl} | " + " | ".join(format_tolerance(a, t[a]) for a in AXES) + " |")
    return lines


def table(data: dict[str, Any] | StudyResult) -> str:
    """A study's tables as markdown (readable as plain text), from its JSON record."""
    if isinstance(data, StudyResult):
        data = data.to_json()
    study = data["study"]
    lines = [
        f"# Robustness: scenario {study['scenario']}, parameters {study['params']}",
        "",
        "Plant differs from the controllers' nominal model; one factor at a time. Mass rows pool "
        f"{study['seeds']} seed(s) (mean RMS error, worst of the rest). Limit excess: Table 1 "
        "violation beyond the reference's own.",
        "",
        *mismatch_table(data),
    ]
    faults = faults_table(data)
    if faults:
        lines += ["", "## Faults (nominal plant)", "", *faults]
    lines += ["", "## Tolerated mismatch", "", *tolerance_table(data)]
    return "\n".join(lines) + "\n"


def figure(result: StudyResult, path: str | Path) -> None:
    """Tracking error, torque and limit excess against each mismatch, one line per controller."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from irp6_mj.io import atomic_path

    fig = Figure(figsize=(13, 9), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(3, 3, sharex="col", squeeze=False)
    rows = [("rms_error_rad", 1e3, "RMS tracking error [mrad]"), ("rms_torque_ratio", 1.0, "RMS torque / limit"),
            ("limit_excess_rad", 1e3, "limit excess [mrad]")]  # fmt: skip
    nominal = {r["controller"]: r for r in result.summary if r["axis"] == "nominal"}
    for j, axis in enumerate(AXES):
        for ctrl in result.spec.controllers:
            pts = [r for r in result.summary if r["controller"] == ctrl and r["axis"] == axis]
            x0 = AXIS_NOMINAL[axis]
            if all(r["level"] != x0 for r in pts):
                pts.append({**nominal[ctrl], "level": x0})
            pts.sort(key=lambda r: r["level"])
            scale_x = 100.0 if axis == "mass" else 1.0
            x = np.array([r["level"] for r in pts]) * scale_x
            for i, (key, scale, label) in enumerate(rows):
                ax = axes[i][j]
                y = np.array([r[key] for r in pts]) * scale
                (line,) = ax.plot(x, y, marker="o", ms=4, label=ctrl)
                bad = np.array([r["status"] != "ok" for r in pts])
                if bad.any():
                    ax.plot(x[bad], y[bad], "x", color="red", ms=9, mew=2)
                ax.set_ylabel(label) if j == 0 else None
                ax.grid(True, alpha=0.3)
        axes[2][j].set_xlabel(AXIS_LABELS[axis])
    axes[0][0].legend(fontsize=8)
    fig.suptitle(f"Model mismatch, scenario {result.spec.scenario} (red x: diverged)")
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")


def write_json_strict(path: str | Path, obj: Any) -> None:
    """Write ``obj`` as JSON atomically, refusing NaN and infinity (``allow_nan=False``)."""
    from irp6_mj.io import write_text

    text = json.dumps(obj, indent=2, allow_nan=False)  # raises before anything is written
    write_text(path, text + "\n")


def write_outputs(result: StudyResult, out: str | Path) -> dict[str, Path]:
    """Write ``robustness.json``, ``robustness.md`` and ``robustness.png`` into ``out``."""
    from irp6_mj.io import write_text

    out = Path(out)
    paths = {"json": out / "robustness.json", "table": out / "robustness.md", "figure": out / "robustness.png"}
    write_json_strict(paths["json"], result.to_json())
    write_text(paths["table"], table(result))
    figure(result, paths["figure"])
    return paths
