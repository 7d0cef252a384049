"""The "Beyond the paper" study's outputs, rendered from the JSON object of
:func:`irp6_mj.studies.beyond.run_beyond`: the markdown tables of the sweep and of the
robustness comparison (RMS errors and violations in mrad), the figure
(:func:`plot_pressure`) and REPRODUCTION.md's section (:func:`beyond_markdown`)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from irp6_mj.control.params import LINEARISATIONS
from irp6_mj.io import atomic_path
from irp6_mj.studies.beyond import SCENARIOS, VARIANTS, soft_limit_forms, variant_label


def _mrad(x: float) -> str:
    """A violation in mrad for the tables ("never inside": a joint never entered its range)."""
    if not np.isfinite(x):
        return "never inside"
    return "0" if x == 0 else f"{1e3 * x:.3g}"


def _mrad_unit(x: float) -> str:
    return _mrad(x) if not np.isfinite(x) else f"{_mrad(x)} mrad"


def sweep_table(data: dict[str, Any], scenario: str) -> str:
    """Markdown: one row per (variant, soft limits), one column per T_ref, each cell "RMS
    error / violation after entry" in mrad."""
    t_refs = data["t_refs"]
    rows = [r for r in data["sweep"] if r["scenario"] == scenario]
    head = ("| controller | linearisation | soft limits | "
            + " | ".join(f"T_ref {t:g} s: RMS [mrad] / viol. [mrad]" for t in t_refs) + " |")  # fmt: skip
    lines = [head, "|---|---|---|" + "---:|" * len(t_refs)]
    for controller, lin, coupling in VARIANTS:
        for soft in soft_limit_forms(coupling):
            cells = []
            for t in t_refs:
                (r,) = [r for r in rows if _key(r) == (controller, lin, coupling, soft, t)]
                fb = f", {r['qp_fallbacks']} fallbacks" if r["qp_fallbacks"] else ""
                cells.append(f"{1e3 * r['rms_error_rad']:.3g} / {_mrad(r['violation_after_entry_rad'])}{fb}")
            lines.append(f"| {variant_label(controller, coupling)} | {lin} | {soft} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def robustness_table(data: dict[str, Any]) -> str:
    """Markdown: the MPC's tolerated mismatch per linearisation and soft-limit form."""
    from irp6_mj.studies.robustness import format_tolerance

    lines = ["| MPC linearisation | soft limits | payload | friction | link masses | limit excess, nominal [mrad] |",
             "|---|---|---|---|---|---:|"]  # fmt: skip
    for case in data["robustness"].values():
        tol = case["tolerance"]
        cells = " | ".join(format_tolerance(a, tol[a]) if a in tol else "-" for a in ("payload", "friction", "mass"))
        lines.append(f"| {case['linearisation']} | {case['soft_limits']} | {cells} "
                     f"| {1e3 * case['nominal_limit_excess_rad']:.3g} |")  # fmt: skip
    return "\n".join(lines)


def _key(row: dict[str, Any]) -> tuple[Any, ...]:
    """(controller, linearisation, coupling, soft limits, T_ref) of a sweep row."""
    coupling = row.get("coupling", "estimated" if row["controller"] == "hybrid" else None)
    return row["controller"], row["linearisation"], coupling, row["soft_limits"], row["T_ref"]


def worst(data: dict[str, Any], soft: str, controller: str, scenario: str | None = None,
          coupling: str | None = None) -> float:  # fmt: skip
    """Largest violation after entry over the sweep's rows of one soft-limit form (for the
    hybrid, of one ``coupling``: default the paper's, ``"estimated"``)."""
    if controller == "hybrid" and coupling is None:
        coupling = "estimated"
    vals = [r["violation_after_entry_rad"] for r in data["sweep"]
            if r["soft_limits"] == soft and _key(r)[:3:2] == (controller, coupling)
            and scenario in (None, r["scenario"])]  # fmt: skip
    return float(max(vals)) if vals else float("nan")


def _worst_lin(data: dict[str, Any], scenario: str, linearisation: str) -> float:
    """Largest violation after entry of the hybrid with the predicted coupling, one linearisation."""
    vals = [r["violation_after_entry_rad"] for r in data["sweep"] if r["scenario"] == scenario
            and _key(r)[:3] == ("hybrid", linearisation, "predicted")]  # fmt: skip
    return float(max(vals)) if vals else float("nan")


def plot_pressure(data: dict[str, Any], path: str | Path) -> Path:
    """RMS error against violation after entry, one panel per scenario; lines join the
    T_ref values of one variant (markers grow with T_ref); open markers: fixed penalty."""
    fig = Figure(figsize=(11, 4.6), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, len(SCENARIOS))
    colors = {("mpc", "initial", None): "tab:orange", ("mpc", "current", None): "tab:red",
              ("mpc", "predicted", None): "tab:brown", ("hybrid", "initial", "estimated"): "tab:green",
              ("hybrid", "current", "estimated"): "tab:olive", ("hybrid", "predicted", "estimated"): "tab:cyan",
              ("hybrid", "initial", "predicted"): "tab:blue", ("hybrid", "current", "predicted"): "tab:purple",
              ("hybrid", "predicted", "predicted"): "tab:pink"}  # fmt: skip
    floor = 1e-6
    for ax, scenario in zip(axes, SCENARIOS, strict=True):
        for controller, lin, coupling in VARIANTS:
            for soft in soft_limit_forms(coupling):
                rows = sorted((r for r in data["sweep"] if r["scenario"] == scenario
                               and _key(r)[:4] == (controller, lin, coupling, soft)), key=lambda r: r["T_ref"])  # fmt: skip
                x = [max(r["violation_after_entry_rad"], floor) for r in rows]
                y = [1e3 * r["rms_error_rad"] for r in rows]
                c = colors[controller, lin, coupling]
                ax.plot(x, y, "-" if soft == "exact" else ":", color=c, lw=1,
                        label=f"{variant_label(controller, coupling)}, {lin}" if soft == "exact" else None)  # fmt: skip
                ax.scatter(x, y, s=[12 + 40 * r["T_ref"] for r in rows], color=c if soft == "exact" else "none",
                           edgecolors=c, zorder=3)  # fmt: skip
        ax.axvline(1e-3, color="0.5", lw=0.8, ls="--")
        ax.set_xscale("log")
        ax.set_title(f"scenario {scenario}")
        ax.set_xlabel(f"largest violation after entry [rad] (floor {floor:g})")
        ax.set_ylabel("RMS error [mrad]")
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize=7, loc="upper right")
    fig.suptitle("Tracking pressure (T_ref) against limit violation: filled, solid = exact soft limits; "
                 "open, dotted = fixed penalty; marker size grows with T_ref", fontsize=9)  # fmt: skip
    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    return path


def beyond_markdown(data: dict[str, Any], figure: str) -> list[str]:
    """The "Beyond the paper" section of REPRODUCTION.md, from :func:`run_beyond`'s JSON."""
    lines = [
        "## Beyond the paper: linearisation and exact soft limits",
        "",
        "The MPC's model can be linearised once at q0 = qd0 = 0 (the paper's, `mpc.linearisation = \"initial\"`), "
        'at the measured state every step (`"current"`) or along the trajectory the previous plan predicted '
        '(`"predicted"`, successive linearisation, the paper\'s refs. 13-14); its Table 1 limits can be soft with '
        'a fixed penalty (`mpc.soft_limits = "penalty"`, the project before) or exact (`"exact"`: kept whenever '
        "a plan can keep them, the least possible violation otherwise). T_ref is the reference trajectory's time "
        "constant (0: track q_d directly). Each cell: the mean of the per-joint RMS tracking errors / the largest "
        "violation of Table 1 after first entry, both in mrad, over the joints the MPC controls whose goal lies "
        "inside Table 1 (on `paper` joint 3's goal lies outside: it is left out). The dashed line of the figure is "
        "1 mrad.",
        "",
        f"![tracking pressure against limit violation]({figure})",
        "",
    ]
    for scenario in SCENARIOS:
        lines += [f"### Scenario `{scenario}`", "", sweep_table(data, scenario), ""]
    lines += [
        "Largest violation after entry over the whole sweep (every T_ref and linearisation): MPC "
        f"{_mrad_unit(worst(data, 'penalty', 'mpc'))} with the fixed penalty, "
        f"{_mrad_unit(worst(data, 'exact', 'mpc'))} with the exact soft limits. The hybrid's wrist: on `paper` "
        f"{_mrad_unit(worst(data, 'penalty', 'hybrid', 'paper'))} (penalty) and "
        f"{_mrad_unit(worst(data, 'exact', 'hybrid', 'paper'))} (exact); on `limits` "
        f"{_mrad_unit(worst(data, 'penalty', 'hybrid', 'limits'))} (penalty) and "
        f"{_mrad_unit(worst(data, 'exact', 'hybrid', 'limits'))} (exact), where the PD joints push the wrist "
        "through the coupling its sub-model lacks faster than its torque limit can hold it. With the coupling "
        'predicted (`hybrid.coupling = "predicted"`, Reading 25), on `limits`: '
        + ", ".join(f"{_mrad_unit(_worst_lin(data, 'limits', lin))} ({lin})" for lin in LINEARISATIONS)
        + "; on `paper`: "
        + ", ".join(f"{_mrad_unit(_worst_lin(data, 'paper', lin))} ({lin})" for lin in LINEARISATIONS)
        + ".",
        "",
    ]
    if data.get("robustness"):
        lines += ["### Robustness of the MPC by linearisation", "",
                  "The robustness study (`irp6 robustness`, scenario `paper`, default grid, no faults) for the MPC "
                  "alone; rule as in the study. Its limit excess is the study's measure: the largest violation of "
                  "Table 1 beyond the reference's own, over every joint (joint 3, whose goal lies outside, "
                  "included).", "", robustness_table(data), ""]  # fmt: skip
    return lines
