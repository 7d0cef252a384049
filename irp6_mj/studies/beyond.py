"""Beyond the paper: the MPC's linearisation and soft limits against tracking pressure.

Two studies, both from the project's own runs:

* :func:`pressure_sweep`: the reference-trajectory time constant T_ref (0 tracks q_d
  directly; the paper's 1 s is sluggish) for the MPC under each linearisation and for
  the hybrid, each with the fixed-penalty soft limits (``"penalty"``, the project before
  this study) and the exact ones (``"exact"``); and the hybrid with its coupling to the
  PD joints predicted (``hybrid.coupling = "predicted"``, exact soft limits only). Per run: the RMS tracking error and the
  largest violation of Table 1 after first entry, both over the joints whose goal lies
  inside Table 1 and that the MPC controls (the rest cannot be judged by either).
* :func:`robustness_by_linearisation`: the robustness study's tolerated payload,
  friction and link-mass mismatch for the MPC under each linearisation, beside the
  fixed-penalty MPC's.

:func:`run_beyond` runs both and returns one JSON object; :func:`beyond_markdown` and
:func:`plot_pressure` render it (REPRODUCTION.md's "Beyond the paper" section).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from irp6_mj.control.overrides import with_overrides
from irp6_mj.control.params import LINEARISATIONS, ControllerSet
from irp6_mj.control.sets import parameter_set
from irp6_mj.io import atomic_path
from irp6_mj.model.params import PAPER

T_REF_SWEEP = (0.0, 0.05, 0.1, 0.2, 0.5, 1.0)
"""Reference time constants of the sweep [s]."""
SCENARIOS = ("paper", "limits")
"""Scenarios of the sweep."""
VARIANTS = tuple((c, lin, cp) for c, cp in (("mpc", None), ("hybrid", "estimated"), ("hybrid", "predicted"))
                 for lin in LINEARISATIONS)  # fmt: skip
"""(controller, linearisation, hybrid coupling or None) of the sweep."""
SWEEP_SOFT_LIMITS = ("penalty", "exact")
"""Soft-limit forms of the sweep: before and after the exact ones (the predicted
coupling, which comes after both, with the exact ones only)."""
ROBUSTNESS_CASES = (("initial", "penalty"), ("initial", "exact"), ("current", "exact"), ("predicted", "exact"))
"""(linearisation, soft limits) of the MPC in the robustness comparison."""

_MPC_JOINTS = {"mpc": np.arange(6), "hybrid": np.arange(3, 6)}


def mpc_section(controller: str) -> str:
    """The parameter section of ``controller``'s MPC: ``"mpc"`` or ``"hybrid.mpc"``."""
    return "mpc" if controller == "mpc" else "hybrid.mpc"


def soft_limit_forms(coupling: str | None) -> tuple[str, ...]:
    """The soft-limit forms a variant of the sweep runs with."""
    return ("exact",) if coupling == "predicted" else SWEEP_SOFT_LIMITS


def variant_label(controller: str, coupling: str | None) -> str:
    """The controller column of the tables and the figure's legend."""
    return f"{controller} (coupling predicted)" if coupling == "predicted" else controller


def variant_params(base: ControllerSet, controller: str, linearisation: str, soft: str, T_ref: float,
                   coupling: str | None = None) -> ControllerSet:  # fmt: skip
    """``base`` with the MPC of ``controller`` set to one point of the sweep (and, for the
    hybrid, its ``coupling``, default the base's)."""
    s = mpc_section(controller)
    ov: dict[str, Any] = {f"{s}.linearisation": linearisation, f"{s}.soft_limits": soft, f"{s}.T_ref": T_ref}
    if coupling is not None:
        if controller != "hybrid":
            raise ValueError(f"coupling is the hybrid's, not {controller!r}'s")
        ov["hybrid.coupling"] = coupling
    return with_overrides(base, ov)


def judged_joints(controller: str, scenario: Any) -> np.ndarray:
    """Joints (0-based) the MPC controls whose goal lies inside Table 1."""
    inside = (scenario.q_goal >= PAPER.q_min) & (scenario.q_goal <= PAPER.q_max)
    return np.array([j for j in _MPC_JOINTS[controller] if inside[j]], dtype=int)


def sweep_row(metrics: dict[str, Any], joints: np.ndarray) -> dict[str, Any]:
    """The sweep's two numbers from one run's metrics: RMS error (mean over ``joints``) and
    the largest violation after first entry (over ``joints``; inf if one never entered)."""
    if len(joints) == 0:
        raise ValueError("sweep_row needs at least one joint to judge")
    rms = np.asarray(metrics["rms_error_rad"], float)[joints]
    after = [metrics["limit_violation_after_entry_rad"][j] for j in joints]
    viol = float(np.inf) if any(v is None for v in after) else float(max(after))
    return {"rms_error_rad": float(np.mean(rms)), "violation_after_entry_rad": viol,
            "qp_fallbacks": int(metrics["qp_fallbacks"]), "status": metrics["status"],
            "step_us_median": float(metrics["controller_time_us"]["median"])}  # fmt: skip


Cell = tuple[dict[str, Any], ControllerSet]
"""One run of a variant: the fields it adds to its row, and its parameters."""
Cells = Callable[[ControllerSet, str, str, str | None], Iterable[Cell]]
"""The runs of one variant (base set, controller, linearisation, coupling)."""
RowOf = Callable[[dict[str, Any], np.ndarray], dict[str, Any]]
"""A row's measured fields from one run's metrics and the judged joints (0-based)."""


def variant_grid(cells: Cells, row_of: RowOf, scenarios: tuple[str, ...] = SCENARIOS,
                 variants: tuple[tuple[str, str, str | None], ...] = VARIANTS,
                 params: str = "paper") -> list[dict[str, Any]]:  # fmt: skip
    """Every variant on every scenario, at each of its ``cells``: one row per run, in that
    order, ``{scenario, controller, linearisation, coupling, **cell fields, joints (1-based),
    **row_of(metrics, judged joints)}`` (:func:`judged_joints`)."""
    from irp6_mj.model.mjcf import load_model
    from irp6_mj.simulation.runner import run
    from irp6_mj.simulation.scenarios import get_scenario

    base = parameter_set(params)
    plant = load_model()
    rows = []
    for scenario in scenarios:
        sc = get_scenario(scenario)
        for controller, lin, coupling in variants:
            joints = judged_joints(controller, sc)
            for fields, p in cells(base, controller, lin, coupling):
                metrics = run(controller, sc, p, plant=plant).metrics
                rows.append({"scenario": scenario, "controller": controller, "linearisation": lin,
                             "coupling": coupling, **fields, "joints": [int(j) + 1 for j in joints],
                             **row_of(metrics, joints)})  # fmt: skip
    return rows


def pressure_sweep(
    scenarios: tuple[str, ...] = SCENARIOS, t_refs: tuple[float, ...] = T_REF_SWEEP, params: str = "paper"
) -> list[dict[str, Any]]:
    """One row per (scenario, variant of :data:`VARIANTS`, soft limits, T_ref)."""

    def cells(base: ControllerSet, controller: str, lin: str, coupling: str | None) -> Iterator[Cell]:
        for soft in soft_limit_forms(coupling):
            for T_ref in t_refs:
                yield ({"soft_limits": soft, "T_ref": float(T_ref)},
                       variant_params(base, controller, lin, soft, T_ref, coupling))  # fmt: skip

    return variant_grid(cells, sweep_row, scenarios, params=params)


def robustness_by_linearisation(scenario: str = "paper", workers: int | None = None) -> dict[str, Any]:
    """The MPC's tolerated mismatch for each case of :data:`ROBUSTNESS_CASES`."""
    from irp6_mj.studies.robustness import StudySpec, run_study

    base = parameter_set("paper")
    out: dict[str, Any] = {}
    for lin, soft in ROBUSTNESS_CASES:
        params = with_overrides(base, {"mpc.linearisation": lin, "mpc.soft_limits": soft})
        spec = StudySpec(scenario=scenario, controllers=("mpc",), params=params, params_name=f"{lin}, {soft}",
                         faults={})  # fmt: skip
        res = run_study(spec, workers=workers, progress=False)
        out[f"{lin}/{soft}"] = {"linearisation": lin, "soft_limits": soft, "tolerance": res.tolerance["mpc"],
                                "nominal_limit_excess_rad": next(r["limit_excess_rad"] for r in res.summary
                                                                 if r["axis"] == "nominal")}  # fmt: skip
    return out


def run_beyond(*, quick: bool = False, workers: int | None = None) -> dict[str, Any]:
    """Both studies as one JSON object (``quick``: two T_ref values, no robustness)."""
    t_refs = (0.0, 1.0) if quick else T_REF_SWEEP
    return {
        "schema": "irp6-beyond/1",
        "t_refs": list(t_refs),
        "sweep": pressure_sweep(t_refs=t_refs),
        "robustness": {} if quick else robustness_by_linearisation(workers=workers),
    }


# ----------------------------------------------------------------------------- rendering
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
