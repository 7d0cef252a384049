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
        for T_ref in t_refs:
            for scale in psi_scales:
                for soft, key, values in (("exact", "violation_tol", violation_tols),
                                          ("penalty", "slack_penalty", penalties)):  # fmt: skip
                    for v in values:
                        fields = {"T_ref": float(T_ref), "psi_scale": float(scale), "form": soft, key: float(v)}
                        yield fields, _cell_params(base, controller, lin, coupling, fields)

    return variant_grid(cells, _row, scenarios, variants, params)


def _cell_params(base: ControllerSet, controller: str, lin: str, coupling: str | None,
                 fields: dict[str, Any]) -> ControllerSet:  # fmt: skip
    """``base`` set to one run of the grid (``fields``: T_ref, psi_scale, form and its value)."""
    section = mpc_section(controller)
    psi0 = np.asarray(base.mpc.psi if controller == "mpc" else base.hybrid.mpc.psi, float)
    soft = fields["form"]
    key = "violation_tol" if soft == "exact" else "slack_penalty"
    p = variant_params(base, controller, lin, soft, fields["T_ref"], coupling)
    return with_overrides(p, {f"{section}.psi": (fields["psi_scale"] * psi0).tolist(), f"{section}.{key}": fields[key]})


def rerun_rows(rows: list[dict[str, Any]], params: str = "paper") -> list[dict[str, Any]]:
    """Each row of :func:`acceptance_grid` run again as its fields say (under whatever
    :func:`~irp6_mj.simulation.runner.initial_state_offset` is active): the same row with
    its measured fields replaced."""
    from irp6_mj.control.sets import parameter_set
    from irp6_mj.model.mjcf import load_model
    from irp6_mj.simulation.runner import run
    from irp6_mj.simulation.scenarios import get_scenario

    base, plant = parameter_set(params), load_model()
    out = []
    for r in rows:
        p = _cell_params(base, r["controller"], r["linearisation"], r["coupling"], r)
        out.append({**r, **_row(run(r["controller"], get_scenario(r["scenario"]), p, plant=plant).metrics, None)})
    return out


ENSEMBLE_CHUNK = 24
"""Runs per task of the ensemble's process pool."""


def _perturbed_task(task: tuple[int, list[dict[str, Any]], str]) -> dict[str, Any]:
    """One task of :func:`acceptance_ensemble`'s pool: (seed, rows, params) rerun with that
    seed's perturbation."""
    from irp6_mj.simulation.runner import initial_state_offset
    from irp6_mj.studies.ensemble import perturbation

    seed, rows, params = task
    with initial_state_offset(perturbation(seed)):
        return {"rows": rerun_rows(rows, params)}


def _perturbed(
    rows: list[dict[str, Any]], seeds: range, params: str, workers: int | None
) -> list[list[dict[str, Any]]]:
    """``rows`` rerun under each seed's perturbation, one list per seed, on ``workers``
    processes (default all CPUs; 1: this process), each run the same as in this process."""
    from irp6_mj.studies.robustness.backends import execute

    tasks = [(s, rows[i : i + ENSEMBLE_CHUNK], params) for s in seeds for i in range(0, len(rows), ENSEMBLE_CHUNK)]
    done = execute(tasks, workers=workers, worker=_perturbed_task, desc="acceptance ensemble")  # type: ignore[arg-type]
    per_seed: dict[int, list[dict[str, Any]]] = {s: [] for s in seeds}
    for (s, _, _), d in zip(tasks, done, strict=True):
        per_seed[s] += d["rows"]
    return [per_seed[s] for s in seeds]


def acceptance_ensemble(rows: list[dict[str, Any]], seeds: int, params: str = "paper",
                        workers: int | None = None) -> list[list[dict[str, Any]]]:  # fmt: skip
    """The grid's ensemble (:mod:`irp6_mj.studies.ensemble`): every row of
    :func:`acceptance_grid` (``rows``, unperturbed) run once with seed 0's perturbation; if
    none moves (:func:`~irp6_mj.studies.ensemble.largest_move` <= 1), no members. Else one
    member per seed 0 .. ``seeds`` - 1: the rows that moved under seed 0 run with that seed's
    perturbation, the others as unperturbed (running only the moved rows keeps the 16 passes
    of the 1,512 runs to the chaotic ones). The runs share ``workers`` processes (default
    all CPUs; 1: this process); the members do not depend on how many."""
    from irp6_mj.studies.ensemble import largest_move, settled

    (first,) = _perturbed(rows, range(1), params, workers)
    moved = [i for i, (a, b) in enumerate(zip(rows, first, strict=True)) if largest_move(a, b) > 1.0]
    if not moved:
        return []
    members = [settled(rows, first)]
    for again in _perturbed([rows[i] for i in moved], range(1, seeds), params, workers):
        member = list(rows)
        for i, r in zip(moved, again, strict=True):
            member[i] = settled(rows[i], r)
        members.append(member)
    return members


def _row(metrics: dict[str, Any], joints: np.ndarray) -> dict[str, Any]:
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
        k = (r["scenario"], r["controller"], r["linearisation"], r.get("coupling"), r["T_ref"], r["psi_scale"])
        keys.setdefault(k, {"exact": [], "penalty": []})[r["form"]].append(r)
    out = []
    for (scenario, controller, lin, coupling, T_ref, scale), forms in keys.items():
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
                    "T_ref": T_ref, "psi_scale": scale, "violation_after_entry_rad": viol, "qp_fallbacks": fb,
                    "tracking_rad": track, "best_penalty_tracking_rad": best,
                    "limit_keeping_penalty_tracking_rad": min(kept) if kept else float("nan"), "tracking_ratio": ratio,
                    "tracking_ratio_all": track / best if penalty else float("nan"),
                    "passes": _keeps_limits(exact) and tracking_ok})  # fmt: skip
    return out


def _table_cell(samples: list[list[dict[str, Any]]]) -> str:
    """One table cell from its judged cells (over T_ref) in each ensemble sample: the worst
    violation [mrad], the worst tracking ratio, the fallbacks and how many T_ref cells fail,
    each as one number where the samples agree and as the ensemble's median (range) where
    they do not; a failure count that differs says in how many samples the cell fails."""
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
    if len(set(bad)) == 1:
        return text + (f" ({bad[0]} of {n} fail)" if bad[0] else "")
    failing = sum(1 for b in bad if b)
    return text + f" ({min(bad)} to {max(bad)} of {n} fail; fails in {failing} of {len(samples)} runs of the ensemble)"


def _verdict(samples: list[list[dict[str, Any]]]) -> str:
    """The "all pass" column over the ensemble's samples."""
    failing = sum(1 for s in samples if not all(c["passes"] for c in s))
    if failing in (0, len(samples)):
        return "no" if failing else "yes"
    return f"no in {failing} of {len(samples)}"


def acceptance_markdown(rows: list[dict[str, Any]], members: list[list[dict[str, Any]]] | None = None) -> list[str]:
    """The acceptance table: one row per variant, one column per (scenario, psi scale),
    each cell the worst violation after entry over T_ref and ``violation_tol`` [mrad], the
    worst tracking ratio to the best fixed penalty, and how many T_ref cells fail; judged on
    each of the ensemble's ``members`` (:func:`acceptance_ensemble`) where there are any,
    each number that differs between them as median (range), each verdict as the count of
    members it fails in."""
    if not rows:
        return []
    from irp6_mj.studies.ensemble import PERTURBATION_RAD

    cells = acceptance_cells(rows)
    samples = [acceptance_cells(m) for m in members] if members else [cells]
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
            f"ensemble of {len(samples)} perturbed runs, its numbers the median (range) and its failures counted over "
            "the runs of the ensemble."
            if members
            else ": read its cells near a threshold as single samples."
        ),
        "",
        "| controller | linearisation | " + " | ".join(f"`{s}`, psi x{k:g}" for s, k in cols) + " | all pass |",
        "|---|---|" + "---:|" * len(cols) + "---|",
    ]

    def mine(sample: list[dict[str, Any]], variant: tuple, col: tuple | None = None) -> list[dict[str, Any]]:
        return [c for c in sample if (c["controller"], c["linearisation"], c["coupling"]) == variant
                and (col is None or (c["scenario"], c["psi_scale"]) == col)]  # fmt: skip

    for controller, lin, coupling in VARIANTS:
        variant = (controller, lin, coupling)
        if not mine(cells, variant):
            continue
        texts = [_table_cell([mine(s, variant, col) for s in samples]) for col in cols]
        lines.append(f"| {variant_label(controller, coupling)} | {lin} | " + " | ".join(texts)
                     + f" | {_verdict([mine(s, variant) for s in samples])} |")  # fmt: skip
    return lines + [""]
