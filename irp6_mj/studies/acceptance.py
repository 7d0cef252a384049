"""Acceptance of the exact soft limits: the limits kept, at no cost to tracking.

The MPC's promise (docs/reading-the-paper.md, Reading 24): whenever a plan exists that
keeps the output limits over the horizon, the plan keeps them; where none does, a joint
inside its range is never pushed out to help one outside (the relaxed limits of
:func:`~irp6_mj.control.mpc.soft_limits.solve_relaxed`). In closed loop, on both
scenarios, T_ref in :data:`ACCEPT_T_REFS`, psi scaled by :data:`ACCEPT_PSI_SCALES`, each
variant (the MPC under each linearisation, the hybrid with its coupling estimated and
predicted), a cell passes when, for every ``violation_tol`` of :data:`ACCEPT_VIOLATION_TOLS`:

(a) no QP fallback, and every joint the MPC controls enters its range and, after its
    first entry, stays within :data:`ACCEPT_LIMIT_RAD` of it (goals beyond the range
    included);
(b) the tracking score (metrics.json's ``tracking_clipped_rad``,
    :func:`~irp6_mj.simulation.metrics.clipped_tracking`) is at most
    :data:`ACCEPT_TRACKING_RATIO` times the best of the fixed penalties
    :data:`ACCEPT_PENALTIES` in that cell that themselves meet (a) (the best of all of
    them where none does): a penalty that buys its tracking by leaving a joint outside its
    range does not track at the same limits (docs/reading-the-paper.md, Reading 24). The
    ratio to the best of all of them is kept beside it (``tracking_ratio_all``).

The grid runs the parameter set ``paper`` with every variant, and the hybrid's variants
again under ``tuned`` (:data:`ACCEPT_SETS`): with the paper's kp3 = 20000 the PD joints
switch between their torque limits (docs/reading-the-paper.md, Reading 19) and push the
wrist harder than its torque limits can hold; the tuned gains keep that loop inside its
stability limit, so those rows show what the MPC's limits do beside PD joints that
behave.

A run that moves under a round-off-level perturbation of the initial state (the hybrid's
closed loop amplifies round-off, Reading 25; some of the MPC's runs move too) is judged on its
ensemble (:mod:`~irp6_mj.studies.acceptance_ensemble`): each run's numbers the median over
its perturbed runs, a fallback or a joint never inside in any of them counting
(:func:`ensemble_rows`), then (a) and (b) as above.

:func:`acceptance_grid` runs one parameter set, :func:`acceptance_record` every one of
:data:`ACCEPT_SETS`, :func:`acceptance_markdown` renders them for REPRODUCTION.md.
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

ACCEPT_SETS = (("paper", VARIANTS), ("tuned", tuple(v for v in VARIANTS if v[0] == "hybrid")))
"""(parameter set, variants) the grid runs: every variant with the paper's gains and
weights, the hybrid's again with the PD gains of ``tuned``."""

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
    [rad] and the fallbacks, and ``params``, the parameter set. :func:`acceptance_cells`
    judges them."""

    def cells(base: ControllerSet, controller: str, lin: str, coupling: str | None) -> Iterator[Cell]:
        for T_ref in t_refs:
            for scale in psi_scales:
                for soft, key, values in (("exact", "violation_tol", violation_tols),
                                          ("penalty", "slack_penalty", penalties)):  # fmt: skip
                    for v in values:
                        fields = {"T_ref": float(T_ref), "psi_scale": float(scale), "form": soft, key: float(v)}
                        yield fields, cell_params(base, controller, lin, coupling, fields)

    return [{**r, "params": params} for r in variant_grid(cells, row_of, scenarios, variants, params)]


def acceptance_record(**grid: Any) -> list[dict[str, Any]]:
    """:func:`acceptance_grid` for each (parameter set, variants) of :data:`ACCEPT_SETS`,
    the rows in that order (``grid``: its other arguments)."""
    return [r for params, variants in ACCEPT_SETS for r in acceptance_grid(variants=variants, params=params, **grid)]


def cell_params(base: ControllerSet, controller: str, lin: str, coupling: str | None,
                fields: dict[str, Any]) -> ControllerSet:  # fmt: skip
    """``base`` set to one run of the grid (``fields``: T_ref, psi_scale, form and its value)."""
    section = mpc_section(controller)
    psi0 = np.asarray(base.mpc.psi if controller == "mpc" else base.hybrid.mpc.psi, float)
    soft = fields["form"]
    key = "violation_tol" if soft == "exact" else "slack_penalty"
    p = variant_params(base, controller, lin, soft, fields["T_ref"], coupling)
    return with_overrides(p, {f"{section}.psi": (fields["psi_scale"] * psi0).tolist(), f"{section}.{key}": fields[key]})


def row_of(metrics: dict[str, Any], joints: np.ndarray | None) -> dict[str, Any]:
    """The measured fields of a grid row from a run's metrics: the largest violation after
    entry over the joints the MPC controls [rad] (``joints``, the judged joints
    :func:`~irp6_mj.studies.beyond.variant_grid` hands in, is not read: the controller's
    MPC joints are), those never inside their range (1-based), the tracking score [rad],
    the fallbacks and the status."""
    mpc = _MPC_JOINTS[metrics["controller"]]
    after = [metrics["limit_violation_after_entry_rad"][j] for j in mpc]
    viol = float(max([v for v in after if v is not None], default=0.0))
    return {"violation_after_entry_rad": viol, "never_inside": [int(j) + 1 for j, v in zip(mpc, after, strict=True) if v is None],
            "tracking_rad": float(metrics["tracking_clipped_rad"]), "qp_fallbacks": int(metrics["qp_fallbacks"]),
            "status": metrics["status"]}  # fmt: skip


def _keeps_limits(runs: list[dict[str, Any]]) -> bool:
    """(a) of the module docstring over ``runs``: no fallback, every joint inside its range
    at some step and within :data:`ACCEPT_LIMIT_RAD` of it after its first entry."""
    return all(r["violation_after_entry_rad"] <= ACCEPT_LIMIT_RAD and r["qp_fallbacks"] == 0 and not r["never_inside"]
               for r in runs)  # fmt: skip


def acceptance_cells(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The rows of :func:`acceptance_grid` judged per cell (scenario, variant, T_ref, psi
    scale): the exact form's worst violation, fallbacks and tracking over its
    ``violation_tol`` runs, the best fixed penalty's tracking (of all, and of those that
    keep (a)), the ratios to them, and whether (a) and (b) of the module docstring hold."""
    keys: dict[tuple, dict[str, Any]] = {}
    for r in rows:
        k = (
            r["scenario"],
            r["controller"],
            r["linearisation"],
            r.get("coupling"),
            r.get("params", "paper"),
            r["T_ref"],
            r["psi_scale"],
        )
        keys.setdefault(k, {"exact": [], "penalty": []})[r["form"]].append(r)
    out = []
    for (scenario, controller, lin, coupling, params, T_ref, scale), forms in keys.items():
        exact, penalty = forms["exact"], forms["penalty"]
        viol = max((r["violation_after_entry_rad"] for r in exact), default=0.0)
        fb = sum(r["qp_fallbacks"] for r in exact)
        track = max((r["tracking_rad"] for r in exact), default=float("nan"))
        best = min((r["tracking_rad"] for r in penalty), default=float("nan"))
        kept = [r["tracking_rad"] for r in penalty if _keeps_limits([r])]
        held_to = min(kept) if kept else best  # (b)'s comparison: the best penalty that keeps (a)
        ratio = track / held_to if penalty else float("nan")
        tracking_ok = bool(ratio <= ACCEPT_TRACKING_RATIO) if penalty else True
        out.append({"scenario": scenario, "controller": controller, "linearisation": lin, "coupling": coupling,
                    "params": params, "T_ref": T_ref, "psi_scale": scale, "violation_after_entry_rad": viol, "qp_fallbacks": fb,
                    "tracking_rad": track, "best_penalty_tracking_rad": best,
                    "limit_keeping_penalty_tracking_rad": min(kept) if kept else float("nan"), "tracking_ratio": ratio,
                    "tracking_ratio_all": track / best if penalty else float("nan"),
                    "passes": _keeps_limits(exact) and tracking_ok})  # fmt: skip
    return out


_CONFIG = (
    "scenario",
    "controller",
    "linearisation",
    "coupling",
    "params",
    "T_ref",
    "psi_scale",
    "form",
    "violation_tol",
    "slack_penalty",
)
"""The fields that name a run of the grid."""


def ensemble_rows(members: list[list[dict[str, Any]]]) -> list[dict[str, Any]]:
    """The ensemble's run of each run of the grid (``members``: the grid's rows once per
    member, in the same order), as :func:`acceptance_cells` judges it: the median over the
    members of its violation after entry and of its tracking score; a fallback, or a joint
    that never enters its range, in any member counts (the most fallbacks, every such joint)."""
    out = []
    for runs in zip(*members, strict=True):
        if len({tuple(r.get(k) for k in _CONFIG) for r in runs}) != 1:
            raise ValueError("ensemble_rows: the members must hold the same runs in the same order")
        out.append({**runs[0], "violation_after_entry_rad": float(np.median([r["violation_after_entry_rad"] for r in runs])),
                    "tracking_rad": float(np.median([r["tracking_rad"] for r in runs])),
                    "qp_fallbacks": max(r["qp_fallbacks"] for r in runs),
                    "never_inside": sorted({j for r in runs for j in r["never_inside"]})})  # fmt: skip
    return out


def _cell_text(cells: list[dict[str, Any]]) -> tuple[str, int]:
    """A column's judged cells (over T_ref) as the single run prints them, and how many fail."""
    viol = 1e3 * max(c["violation_after_entry_rad"] for c in cells)
    ratio = max(c["tracking_ratio"] for c in cells)
    text = ("0" if viol == 0.0 else f"{viol:.3g}") + (f"; x{ratio:.2f}" if np.isfinite(ratio) else "")
    fb = sum(c["qp_fallbacks"] for c in cells)
    return text + (f", {fb} fallbacks" if fb else ""), sum(1 for c in cells if not c["passes"])


def _table_cell(samples: list[list[dict[str, Any]]], judged: list[dict[str, Any]]) -> str:
    """One table cell from its judged cells (over T_ref) in each ensemble sample and on the
    ensemble (``judged``, :func:`ensemble_rows`): the worst violation [mrad], the worst
    tracking ratio, the fallbacks and how many T_ref cells fail, as the single run where
    the samples agree; where they do not, the samples' numbers as median (range) with how
    many T_ref cells fail in them and in how many samples, then how many fail on the
    ensemble, which the verdict reads."""
    from irp6_mj.studies.ensemble import spread_text

    viol = [1e3 * max(c["violation_after_entry_rad"] for c in s) for s in samples]
    ratio = [max(c["tracking_ratio"] for c in s) for s in samples]
    ratio_all = [max(c["tracking_ratio_all"] for c in s) for s in samples]
    fb = [sum(c["qp_fallbacks"] for c in s) for s in samples]
    bad = [sum(1 for c in s if not c["passes"]) for s in samples]
    n = len(samples[0])

    def num(v: list[float], single: str) -> str:
        return single.format(v[0]) if len(set(v)) == 1 else spread_text(v)

    text = ("0" if set(viol) == {0.0} else num(viol, "{:.3g}")) + (
        f"; x{num(ratio, '{:.2f}')}" if all(np.isfinite(ratio)) else "")  # fmt: skip
    if all(np.isfinite(ratio_all)) and num(ratio_all, "{:.2f}") != num(ratio, "{:.2f}"):
        text += f" (x{num(ratio_all, '{:.2f}')} to all penalties)"
    text += f", {num(fb, '{:d}')} fallbacks" if any(fb) else ""
    judged_bad = sum(1 for c in judged if not c["passes"])
    single = _cell_text(samples[0])
    if all(_cell_text(s) == single for s in samples[1:]) and _cell_text(judged) == single:
        return text + (f" ({bad[0]} of {n} fail)" if bad[0] else "")
    if not any(bad) and not judged_bad:  # the numbers move, no verdict does
        return text
    failing = sum(1 for b in bad if b)
    runs = f"{bad[0]}" if len(set(bad)) == 1 else f"{min(bad)} to {max(bad)}"
    return text + (
        f" (single runs: {runs} of {n} fail, in {failing} of {len(samples)}; on the ensemble "
        + (f"{judged_bad} of {n} fail)" if judged_bad else "none fails)")
    )


def acceptance_markdown(rows: list[dict[str, Any]], members: list[list[dict[str, Any]]] | None = None) -> list[str]:
    """The acceptance table: one row per variant, one column per (scenario, psi scale),
    each cell the worst violation after entry over T_ref and ``violation_tol`` [mrad], the
    worst tracking ratio to the best fixed penalty, and how many T_ref cells fail. Where
    the ensemble has ``members``
    (:func:`~irp6_mj.studies.acceptance_ensemble.acceptance_ensemble`), each number that
    differs between them prints as median (range) with how many members fail, and the
    cells and the verdict are judged on the ensemble (:func:`ensemble_rows`)."""
    if not rows:
        return []
    from irp6_mj.studies.ensemble import PERTURBATION_RAD

    cells = acceptance_cells(rows)
    samples = [acceptance_cells(m) for m in members] if members else [cells]
    judged = acceptance_cells(ensemble_rows(members)) if members else cells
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
        "Table 1, at least 1 mrad each) to the best fixed penalty's in {" + ", ".join(f"{p:g}" for p in pens) + "} "
        f"that itself enters Table 1 and stays within {1e3 * ACCEPT_LIMIT_RAD:g} mrad after entry with no fallback "
        f"(the best of all {len(pens)} where none does; the ratio to the best of all {len(pens)} in parentheses where it "
        "differs: a low penalty can buy its tracking at high weights by leaving a joint outside its range, "
        "docs/reading-the-paper.md, Reading 24). "
        f"A cell fails above {1e3 * ACCEPT_LIMIT_RAD:g} mrad, with a QP fallback, or above x{ACCEPT_TRACKING_RATIO:g}. "
        "The hybrid's closed loop, with joints 2-3 switching between their torque limits, amplifies differences of "
        "round-off size (docs/reading-the-paper.md, Reading 25)"
        + (
            f": every run that moves under the {PERTURBATION_RAD:g} rad perturbation of the initial state is an "
            f"ensemble of {len(samples)} perturbed runs. Its cells show the single runs' numbers as median (range) and "
            "how many of them fail, then the ensemble's: each run's violation and tracking score the median over "
            "its perturbed runs (a fallback, or a joint that never enters its range, in any of them counts), judged "
            "as above; the verdict is the ensemble's."
            if members
            else ": read its cells near a threshold as single samples."
        ),
        "",
        "| controller | linearisation | " + " | ".join(f"`{s}`, psi x{k:g}" for s, k in cols) + " | all pass |",
        "|---|---|" + "---:|" * len(cols) + "---|",
    ]

    def mine(sample: list[dict[str, Any]], variant: tuple, col: tuple | None = None) -> list[dict[str, Any]]:
        return [c for c in sample if (c["controller"], c["linearisation"], c["coupling"], c["params"]) == variant
                and (col is None or (c["scenario"], c["psi_scale"]) == col)]  # fmt: skip

    sets = [name for name, _ in ACCEPT_SETS] + sorted({c["params"] for c in cells} - {n for n, _ in ACCEPT_SETS})
    for params in sets:
        for controller, lin, coupling in VARIANTS:
            variant = (controller, lin, coupling, params)
            if not mine(cells, variant):
                continue
            texts = [_table_cell([mine(s, variant, col) for s in samples], mine(judged, variant, col)) for col in cols]
            verdict = "yes" if all(c["passes"] for c in mine(judged, variant)) else "no"
            label = variant_label(controller, coupling) + ("" if params == "paper" else f", PD gains `{params}`")
            lines.append(f"| {label} | {lin} | " + " | ".join(texts) + f" | {verdict} |")
    others = [s for s in sets if s != "paper" and any(c["params"] == s for c in cells)]
    if others:
        lines += ["", "The rows marked PD gains `" + "`, `".join(others) + "` run the hybrid with that parameter set "
                  "(its PD joints at the gains `irp6 tune` chose, a loop inside its stability limit; the MPC's weights "
                  "as in `paper`), so they show the MPC's limits beside PD joints that do not switch between their "
                  "torque limits (docs/reading-the-paper.md, Reading 26)."]  # fmt: skip
    return lines + [""]
