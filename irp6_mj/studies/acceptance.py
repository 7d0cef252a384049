"""Acceptance of the exact soft limits at any tracking pressure.

The MPC's promise (Reading 24): whenever a plan exists that keeps the output limits over
the horizon, the plan keeps them. In closed loop that reads: every joint the MPC controls
whose goal lies inside Table 1 stays within its limit after it first entered, to
:data:`ACCEPT_LIMIT_RAD`, with no QP fallback, however hard the weights push. The grid
of :func:`acceptance_grid`: both scenarios, T_ref in :data:`ACCEPT_T_REFS`, psi scaled by
:data:`ACCEPT_PSI_SCALES`, exact soft limits, for the MPC under each linearisation and
the hybrid with its coupling to the PD joints estimated (the paper's) and predicted
(Reading 25). :func:`acceptance_markdown` renders it for REPRODUCTION.md.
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
ACCEPT_PSI_SCALES = (1.0, 10.0)
"""Factors on the parameter set's output weights psi."""
ACCEPT_LIMIT_RAD = 1e-3
"""Largest violation after entry a cell may show [rad]."""


def acceptance_grid(
    scenarios: tuple[str, ...] = SCENARIOS,
    t_refs: tuple[float, ...] = ACCEPT_T_REFS,
    psi_scales: tuple[float, ...] = ACCEPT_PSI_SCALES,
    variants: tuple[tuple[str, str, str | None], ...] = VARIANTS,
    params: str = "paper",
) -> list[dict[str, Any]]:
    """One row per (scenario, variant, T_ref, psi scale): the largest violation after
    entry over the judged joints [rad] (inf if one never entered) and the fallbacks."""

    def cells(base: ControllerSet, controller: str, lin: str, coupling: str | None) -> Iterator[Cell]:
        section = mpc_section(controller)
        psi0 = np.asarray(base.mpc.psi if controller == "mpc" else base.hybrid.mpc.psi, float)
        for T_ref in t_refs:
            for scale in psi_scales:
                p = variant_params(base, controller, lin, "exact", T_ref, coupling)
                yield ({"T_ref": float(T_ref), "psi_scale": float(scale)},
                       with_overrides(p, {f"{section}.psi": (scale * psi0).tolist()}))  # fmt: skip

    return variant_grid(cells, _acceptance_row, scenarios, variants, params)


def _acceptance_row(metrics: dict[str, Any], joints: np.ndarray) -> dict[str, Any]:
    after = [metrics["limit_violation_after_entry_rad"][j] for j in joints]
    viol = float(np.inf) if any(v is None for v in after) else float(max(after, default=0.0))
    return {"violation_after_entry_rad": viol, "qp_fallbacks": int(metrics["qp_fallbacks"]),
            "status": metrics["status"]}  # fmt: skip


def _cell(rows: list[dict[str, Any]]) -> str:
    worst = max(r["violation_after_entry_rad"] for r in rows)
    fb = sum(r["qp_fallbacks"] for r in rows)
    bad = sum(1 for r in rows if r["violation_after_entry_rad"] > ACCEPT_LIMIT_RAD or r["qp_fallbacks"])
    text = "never inside" if not np.isfinite(worst) else ("0" if worst == 0 else f"{1e3 * worst:.3g}")
    return text + (f", {fb} fallbacks" if fb else "") + (f" ({bad} of {len(rows)} fail)" if bad else "")


def acceptance_markdown(rows: list[dict[str, Any]]) -> list[str]:
    """The acceptance table: one row per variant, one column per (scenario, psi scale),
    each cell the worst violation after entry over the T_ref values [mrad] and how many
    runs exceed :data:`ACCEPT_LIMIT_RAD` or fell back."""
    if not rows:
        return []
    cols = sorted({(r["scenario"], r["psi_scale"]) for r in rows}, key=lambda c: (SCENARIOS.index(c[0]), c[1]))
    t_refs = sorted({r["T_ref"] for r in rows})
    lines = [
        "### Acceptance: the limits at any tracking pressure",
        "",
        "Exact soft limits, T_ref in {" + ", ".join(f"{t:g}" for t in t_refs) + "} s, psi scaled as the columns "
        "say. Each cell: the largest violation of Table 1 after first entry over those runs, in mrad, over the "
        "joints the MPC controls whose goal lies inside Table 1; a run fails above "
        f"{1e3 * ACCEPT_LIMIT_RAD:g} mrad or with a QP fallback. The hybrid's closed loop, with joints 2-3 "
        "switching between their torque limits, amplifies differences of round-off size (docs/reading-the-paper.md, "
        "Reading 25): read its cells near the threshold as single samples.",
        "",
        "| controller | linearisation | " + " | ".join(f"`{s}`, psi x{k:g} [mrad]" for s, k in cols) + " | all pass |",
        "|---|---|" + "---:|" * len(cols) + "---|",
    ]
    for controller, lin, coupling in VARIANTS:
        mine = [
            r for r in rows if (r["controller"], r["linearisation"], r.get("coupling")) == (controller, lin, coupling)
        ]
        if not mine:
            continue
        cells = [_cell([r for r in mine if (r["scenario"], r["psi_scale"]) == c]) for c in cols]
        ok = all(r["violation_after_entry_rad"] <= ACCEPT_LIMIT_RAD and not r["qp_fallbacks"] for r in mine)
        lines.append(f"| {variant_label(controller, coupling)} | {lin} | " + " | ".join(cells)
                     + f" | {'yes' if ok else 'no'} |")  # fmt: skip
    return lines + [""]
