"""Comparison tables and the reproduction report (REPRODUCTION.md), from fresh runs."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np


def _fmt(x: float, digits: int = 4) -> str:
    return f"{x:.{digits}g}"


def comparison_table(rows: list[dict[str, Any]]) -> str:
    """A plain-text table of the main metrics, one row per run."""
    head = (
        f"{'controller':<16}{'status':<9}{'rms err j1-3':>13}{'rms err j4-6':>13}{'max |tau|/lim':>14}"
        f"{'sat %':>7}{'limit viol':>11}{'ctrl us med':>12}{'p99':>9}{'QP fb':>6}"
    )
    lines = [head, "-" * len(head)]
    from irp6_mj.model.params import PAPER

    for m in rows:
        rms = np.array(m["rms_error_rad"])
        tau = np.max(np.array(m["max_abs_torque_nm"]) / PAPER.torque_limit)
        sat = 100 * float(np.mean(m["saturation_fraction"]))
        viol = float(np.max(m["limit_violation_max_rad"]))
        lines.append(
            f"{m['controller']:<16}{m['status']:<9}{np.sqrt(np.mean(rms[:3] ** 2)):>13.4g}"
            f"{np.sqrt(np.mean(rms[3:] ** 2)):>13.4g}{tau:>14.3f}{sat:>7.1f}{viol:>11.4g}"
            f"{m['controller_time_us']['median']:>12.1f}{m['controller_time_us']['p99']:>9.1f}{m['qp_fallbacks']:>6d}"
        )
    return "\n".join(lines)


# ---------------------------------------------------------------- REPRODUCTION.md
PAPER_TIMES_S = {"ctc-pd": 11.05, "mpc": 16.50, "hybrid": 13.40}
"""MATLAB execution times the paper states [s] (NOTES 22)."""
PAPER_SAVING_CLAIM = 0.26
"""The paper's claimed computation saving of the hybrid over MPC [-]."""
ACCURACY_FACTOR = 2.0
"""The hybrid's joints 1-3 count as accurate within this factor of CTC-PD's RMS error [-]."""
REACH_TOL = 1e-2
"""Largest violation after entering the limits still counted as "inside" [rad]."""


def _rms(values: list[float], joints: range | list[int]) -> float:
    v = np.asarray(values, dtype=float)[list(joints)]
    return float(np.sqrt(np.mean(v**2)))


def _after_entry(m: dict[str, Any], joints: list[int]) -> tuple[float, list[int]]:
    """Worst violation after entry over ``joints``, and the joints that never entered."""
    never = [j for j in joints if m["limit_violation_after_entry_rad"][j] is None]
    vals = [m["limit_violation_after_entry_rad"][j] for j in joints if j not in never]
    return (max(vals) if vals else 0.0), never


def _joints_txt(js: list[int]) -> str:
    return ", ".join(str(j + 1) for j in js)


def _verdict(ok: bool) -> str:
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
    ctc13, mpc13 = _rms(c["rms_error_rad"], pos), _rms(mp["rms_error_rad"], pos)
    closer = [j + 1 for j in range(6) if c["rms_error_rad"][j] < mp["rms_error_rad"][j]]
    why = f"CTC-PD is closer on joints {', '.join(map(str, closer)) or 'none'} of 1-6. "
    if any(j < 3 for j in goal_outside):
        why += (f"Joint {_joints_txt([j for j in goal_outside if j < 3])}: goal outside Table 1; "
                "MPC's soft output bound holds it at the limit, CTC-PD ignores the limit.")  # fmt: skip
    rows.append(("CTC-PD tracks the joints more closely than MPC (joints 1-3)",
                 f"RMS error j1-3: CTC-PD {ctc13:.4g} rad, MPC {mpc13:.4g} rad", _verdict(ctc13 < mpc13), why))  # fmt: skip

    # 2. MPC satisfies the input and output constraints.
    mpc_sat = max(mp["saturation_fraction"])
    viol, never = _after_entry(mp, [j for j in goal_inside])
    ok = mpc_sat == 0.0 and viol <= REACH_TOL and not never
    why = (f"Inputs: MPC's command exceeded eq. 5 on {100 * mpc_sat:.3g} % of steps (worst joint). Outputs: on the "
           f"joints whose goal lies inside Table 1 ({_joints_txt(goal_inside)}), largest violation after first "
           f"entering the range {viol:.3g} rad (tolerance {REACH_TOL} rad)"
           + (f"; joints {_joints_txt(never)} never entered" if never else "") + ". "
           + (f"Joint {_joints_txt(goal_outside)}: goal outside Table 1 (NOTES 8), so no controller can "
              "both reach it and respect the bound." if goal_outside else ""))  # fmt: skip
    rows.append(("MPC satisfies the input and output constraints",
                 f"max command/limit {max(np.array(mp['max_abs_torque_nm']) / PAPER.torque_limit):.3g}; "
                 f"violation after entry {viol:.3g} rad", _verdict(ok), why))  # fmt: skip

    # 3. Hybrid: accurate positioning of joints 1-3 and constraint-compliant wrist.
    hy13 = _rms(hy["rms_error_rad"], pos)
    wrist_in = [j for j in wrist if j in goal_inside]
    hviol, hnever = _after_entry(hy, wrist_in)
    accurate = hy13 <= ACCURACY_FACTOR * ctc13 + 1e-3
    ok = accurate and hviol <= REACH_TOL and not hnever
    chatter = [j + 1 for j in pos if hy["saturation_fraction"][j] > 0.5]
    why = (
        f"Accurate is read as within {ACCURACY_FACTOR:g} x CTC-PD's RMS error (+1 mrad). "
        f"RMS error j1-3: hybrid {hy13:.4g} rad vs CTC-PD {ctc13:.4g}, MPC {mpc13:.4g}. Wrist joints "
        f"{_joints_txt(wrist_in)}: violation after entry {hviol:.3g} rad"
        + (f"; never entered: {_joints_txt(hnever)}" if hnever else "")
        + f". Saturated share of joints 1-3: {', '.join(f'{100 * v:.3g} %' for v in hy['saturation_fraction'][:3])}."
        + (
            f" Joints {', '.join(map(str, chatter))} chatter between their torque limits: the PD gains put the "
            "sampled loop near its stability limit (see the kp3 section below)."
            if chatter
            else ""
        )
    )
    rows.append(("Hybrid positions joints 1-3 accurately and keeps the wrist within its constraints",
                 f"RMS j1-3 {hy13:.4g} rad; wrist violation after entry {hviol:.3g} rad", _verdict(ok), why))  # fmt: skip

    # 4. MPC needs less torque than CTC-PD.
    ct, mt = np.array(c["rms_torque_nm"]), np.array(mp["rms_torque_nm"])
    cm, mm = np.array(c["max_abs_torque_nm"]), np.array(mp["max_abs_torque_nm"])
    less = [j + 1 for j in range(6) if mt[j] < ct[j]]
    ok = float(np.sum(mt / PAPER.torque_limit)) < float(np.sum(ct / PAPER.torque_limit))
    rows.append(("MPC needs less torque than CTC-PD",
                 f"sum of RMS torque / limit: MPC {np.sum(mt / PAPER.torque_limit):.3g}, CTC-PD "
                 f"{np.sum(ct / PAPER.torque_limit):.3g}", _verdict(ok),
                 f"MPC's RMS torque is lower on joints {', '.join(map(str, less)) or 'none'}; peak torque "
                 f"MPC [{', '.join(f'{v:.0f}' for v in mm)}] vs CTC-PD [{', '.join(f'{v:.0f}' for v in cm)}] N m."))  # fmt: skip

    # 5. Execution time.
    t = {k: res[k]["controller_time_total_s"] for k in ("ctc-pd", "mpc", "hybrid")}
    w = {k: res[k]["wall_time_s"] for k in ("ctc-pd", "mpc", "hybrid")}
    saving = 1 - t["hybrid"] / t["mpc"]
    paper_ratio = PAPER_TIMES_S["mpc"] / PAPER_TIMES_S["ctc-pd"]
    ok = t["mpc"] > t["ctc-pd"] and saving > PAPER_SAVING_CLAIM
    rows.append(("Hybrid saves over 26 % of MPC's computation (MATLAB: CTC-PD 11.05 s, MPC 16.50 s, hybrid 13.40 s)",
                 f"controller time: CTC-PD {1e3 * t['ctc-pd']:.3g} ms, MPC {1e3 * t['mpc']:.3g} ms, hybrid "
                 f"{1e3 * t['hybrid']:.3g} ms; saving {100 * saving:.3g} %", _verdict(ok),
                 f"The paper's own whole-run times give MPC/CTC-PD = {paper_ratio:.3g} and a hybrid saving of "
                 f"{100 * (1 - PAPER_TIMES_S['hybrid'] / PAPER_TIMES_S['mpc']):.3g} % (not 26 %: NOTES 22). Here "
                 f"MPC/CTC-PD controller time = {t['mpc'] / t['ctc-pd']:.3g}; whole-run wall time MPC/CTC-PD = "
                 f"{w['mpc'] / w['ctc-pd']:.3g}, hybrid/MPC = {w['hybrid'] / w['mpc']:.3g}. Timings vary by machine."))  # fmt: skip
    return rows


def per_joint_table(res: dict[str, dict[str, Any]]) -> str:
    """Markdown table of the main per-joint metrics of every controller."""
    keys = [("rms_error_rad", "RMS error [rad]", 4), ("max_error_rad", "max error [rad]", 4),
            ("final_error_rad", "final error [rad]", 3), ("overshoot_rad", "overshoot [rad]", 3),
            ("max_abs_torque_nm", "max abs torque [N m]", 4), ("saturation_fraction", "saturated share", 3),
            ("limit_violation_max_rad", "max limit violation [rad]", 3),
            ("limit_violation_time_s", "time outside limits [s]", 3)]  # fmt: skip
    out = ["| controller | metric | j1 | j2 | j3 | j4 | j5 | j6 |", "|---|---|---|---|---|---|---|---|"]
    for name, m in res.items():
        for key, label, digits in keys:
            out.append(f"| {name} | {label} | " + " | ".join(_fmt(v, digits) for v in m[key]) + " |")
    return "\n".join(out)


def summary_table(res: dict[str, dict[str, Any]]) -> str:
    """Markdown version of :func:`comparison_table` with QP statistics."""
    out = ["| controller | status | RMS error j1-3 [rad] | RMS error j4-6 [rad] | saturated share (mean) | "
           "controller time median / p99 [us] | QP solver | QP iterations median / max | QP fallbacks |",
           "|---|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for name, m in res.items():
        it = m.get("qp_iterations")
        its = f"{it['median']:.3g} / {it['max']:.3g}" if it else "-"
        out.append(
            f"| {name} | {m['status']} | {_rms(m['rms_error_rad'], range(3)):.4g} | "
            f"{_rms(m['rms_error_rad'], range(3, 6)):.4g} | {np.mean(m['saturation_fraction']):.3g} | "
            f"{m['controller_time_us']['median']:.3g} / {m['controller_time_us']['p99']:.3g} | "
            f"{m.get('qp_solver') or '-'} | {its} | {m['qp_fallbacks']} |"
        )
    return "\n".join(out)


def _md_rows(rows: list[tuple[str, ...]], header: tuple[str, ...]) -> str:
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(out)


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


def required_torque(scenario: Any, samples: int = 401) -> np.ndarray:
    """Peak |tau| [N m] per joint that following q_d exactly needs (eq. 1 along q_d)."""
    from irp6_mj.model.dynamics import MujocoDynamics
    from irp6_mj.model.mjcf import load_model

    dyn = MujocoDynamics(load_model())
    ref = scenario.trajectory()(np.linspace(0.0, scenario.t_f, samples))
    peak = np.zeros(6)
    for q, qd, qdd in zip(ref.q, ref.qd, ref.qdd, strict=True):
        M, N, G, F = dyn(q, qd)
        peak = np.maximum(peak, np.abs(M @ qdd + N + G + F))
    return peak


def osqp_lines(params: Any) -> list[str]:
    """Bullets: the OSQP backend on the same MPC problems (why it is not the default)."""
    from dataclasses import replace

    from irp6_mj.simulation.runner import run

    out = ["* The OSQP backend on the same QPs (`--set mpc.solver=osqp`, parameter set `paper`):"]
    for scenario in ("paper", "limits"):
        for name in ("mpc", "hybrid"):
            p = replace(params, mpc=replace(params.mpc, solver="osqp"),
                        hybrid=replace(params.hybrid, mpc=replace(params.hybrid.mpc, solver="osqp")))  # fmt: skip
            m = run(name, scenario, p).metrics
            it = m["qp_iterations"]
            out.append(f"  {name} on `{scenario}`: {m['qp_fallbacks']} fallbacks in {m['qp_solved_steps']} solved steps, "
                       f"iterations median {it['median']:.4g}, max {it['max']:.4g}.")  # fmt: skip
    return out


def _tuning_lines(path: Path) -> list[str]:
    """Bullets describing the gain search behind the ``tuned`` set."""
    import json

    from irp6_mj.studies.tuning import KV_TS_MAX

    record = json.loads(Path(path).read_text())
    out = [f"  Criterion: {record['criterion']}; kp grid {min(record['kp_grid']):.4g}-{max(record['kp_grid']):.4g}, "
           f"damping ratios {', '.join(f'{z:g}' for z in record['zeta_grid'])}, kv Ts <= {KV_TS_MAX:g}."]  # fmt: skip
    for name in ("ctc-pd", "hybrid"):
        r = record[name]
        rejected = [str(i + 1) for i, ok in enumerate(r["search"]["admissible"]) if not ok]
        out.append(
            f"  {name}: kp = {', '.join(f'{v:.4g}' for v in r['kp'])}, kv = {', '.join(f'{v:.4g}' for v in r['kv'])} "
            f"({r['search']['runs']} closed-loop runs); "
            + (
                f"no admissible gains for joint(s) {', '.join(rejected)} (they overshoot after saturating)"
                if rejected
                else "every joint admissible (no overshoot beyond the tolerance)"
            )
            + "."  # fmt: skip
        )
    return out


BEYOND_FIGURE = "videos/figures/beyond.png"
"""Where REPRODUCTION.md expects the "Beyond the paper" figure (``scripts/regenerate.py``
copies it there from ``<runs>/beyond/beyond.png``)."""


def write_reproduction(path: Path, runs_dir: Path | None = None) -> Path:
    """Run ``compare`` on both scenarios with both parameter sets, write each ``compare.json``
    under ``runs_dir`` and the report to ``path``."""
    from irp6_mj.control.sets import TUNED_JSON, parameter_set
    from irp6_mj.io import write_json, write_text
    from irp6_mj.model.params import PAPER
    from irp6_mj.simulation.runner import compare
    from irp6_mj.simulation.scenarios import get_scenario

    runs_dir = Path("runs") if runs_dir is None else Path(runs_dir)
    results: dict[tuple[str, str], dict[str, dict[str, Any]]] = {}
    for scenario in ("paper", "limits"):
        for params in ("paper", "tuned"):
            res = compare(scenario, params)
            metrics = {k: r.metrics for k, r in res.items()}
            write_json(runs_dir / f"{scenario}-{params}" / "compare.json", list(metrics.values()))
            results[scenario, params] = metrics

    sc = get_scenario("paper")
    lim = get_scenario("limits")
    ps, pt = parameter_set("paper"), parameter_set("tuned")
    kp3 = ps.hybrid.gains.kp[2]
    need = required_torque(sc)
    osqp = osqp_lines(ps)
    lines = [
        "# Reproduction report",
        "",
        "Generated by `irp6 report` from fresh runs of `irp6 compare` (the JSON files are written to "
        f"`{runs_dir}/<scenario>-<params>/compare.json`). Do not edit by hand: every number below is measured.",
        "",
        f"* Scenario `paper`: {sc.description}; {sc.duration:g} s simulated, Ts = {ps.Ts:g} s.",
        f"* Scenario `limits`: {lim.description}; {lim.duration:g} s simulated.",
        "* Parameter set `paper`: the paper's gains and weights (NOTES 12, 18, 19). Parameter set `tuned`: "
        f"PD gains from the systematic search of `irp6 tune` (`{TUNED_JSON.name}`), MPC weights unchanged.",
        *_tuning_lines(TUNED_JSON),
        "* Torque that following q_d exactly needs on `paper` (eq. 1 along the trajectory), peak per joint: "
        + ", ".join(f"{v:.0f}" for v in need)
        + " N m against eq. 5's "
        + ", ".join(f"{v:.0f}" for v in PAPER.torque_limit)
        + " N m"
        + (
            f": joint(s) {_joints_txt([j for j in range(6) if need[j] > PAPER.torque_limit[j]])} cannot follow "
            "q_d during the move under any controller."
            if np.any(need > PAPER.torque_limit)
            else "."
        ),  # fmt: skip
        f"* MPC QP backend: {results['paper', 'paper']['mpc'].get('qp_solver')}; hybrid: "
        f"{results['paper', 'paper']['hybrid'].get('qp_solver')}.",
        *osqp,
        "",
        "## The paper's results beside this project's",
        "",
    ]
    for params in ("paper", "tuned"):
        lines += [f"### Parameter set `{params}`, scenario `paper`", ""]
        rows = paper_claims(results["paper", params], sc)
        lines += [_md_rows(rows, ("paper states", "measured", "verdict", "why")), ""]

    hp, ht = results["paper", "paper"]["hybrid"], results["paper", "tuned"]["hybrid"]
    from irp6_mj.model.dynamics import MujocoDynamics
    from irp6_mj.model.mjcf import load_model

    m33 = float(MujocoDynamics(load_model())(np.zeros(6), np.zeros(6)).M[2, 2])
    lines += [
        "### The hybrid's kp3 = 20000 (NOTES 19)",
        "",
        f"eq. 14 scales the PD by M0, so joint 3's loop has omega_n = sqrt(kp3) = {np.sqrt(kp3):.4g} rad/s and "
        f"omega_n Ts = {np.sqrt(kp3) * ps.Ts:.3g} at Ts = {ps.Ts:g} s (CTC-PD's kp3 = {ps.ctc_pd.kp[2]:g} gives "
        f"{np.sqrt(ps.ctc_pd.kp[2]) * ps.Ts:.3g})" + f"; M0(3,3) = {m33:.4g} kg m^2" + ". "
        "Measured with the published gains: joints 1-3 saturated "
        + ", ".join(f"{100 * v:.3g} %" for v in hp["saturation_fraction"][:3])
        + " of the time, RMS error "
        + ", ".join(f"{v:.3g}" for v in hp["rms_error_rad"][:3])
        + " rad. With the tuned gains (kp = "
        + ", ".join(f"{v:.4g}" for v in pt.hybrid.gains.kp)
        + ", kv = "
        + ", ".join(f"{v:.4g}" for v in pt.hybrid.gains.kv)
        + "): saturated "
        + ", ".join(f"{100 * v:.3g} %" for v in ht["saturation_fraction"][:3])
        + ", RMS error "
        + ", ".join(f"{v:.3g}" for v in ht["rms_error_rad"][:3])
        + " rad.",
        "",
        "## Scenario `limits`: constraints bind",
        "",
        "Start "
        + ", ".join(f"{v:.3g}" for v in lim.q_start)
        + " rad, goal "
        + ", ".join(f"{v:.3g}" for v in lim.q_goal)
        + " rad, both inside Table 1 ("
        + "; ".join(f"[{lo:.3g}, {hi:.3g}]" for lo, hi in zip(PAPER.q_min, PAPER.q_max, strict=True))
        + ").",
        "",
    ]
    for params in ("paper", "tuned"):
        lines += [f"Parameter set `{params}`:", ""]
        lines += [_md_rows(limits_claims(results["limits", params]), ("controller", "design goal", "measured",
                                                                       "verdict")), ""]  # fmt: skip
    from irp6_mj.studies.beyond import beyond_markdown, plot_pressure, run_beyond

    beyond = run_beyond()
    write_json(runs_dir / "beyond" / "beyond.json", beyond)
    plot_pressure(beyond, runs_dir / "beyond" / "beyond.png")
    lines += [*beyond_markdown(beyond, BEYOND_FIGURE), ""]
    lines += ["## All runs", ""]
    for (scenario, params), res in results.items():
        lines += [f"### `{scenario}`, parameter set `{params}`", "", summary_table(res), "", per_joint_table(res), ""]
    path = Path(path)
    write_text(path, "\n".join(lines))
    return path
