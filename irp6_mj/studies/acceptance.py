"""Acceptance of the exact soft limits: the limits kept, at no cost to tracking.

The MPC's promise (docs/reading-the-paper.md, Reading 24): whenever a plan exists that
keeps the output limits over the horizon, the plan keeps them; where none does, a joint
inside its range is never pushed out to help one outside (the relaxed limits of
:func:`~irp6_mj.control.mpc.soft_limits.solve_relaxed`). In closed loop, on both
scenarios, T_ref in :data:`ACCEPT_T_REFS`, psi scaled by :data:`ACCEPT_PSI_SCALES`, each
variant (the MPC under each linearisation, the hybrid with its coupling estimated and
predicted), a cell passes when, for every ``violation_tol`` of :data:`ACCEPT_VIOLATION_TOLS`:

(a) no QP fallback, and every joint the MPC controls, after its first entry into its
    range, stays within :data:`ACCEPT_LIMIT_RAD` of it (goals beyond the range included);
(b) the tracking score (metrics.json's ``tracking_clipped_rad``,
    :func:`~irp6_mj.simulation.metrics.clipped_tracking`) is at most
    :data:`ACCEPT_TRACKING_RATIO` times the best of the fixed penalties
    :data:`ACCEPT_PENALTIES` in that cell.

:func:`acceptance_grid` runs it, :func:`acceptance_markdown` renders it for REPRODUCTION.md.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import numpy as np

from irp6_mj.control.overrides import with_overrides
from irp6_mj.control.params import ControllerSet
from irp6_mj.studies.beyond import SCENARIOS, VARIANTS, Cell, mpc_section, variant_grid, variant_label, variant_params

ACCEPT_T_REFS = (0.0, 0.05, 0.2, 1.0)
"""Reference time constants of the grid [s]."""
ACCEPT_PSI_SCALES = (1.0, 10.0, 100.0)
"""Factors on the parameter set's output weights psi."""
ACCEPT_VIOLATION_TOLS = (1e-5, 1e-4, 1e-3)
"""``violation_tol`` values every cell is run with (the smallest the parameters accept,
which is the default, and two looser ones) [rad]."""
ACCEPT_PENALTIES = (1e5, 1e6, 1e7, 1e8)
"""The fixed penalties (``soft_limits = "penalty"``) whose best tracking a cell is held to."""
ACCEPT_LIMIT_RAD = 1e-3
"""Largest violation after entry a cell may show [rad]."""
ACCEPT_TRACKING_RATIO = 1.1
"""Largest tracking score over the best fixed penalty's a cell may show."""

_MPC_JOINTS = {"mpc": np.arange(6), "hybrid": np.arange(3, 6)}


def acceptance_grid(
    scenarios: tuple[str, ...] = SCENARIOS,
    t_refs: tuple[float, ...] = ACCEPT_T_REFS,
    psi_scales: tuple[float, ...] = ACCEPT_PSI_SCALES,
    variants: tuple[tuple[str, str, str | None], ...] = VARIANTS,
    params: str = "paper",
    violation_tols: tuple[float, ...] = ACCEPT_VIOLATION_TOLS,
    penalties: tuple[float, ...] = ACCEPT_PENALTIES,
) -> list[dict[str, Any]]:
    """One row per (scenario, variant, T_ref, psi scale, form): ``form`` is ``"exact"``
    (with its ``violation_tol``) or ``"penalty"`` (with its ``slack_penalty``); each row
    the largest violation after entry over the MPC's joints [rad], the tracking score
    [rad] and the fallbacks. :func:`acceptance_cells` judges them."""

    def cells(base: ControllerSet, controller: str, lin: str, coupling: str | None) -> Iterator[Cell]:
        section = mpc_section(controller)
        psi0 = np.asarray(base.mpc.psi if controller == "mpc" else base.hybrid.mpc.psi, float)
        for T_ref in t_refs:
            for scale in psi_scales:
                at = {"T_ref": float(T_ref), "psi_scale": float(scale)}
                for soft, key, values in (("exact", "violation_tol", violation_tols),
                                          ("penalty", "slack_penalty", penalties)):  # fmt: skip
                    for v in values:
                        p = variant_params(base, controller, lin, soft, T_ref, coupling)
                        p = with_overrides(p, {f"{section}.psi": (scale * psi0).tolist(), f"{section}.{key}": v})
                        yield {**at, "form": soft, key: float(v)}, p

    return variant_grid(cells, _row, scenarios, variants, params)


def _row(metrics: dict[str, Any], joints: np.ndarray) -> dict[str, Any]:
    mpc = _MPC_JOINTS[metrics["controller"]]
    after = [metrics["limit_violation_after_entry_rad"][j] for j in mpc]
    viol = float(max([v for v in after if v is not None], default=0.0))
    return {"violation_after_entry_rad": viol, "never_inside": [int(j) + 1 for j, v in zip(mpc, after, strict=True) if v is None],
            "tracking_rad": float(metrics["tracking_clipped_rad"]), "qp_fallbacks": int(metrics["qp_fallbacks"]),
            "status": metrics["status"]}  # fmt: skip


def acceptance_cells(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The rows of :func:`acceptance_grid` judged per cell (scenario, variant, T_ref, psi
    scale): the exact form's worst violation, fallbacks and tracking over its
    ``violation_tol`` runs, the best fixed penalty's tracking, and whether (a) and (b) of
    the module docstring hold."""
    keys: dict[tuple, dict[str, Any]] = {}
    for r in rows:
        k = (r["scenario"], r["controller"], r["linearisation"], r.get("coupling"), r["T_ref"], r["psi_scale"])
        keys.setdefault(k, {"exact": [], "penalty": []})[r["form"]].append(r)
    out = []
    for (scenario, controller, lin, coupling, T_ref, scale), forms in keys.items():
        exact, penalty = forms["exact"], forms["penalty"]
        viol = max((r["violation_after_entry_rad"] for r in exact), default=0.0)
        fb = sum(r["qp_fallbacks"] for r in exact)
        track = max((r["tracking_rad"] for r in exact), default=float("nan"))
        best = min((r["tracking_rad"] for r in penalty), default=float("nan"))
        ratio = track / best if penalty else float("nan")
        limits_ok = viol <= ACCEPT_LIMIT_RAD and fb == 0
        tracking_ok = bool(ratio <= ACCEPT_TRACKING_RATIO) if penalty else True
        out.append({"scenario": scenario, "controller": controller, "linearisation": lin, "coupling": coupling,
                    "T_ref": T_ref, "psi_scale": scale, "violation_after_entry_rad": viol, "qp_fallbacks": fb,
                    "tracking_rad": track, "best_penalty_tracking_rad": best, "tracking_ratio": ratio,
                    "passes": limits_ok and tracking_ok})  # fmt: skip
    return out


def _cell(cells: list[dict[str, Any]]) -> str:
    viol = max(c["violation_after_entry_rad"] for c in cells)
    ratio = max(c["tracking_ratio"] for c in cells)
    fb = sum(c["qp_fallbacks"] for c in cells)
    bad = sum(1 for c in cells if not c["passes"])
    text = ("0" if viol == 0 else f"{1e3 * viol:.3g}") + (f"; x{ratio:.2f}" if np.isfinite(ratio) else "")
    return text + (f", {fb} fallbacks" if fb else "") + (f" ({bad} of {len(cells)} fail)" if bad else "")


def acceptance_markdown(rows: list[dict[str, Any]]) -> list[str]:
    """The acceptance table: one row per variant, one column per (scenario, psi scale),
    each cell the worst violation after entry over T_ref and ``violation_tol`` [mrad], the
    worst tracking ratio to the best fixed penalty, and how many T_ref cells fail."""
    if not rows:
        return []
    cells = acceptance_cells(rows)
    cols = sorted({(c["scenario"], c["psi_scale"]) for c in cells}, key=lambda c: (SCENARIOS.index(c[0]), c[1]))
    t_refs = sorted({c["T_ref"] for c in cells})
    tols = sorted({r["violation_tol"] for r in rows if r["form"] == "exact"})
    pens = sorted({r["slack_penalty"] for r in rows if r["form"] == "penalty"})
    lines = [
        "### Acceptance: the limits kept at no cost to tracking",
        "",
        "Exact soft limits, T_ref in {" + ", ".join(f"{t:g}" for t in t_refs) + "} s, psi scaled as the columns "
        "say, each run with `violation_tol` in {" + ", ".join(f"{t:g}" for t in tols) + "} rad. Each cell: the "
        "largest violation of Table 1 after first entry over those runs and every joint the MPC controls (goals "
        "beyond the range included), in mrad; then the largest ratio of the tracking score (metrics.json's "
        "`tracking_clipped_rad`: the RMS over joints of each joint's RMS error against the reference clipped to "
        "Table 1, at least 1 mrad each) to the best fixed penalty's in {" + ", ".join(f"{p:g}" for p in pens) + "}. "
        f"A cell fails above {1e3 * ACCEPT_LIMIT_RAD:g} mrad, with a QP fallback, or above x{ACCEPT_TRACKING_RATIO:g}. "
        "The hybrid's closed loop, with joints 2-3 switching between their torque limits, amplifies differences of "
        "round-off size (docs/reading-the-paper.md, Reading 25): read its cells near a threshold as single samples.",
        "",
        "| controller | linearisation | " + " | ".join(f"`{s}`, psi x{k:g}" for s, k in cols) + " | all pass |",
        "|---|---|" + "---:|" * len(cols) + "---|",
    ]
    for controller, lin, coupling in VARIANTS:
        mine = [c for c in cells if (c["controller"], c["linearisation"], c["coupling"]) == (controller, lin, coupling)]
        if not mine:
            continue
        texts = [_cell([c for c in mine if (c["scenario"], c["psi_scale"]) == col]) for col in cols]
        ok = all(c["passes"] for c in mine)
        lines.append(f"| {variant_label(controller, coupling)} | {lin} | " + " | ".join(texts)
                     + f" | {'yes' if ok else 'no'} |")  # fmt: skip
    return lines + [""]
