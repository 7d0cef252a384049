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

:func:`run_beyond` runs both and returns one JSON object;
:mod:`irp6_mj.studies.beyond_output` renders it (REPRODUCTION.md's "Beyond the paper" section).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator
from typing import Any

import numpy as np

from irp6_mj.control.overrides import with_overrides
from irp6_mj.control.params import LINEARISATIONS, ControllerSet
from irp6_mj.control.sets import parameter_set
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
