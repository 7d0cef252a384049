"""Where the default reference departs from the paper's: the MPC under both references.

The MPC tracks, by default, a reference inside Table 1 (``MpcParams.reference =
"clipped"``: q_d projected onto the ranges and the reference filter started from the
measured position projected; docs/reading-the-paper.md, Reading 24). The paper's
reading, ``"desired"``, tracks q_d as given and starts the filter where the joints stand.
The two differ only where a reference leaves Table 1: where a scenario's goal or start
lies outside it, and while a joint stands beyond its limit. :func:`reference_runs` runs
the MPC of the ``paper`` parameter set under both on both scenarios;
:func:`reference_markdown` renders REPRODUCTION.md's table of them.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from irp6_mj.control.mpc.ranges import JointRanges
from irp6_mj.control.params import REFERENCES
from irp6_mj.model.limits import ArmLimits

REFERENCE_SCENARIOS = ("paper", "limits")
"""Scenarios of the comparison."""


def _where(outside: dict[str, list[int]]) -> str:
    """ "goal of joint(s) 3, start of joint(s) 4" (or "none") from a row's ``outside``."""
    parts = [f"{what} of joint(s) " + ", ".join(map(str, js)) for what, js in outside.items() if js]
    return ", ".join(parts) if parts else "none"


def _outsides(rows: list[dict[str, Any]]) -> list[tuple[str, dict[str, list[int]]]]:
    """Each scenario of ``rows`` once, with its joints outside Table 1 at the goal and start."""
    seen: dict[str, dict[str, list[int]]] = {}
    for r in rows:
        seen.setdefault(r["scenario"], r["outside"])
    return list(seen.items())


def reference_runs(params: str = "paper") -> list[dict[str, Any]]:
    """The MPC of parameter set ``params`` on each scenario under each reference: one row
    each with the per-joint RMS error against q_d [rad], the clipped tracking score [rad],
    the largest violation of Table 1 after entry [rad] and the QP fallbacks."""
    from irp6_mj.control.overrides import with_overrides
    from irp6_mj.control.sets import parameter_set
    from irp6_mj.model.mjcf import load_model
    from irp6_mj.simulation.runner import run
    from irp6_mj.simulation.scenarios import get_scenario

    base, plant = parameter_set(params), load_model()
    lim = ArmLimits.from_model(plant)
    ranges = JointRanges(lim.q_min, lim.q_max)
    rows = []
    for scenario in REFERENCE_SCENARIOS:
        sc = get_scenario(scenario)
        outside = {what: [int(j) + 1 for j in np.flatnonzero(ranges.outside(q))]
                   for what, q in (("goal", sc.q_goal), ("start", sc.q_start))}  # fmt: skip
        for reference in REFERENCES:
            m = run("mpc", sc, with_overrides(base, {"mpc.reference": reference}), plant=plant).metrics
            after = [v for v in m["limit_violation_after_entry_rad"] if v is not None]
            rows.append({"scenario": scenario, "reference": reference, "rms_error_rad": list(m["rms_error_rad"]),
                         "tracking_clipped_rad": float(m["tracking_clipped_rad"]),
                         "violation_after_entry_rad": float(max(after, default=0.0)),
                         "qp_fallbacks": int(m["qp_fallbacks"]), "outside": outside})  # fmt: skip
    return rows


def reference_markdown(rows: list[dict[str, Any]], default: str) -> list[str]:
    """REPRODUCTION.md's section on the two references (``default``: the parameters'
    default reference, marked in the table)."""
    if not rows:
        return []
    lines = [
        "### The reference the MPC tracks",
        "",
        "The MPC of the `paper` parameter set under each `mpc.reference` (docs/reading-the-paper.md, Reading 24): "
        "`clipped` tracks q_d projected onto Table 1 and starts the reference filter from the measured position "
        "projected the same way; `desired` (the paper's reading) tracks q_d as given from where the joints stand. "
        "They differ where a reference leaves Table 1: where a goal or a start lies outside it ("
        + "; ".join(f"`{s}`: " + _where(o) for s, o in _outsides(rows))
        + "), and while a joint stands beyond its limit. RMS error "
        "against q_d as given, per joint; the tracking score against q_d clipped to Table 1; the largest "
        "violation of Table 1 after first entry over the joints.",
        "",
        "| scenario | reference | RMS error j1-j6 [rad] | tracking score [rad] | violation after entry [mrad] "
        "| fallbacks |",
        "|---|---|---|---:|---:|---:|",
    ]
    for r in rows:
        name = f"`{r['reference']}`" + (" (default)" if r["reference"] == default else "")
        viol = 1e3 * r["violation_after_entry_rad"]
        lines.append(f"| `{r['scenario']}` | {name} | " + ", ".join(f"{v:.3g}" for v in r["rms_error_rad"])
                     + f" | {r['tracking_clipped_rad']:.4g} | {'0' if viol == 0 else f'{viol:.3g}'} | "
                     f"{r['qp_fallbacks']} |")  # fmt: skip
    return lines + [""]
