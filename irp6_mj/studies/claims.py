"""The paper's claims, and the design goals of the ``limits`` scenario, judged on runs'
metrics (the content of ``compare.json``): each rule and its threshold is a constant
here, and every verdict says what it measured."""

from __future__ import annotations

from typing import Any

import numpy as np

from irp6_mj.studies.tables import rms_over

NAMES = {"ctc-pd": "CTC-PD", "mpc": "MPC", "hybrid": "hybrid"}
"""How the paper names the controllers."""
PAPER_TIMES_S = {"ctc-pd": 11.05, "mpc": 16.50, "hybrid": 13.40}
"""MATLAB execution times the paper states [s] (Reading 22)."""
PAPER_SAVING_CLAIM = 0.26
"""The paper's claimed computation saving of the hybrid over MPC [-]."""
ACCURACY_FACTOR = 2.0
"""The hybrid's joints 1-3 count as accurate within this factor of CTC-PD's RMS error [-]."""
REACH_TOL = 1e-2
"""Largest violation after entering the limits still counted as "inside" [rad]."""


def after_entry(m: dict[str, Any], joints: list[int]) -> tuple[float, list[int]]:
    """Worst violation after entry over ``joints``, and the joints that never entered."""
    never = [j for j in joints if m["limit_violation_after_entry_rad"][j] is None]
    vals = [m["limit_violation_after_entry_rad"][j] for j in joints if j not in never]
    return (max(vals) if vals else 0.0), never


def joints_txt(js: list[int]) -> str:
    """1-based joint numbers, comma-separated."""
    return ", ".join(str(j + 1) for j in js)


def verdict(ok: bool) -> str:
    """The verdict word of a claim."""
    return "reproduced" if ok else "differs"


def paper_claims(res: dict[str, dict[str, Any]], scenario: Any) -> list[tuple[str, str, str, str]]:
    """(claim, measured, verdict, why) rows for one parameter set on the paper scenario."""
    from irp6_mj.model.params import PAPER

    c, mp, hy = res["ctc-pd"], res["mpc"], res["hybrid"]
    rows = []
    pos = range(3)
    wrist = [3, 4, 5]
    goal_inside = [j for j in range(6) if PAPER.q_min[j] <= scenario.q_goal[j] <= PAPER.q_max[j]]
    goal_outside = [j for j in range(6) if j not in goal_inside]

    # 1. CTC-PD tracks more closely than MPC.
    ctc13, mpc13 = rms_over(c["rms_error_rad"], pos), rms_over(mp["rms_error_rad"], pos)
    closer = [j + 1 for j in range(6) if c["rms_error_rad"][j] < mp["rms_error_rad"][j]]
    why = f"CTC-PD is closer on joints {', '.join(map(str, closer)) or 'none'} of 1-6. "
    if any(j < 3 for j in goal_outside):
        why += (f"Joint {joints_txt([j for j in goal_outside if j < 3])}: goal outside Table 1; "
                "MPC's soft output bound holds it at the limit, CTC-PD ignores the limit.")  # fmt: skip
    rows.append(("CTC-PD tracks the joints more closely than MPC (joints 1-3)",
                 f"RMS error j1-3: CTC-PD {ctc13:.4g} rad, MPC {mpc13:.4g} rad", verdict(ctc13 < mpc13), why))  # fmt: skip

    # 2. MPC satisfies the input and output constraints.
    mpc_sat = max(mp["saturation_fraction"])
    viol, never = after_entry(mp, [j for j in goal_inside])
    ok = mpc_sat == 0.0 and viol <= REACH_TOL and not never
    why = (f"Inputs: MPC's command exceeded eq. 5 on {100 * mpc_sat:.3g} % of steps (worst joint). Outputs: on the "
           f"joints whose goal lies inside Table 1 ({joints_txt(goal_inside)}), largest violation after first "
           f"entering the range {viol:.3g} rad (tolerance {REACH_TOL} rad)"
           + (f"; joints {joints_txt(never)} never entered" if never else "") + ". "
           + (f"Joint {joints_txt(goal_outside)}: goal outside Table 1 (Reading 8), so no controller can "
              "both reach it and respect the bound." if goal_outside else ""))  # fmt: skip
    rows.append(("MPC satisfies the input and output constraints",
                 f"max command/limit {max(np.array(mp['max_abs_torque_nm']) / PAPER.torque_limit):.3g}; "
                 f"violation after entry {viol:.3g} rad", verdict(ok), why))  # fmt: skip

    # 3. Hybrid: accurate positioning of joints 1-3 and constraint-compliant wrist.
    hy13 = rms_over(hy["rms_error_rad"], pos)
    wrist_in = [j for j in wrist if j in goal_inside]
    hviol, hnever = after_entry(hy, wrist_in)
    accurate = hy13 <= ACCURACY_FACTOR * ctc13 + 1e-3
    ok = accurate and hviol <= REACH_TOL and not hnever
    chatter = [j + 1 for j in pos if hy["saturation_fraction"][j] > 0.5]
    why = (
        f"Accurate is read as within {ACCURACY_FACTOR:g} x CTC-PD's RMS error (+1 mrad). "
        f"RMS error j1-3: hybrid {hy13:.4g} rad vs CTC-PD {ctc13:.4g}, MPC {mpc13:.4g}. Wrist joints "
        f"{joints_txt(wrist_in)}: violation after entry {hviol:.3g} rad"
        + (f"; never entered: {joints_txt(hnever)}" if hnever else "")
        + f". Saturated share of joints 1-3: {', '.join(f'{100 * v:.3g} %' for v in hy['saturation_fraction'][:3])}."
        + (
            f" Joints {', '.join(map(str, chatter))} chatter between their torque limits: the PD gains put the "
            "sampled loop near its stability limit (see the kp3 section below)."
            if chatter
            else ""
        )
    )
    rows.append(("Hybrid positions joints 1-3 accurately and keeps the wrist within its constraints",
                 f"RMS j1-3 {hy13:.4g} rad; wrist violation after entry {hviol:.3g} rad", verdict(ok), why))  # fmt: skip

    # 4. MPC needs less torque than CTC-PD.
    ct, mt = np.array(c["rms_torque_nm"]), np.array(mp["rms_torque_nm"])
    cm, mm = np.array(c["max_abs_torque_nm"]), np.array(mp["max_abs_torque_nm"])
    less = [j + 1 for j in range(6) if mt[j] < ct[j]]
    ok = float(np.sum(mt / PAPER.torque_limit)) < float(np.sum(ct / PAPER.torque_limit))
    rows.append(("MPC needs less torque than CTC-PD",
                 f"sum of RMS torque / limit: MPC {np.sum(mt / PAPER.torque_limit):.3g}, CTC-PD "
                 f"{np.sum(ct / PAPER.torque_limit):.3g}", verdict(ok),
                 f"MPC's RMS torque is lower on joints {', '.join(map(str, less)) or 'none'}; peak torque "
                 f"MPC [{', '.join(f'{v:.0f}' for v in mm)}] vs CTC-PD [{', '.join(f'{v:.0f}' for v in cm)}] N m."))  # fmt: skip

    # 5. Execution time: per-step medians, so that one slow step (a page fault, another
    # process) cannot turn the verdict; the summed times are reported beside them.
    med = {k: res[k]["controller_time_us"]["median"] for k in ("ctc-pd", "mpc", "hybrid")}
    t = {k: res[k]["controller_time_total_s"] for k in ("ctc-pd", "mpc", "hybrid")}
    w = {k: res[k]["wall_time_s"] for k in ("ctc-pd", "mpc", "hybrid")}
    saving = 1 - med["hybrid"] / med["mpc"]
    paper_ratio = PAPER_TIMES_S["mpc"] / PAPER_TIMES_S["ctc-pd"]
    ok = med["mpc"] > med["ctc-pd"] and saving > PAPER_SAVING_CLAIM
    matlab = ", ".join(f"{NAMES[k]} {v:.2f} s" for k, v in PAPER_TIMES_S.items())
    rows.append((f"Hybrid saves over {100 * PAPER_SAVING_CLAIM:.0f} % of MPC's computation (MATLAB: {matlab})",
                 f"controller time per step (median): CTC-PD {med['ctc-pd']:.3g} us, MPC {med['mpc']:.3g} us, "
                 f"hybrid {med['hybrid']:.3g} us; saving {100 * saving:.3g} %", verdict(ok),
                 f"Judged on the per-step medians; summed over the run: CTC-PD {1e3 * t['ctc-pd']:.3g} ms, MPC "
                 f"{1e3 * t['mpc']:.3g} ms, hybrid {1e3 * t['hybrid']:.3g} ms. The paper's own whole-run times "
                 f"give MPC/CTC-PD = {paper_ratio:.3g} and a hybrid saving of "
                 f"{100 * (1 - PAPER_TIMES_S['hybrid'] / PAPER_TIMES_S['mpc']):.3g} % (not "
                 f"{100 * PAPER_SAVING_CLAIM:.0f} %: Reading 22). Whole-run wall time MPC/CTC-PD = "
                 f"{w['mpc'] / w['ctc-pd']:.3g}, hybrid/MPC = {w['hybrid'] / w['mpc']:.3g}. Timings vary by "
                 "machine."))  # fmt: skip
    return rows


def limits_claims(res: dict[str, dict[str, Any]]) -> list[tuple[str, str, str, str]]:
    """(controller, design goal, measured, verdict) rows for the ``limits`` scenario."""
    rows = []
    for name, m in res.items():
        viol = max(m["limit_violation_max_rad"])
        sat = max(m["saturation_fraction"])
        wrist = max(m["limit_violation_max_rad"][3:])
        measured = (f"max violation {viol:.3g} rad (joint {int(np.argmax(m['limit_violation_max_rad'])) + 1}), "
                    f"wrist {wrist:.3g} rad; saturated share (worst joint) {sat:.3g}")  # fmt: skip
        if name == "ctc-pd":
            goal, verdict = (
                "crosses a position limit or saturates",
                "as designed" if viol > 0 or sat > 0 else "not as designed",
            )
        elif name == "mpc":
            goal, verdict = (
                "stays inside the position limits",
                "as designed" if viol <= REACH_TOL else "not as designed",
            )
        elif name == "hybrid":
            goal, verdict = (
                "keeps the wrist inside its limits",
                "as designed" if wrist <= REACH_TOL else "not as designed",
            )
        else:
            goal, verdict = "none (baseline, reported)", "-"
        rows.append((name, goal, measured, verdict))
    return rows
