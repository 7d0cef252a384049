"""REPRODUCTION.md rendered from the reproduction record (:func:`reproduction_markdown`; the
record is :func:`~irp6_mj.studies.report.run_reproduction`'s): the paper's claims, the
tables, the OSQP and tuning notes, the studies beyond the paper, each ensemble member's
text merged (:func:`ensemble_samples`)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from irp6_mj.studies.claims import joints_txt, limits_claims, paper_claims
from irp6_mj.studies.tables import md_rows, per_joint_table, summary_table

BEYOND_FIGURE = "videos/figures/beyond.png"
"""Where REPRODUCTION.md expects the "Beyond the paper" figure (``scripts/regenerate.py``
copies it there from ``<runs>/beyond/beyond.png``)."""


def osqp_lines(runs: list[dict[str, Any]]) -> list[str]:
    """Bullets of :func:`osqp_runs`' records."""
    out = ["* The OSQP backend on the same QPs (`--set mpc.solver=osqp`, parameter set `paper`):"]
    for r in runs:
        it = r["qp_iterations"]
        out.append(f"  {r['controller']} on `{r['scenario']}`: {r['qp_fallbacks']} fallbacks in "
                   f"{r['qp_solved_steps']} solved steps, iterations median {it['median']:.4g}, max {it['max']:.4g}.")  # fmt: skip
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


def ensemble_samples(data: dict[str, Any]) -> list[dict[str, Any]]:
    """The reproduction record once per ensemble member (each part of :data:`~irp6_mj.studies.report.ENSEMBLE_SECTIONS`
    that moved replaced by that member's runs, the rest as run; the acceptance grid stays, since
    :func:`~irp6_mj.studies.acceptance.acceptance_markdown` judges it on all its members at
    once), or the record alone when nothing moved (or it holds no ``ensembles``)."""
    ens = data.get("ensembles") or {}
    n = max((len(v) for v in ens.values()), default=0)
    if n == 0:
        return [data]
    out = []
    for i in range(n):
        d = dict(data)
        for name, members in ens.items():
            if not members or name == "acceptance":  # judged on its members by acceptance_markdown
                continue
            if name == "sweep":
                d["beyond"] = {**data["beyond"], "sweep": members[i]}
            else:
                d[name] = members[i]
        out.append(d)
    return out


def reproduction_markdown(data: dict[str, Any]) -> str:
    """REPRODUCTION.md from the record of :func:`run_reproduction` (no simulation here): the
    report rendered from each of :func:`ensemble_samples` and merged
    (:func:`irp6_mj.studies.ensemble.merge_texts`), so a number that moves under round-off
    prints as its ensemble's median and range and a verdict that moves names each reading."""
    from irp6_mj.errors import ParameterError
    from irp6_mj.studies.ensemble import merge_texts

    texts = [_markdown_of(d) for d in ensemble_samples(data)]
    try:
        return merge_texts(texts)
    except ParameterError as exc:  # members whose reports differ in shape: the unperturbed one, said so
        return _markdown_of(data) + f"\n\n(The ensemble's reports could not be merged line by line: {exc}.)\n"


def _ensemble_line(data: dict[str, Any]) -> str:
    from irp6_mj.studies.ensemble import ensemble_note

    names = {"results": "the compare runs", "osqp": "the OSQP runs", "sweep": "the T_ref sweep",
             "acceptance": "the acceptance grid"}  # fmt: skip
    ens = data.get("ensembles")
    if ens is None:
        return "* Ensembles: not run (a record without them)."
    return "* " + ensemble_note({names.get(k, k): len(v) for k, v in ens.items()})


def _blas_line(data: dict[str, Any]) -> list[str]:
    from irp6_mj.studies.kernel import PINNED_KERNEL

    kernels = sorted(set((data.get("blas") or {}).values()))
    if not kernels:
        return []
    return [f"* Arithmetic: numpy's OpenBLAS ran its {', '.join(kernels)} kernel on one thread "
            f"(`OPENBLAS_CORETYPE={PINNED_KERNEL}`, set for the report's runs on x86-64, whatever kernel and core "
            "count this CPU has), so any x86-64 machine with the same numpy computes the same bits."]  # fmt: skip


def _markdown_of(data: dict[str, Any]) -> str:
    """REPRODUCTION.md from one sample of the record."""
    from irp6_mj.control.sets import TUNED_JSON, parameter_set
    from irp6_mj.model.params import PAPER
    from irp6_mj.simulation.scenarios import get_scenario
    from irp6_mj.studies.acceptance import acceptance_markdown
    from irp6_mj.studies.beyond_output import beyond_markdown
    from irp6_mj.studies.reference_choice import reference_markdown

    results, runs_dir = data["results"], data["runs_dir"]
    sc = get_scenario("paper")
    lim = get_scenario("limits")
    ps, pt = parameter_set("paper"), parameter_set("tuned")
    kp3 = ps.hybrid.gains.kp[2]
    need = np.asarray(data["required_torque_nm"])
    m33 = data["M0_33"]
    lines = [
        "# Reproduction report",
        "",
        "Generated by `irp6 report` from fresh runs of `irp6 compare` (the JSON files are written to "
        f"`{runs_dir}/<scenario>-<params>/compare.json`). Do not edit by hand: every number below is measured.",
        "",
        f"* Scenario `paper`: {sc.description}; {sc.duration:g} s simulated, Ts = {ps.Ts:g} s.",
        f"* Scenario `limits`: {lim.description}; {lim.duration:g} s simulated.",
        "* Parameter set `paper`: the paper's gains and weights (Reading 12, 18, 19). Parameter set `tuned`: "
        f"PD gains from the systematic search of `irp6 tune` (`{TUNED_JSON.name}`), MPC weights unchanged.",
        *_tuning_lines(TUNED_JSON),
        "* Torque that following q_d exactly needs on `paper` (eq. 1 along the trajectory), peak per joint: "
        + ", ".join(f"{v:.0f}" for v in need)
        + " N m against eq. 5's "
        + ", ".join(f"{v:.0f}" for v in PAPER.torque_limit)
        + " N m"
        + (
            f": joint(s) {joints_txt([j for j in range(6) if need[j] > PAPER.torque_limit[j]])} cannot follow "
            "q_d during the move under any controller."
            if np.any(need > PAPER.torque_limit)
            else "."
        ),  # fmt: skip
        f"* MPC QP backend: {results['paper-paper']['mpc'].get('qp_solver')}; hybrid: "
        f"{results['paper-paper']['hybrid'].get('qp_solver')}.",
        *osqp_lines(data["osqp"]),
        _ensemble_line(data),
        *_blas_line(data),
        "",
        "## The paper's results beside this project's",
        "",
    ]
    for params in ("paper", "tuned"):
        lines += [f"### Parameter set `{params}`, scenario `paper`", ""]
        rows = paper_claims(results[f"paper-{params}"], sc)
        lines += [md_rows(rows, ("paper states", "measured", "verdict", "why")), ""]

    hp, ht = results["paper-paper"]["hybrid"], results["paper-tuned"]["hybrid"]
    lines += [
        "### The hybrid's kp3 = 20000 (Reading 19)",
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
        lines += [md_rows(limits_claims(results[f"limits-{params}"]), ("controller", "design goal", "measured",
                                                                       "verdict")), ""]  # fmt: skip
    lines += [*beyond_markdown(data["beyond"], BEYOND_FIGURE), ""]
    lines += reference_markdown(data.get("reference", []), ps.mpc.problem.reference)
    lines += acceptance_markdown(data.get("acceptance", []), (data.get("ensembles") or {}).get("acceptance"))
    if "M_44" in data:
        m44 = data["M_44"]
        lines += [f"Joint 4's inertia M(4,4) in the model the `initial` linearisation holds (q = 0): {m44['q0']:.3g} "
                  f"kg m^2; at the `limits` goal, joint 5 turned to {lim.q_goal[4]:g} rad: {m44['limits_goal']:.3g} kg m^2 "
                  "(Reading 26).", ""]  # fmt: skip
    lines += ["## All runs", ""]
    for key, res in results.items():
        scenario, params = key.split("-", 1)
        lines += [f"### `{scenario}`, parameter set `{params}`", "", summary_table(res), "", per_joint_table(res), ""]
    return "\n".join(lines)
