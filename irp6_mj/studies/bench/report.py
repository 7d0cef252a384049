"""Markdown tables from a bench JSON object (:func:`bench_table`: per controller, the
components, the deadline table, the yardsticks, the peers and the targets; times in us and
ms), and how they write a number (:func:`num`, :func:`span`, :func:`pct`). The README
"Performance" section is :mod:`~irp6_mj.studies.bench.performance`'s."""

from __future__ import annotations

from typing import Any

from irp6_mj.studies.bench.settings import (
    BENCH_CONTROLLERS,
    LABEL,
    LINEARISATION_MODES,
    LOCKSTEP_CHUNK,
    LOCKSTEP_DYNAMICS_CALLS,
    RENDER_SIZE,
    SCENARIO,
    STEP_KEY,
)
from irp6_mj.studies.bench.stats import get_path


def num(x: Any, digits: int = 3) -> str:
    """A number with ``digits`` significant digits (integers in full); '-' if missing."""
    if x is None:
        return "-"
    x = float(x)
    if abs(x) >= 10 ** (digits - 1):
        return f"{x:,.0f}"
    return f"{x:.{digits}g}"


def span(sp: Any, digits: int = 3) -> str:
    """A min-max spread over repeats ``sp`` as " (min-max)"; '' if missing."""
    if not sp or sp[0] is None:
        return ""
    return f" ({num(sp[0], digits)}-{num(sp[1], digits)})"


def pct(x: float | None) -> str:
    """A fraction as a percentage, one decimal; '-' if missing."""
    return "-" if x is None else f"{100.0 * x:.1f}%"


def bench_table(bench: dict[str, Any]) -> str:
    """Markdown tables of a bench JSON object: per controller, components, targets."""
    s = bench.get("settings", {})
    lines = [
        f"Per controller, `{bench.get('scenario', SCENARIO)}` scenario ({num(bench.get('duration_s'))} s simulated, "
        f"{bench.get('control_steps')} control steps), median over {s.get('repeats')} repeats "
        f"(min-max over repeats in parentheses):",
        "",
        "| controller | step median [us] | step p99 [us] | controller time per run [ms] | whole run [ms] "
        "| real-time factor [x] | real-time factor, thread CPU time [x] | end to end incl. set-up [x] |",
        "|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    sp = bench.get("spread", {})
    for c in BENCH_CONTROLLERS:
        st = bench.get(STEP_KEY[c]) or {}
        ssp = st.get("spread", {})
        lines.append(
            f"| {LABEL[c]} | {num(st.get('median'))}{span(ssp.get('median'))} "
            f"| {num(st.get('p99'))}{span(ssp.get('p99'))} "
            f"| {num(get_path(bench, ('controller_time_total_ms', c)))}{span(get_path(sp, ('controller_time_total_ms', c)))} "
            f"| {num(get_path(bench, ('run_wall_ms', c)))}{span(get_path(sp, ('run_wall_ms', c)))} "
            f"| {num(get_path(bench, ('realtime_factor', c)))}{span(get_path(sp, ('realtime_factor', c)))} "
            f"| {num(get_path(bench, ('realtime_factor_cpu', c)))}{span(get_path(sp, ('realtime_factor_cpu', c)))} "
            f"| {num(get_path(bench, ('realtime_factor_end_to_end', c)))} |"
        )
    qs = bench.get("qp_solve_us") or {}
    dyn = bench.get("dynamics_terms_us") or {}
    rne = bench.get("analytic_rne_us") or {}
    mpcq = get_path(bench, ("qp", "mpc")) or {}
    hq = get_path(bench, ("qp", "hybrid")) or {}
    it = bench.get("qp_iterations") or {}
    size = "x".join(str(v) for v in s.get("render_size", RENDER_SIZE))
    render = num(bench.get("render_fps")) + span(sp.get("render_fps")) if bench.get("render_fps") is not None else (
        f"not measured: {bench.get('render_error')}")  # fmt: skip
    lines += [
        "",
        "| quantity | median | p99 | note |",
        "|---|---:|---:|---|",
        f"| MPC QP solve, one backend call [us] | {num(qs.get('median'))}{span(get_path(qs, ('spread', 'median')))} "
        f"| {num(qs.get('p99'))} | {bench.get('qp_solver')}; {mpcq.get('backend_calls_per_run')} calls per run, "
        f"{mpcq.get('qp_skipped_per_run')} of {mpcq.get('steps_per_run')} steps skip the solver; "
        f"QP share of MPC controller time {pct(mpcq.get('share_of_controller_time'))} |",
        f"| hybrid QP solve, one backend call [us] | {num(get_path(hq, ('solve_us', 'median')))} "
        f"| {num(get_path(hq, ('solve_us', 'p99')))} | {hq.get('backend_calls_per_run')} calls per run; "
        f"QP share of hybrid controller time {pct(hq.get('share_of_controller_time'))} |",
        f"| MuJoCo dynamics terms, one call [us] | {num(dyn.get('median'))}{span(get_path(dyn, ('spread', 'median')))} "
        f"| {num(dyn.get('p99'))} | `MujocoDynamics(validate=False)`, M, N, G, F |",
        f"| analytic Newton-Euler, one call [us] | {num(rne.get('median'))}{span(get_path(rne, ('spread', 'median')))} "
        f"| {num(rne.get('p99'))} | `AnalyticDynamics`, numpy |",
        f"| rendering {size} [frames/s] | {render} | | ghost and overlay, encoder excluded; "
        f"MUJOCO_GL={get_path(bench, ('machine', 'mujoco_gl'))} |",
        f"| MPC QP iterations per solved step | {num(it.get('median'))} | max {num(it.get('max'))} "
        f"| {bench.get('qp_solved_steps')} solved steps; fallbacks {bench.get('qp_fallbacks')} |",
        f"| hybrid / MPC controller time | {num(bench.get('hybrid_over_mpc_controller_time'))}"
        f"{span(sp.get('hybrid_over_mpc_controller_time'))} | | whole run: "
        f"{num(bench.get('hybrid_over_mpc_run_time'))} |",
        "",
        "MPC step by linearisation (`mpc.linearisation`, `hybrid.mpc.linearisation`), median over repeats:",
        "",
        "| linearisation | MPC step median [us] | MPC step p99 [us] | hybrid step median [us] | hybrid step p99 [us] |",
        "|---|---:|---:|---:|---:|",
    ]
    for mode in LINEARISATION_MODES:
        m_, h_ = get_path(bench, ("mpc_step_us_by_linearisation", mode)) or {}, get_path(
            bench, ("hybrid_step_us_by_linearisation", mode)) or {}  # fmt: skip
        lines.append(f"| {mode} | {num(m_.get('median'))} | {num(m_.get('p99'))} | {num(h_.get('median'))} "
                     f"| {num(h_.get('p99'))} |")  # fmt: skip
    lines += _ratio_lines(bench)
    lines += [
        "",
        "| target | threshold | measured | result |",
        "|---|---:|---:|---|",
    ]
    for name, t in (bench.get("targets") or {}).items():
        if not isinstance(t, dict):
            continue
        unit = f" {t['unit']}" if t.get("unit") else ""
        quick = (bench.get("settings") or {}).get("quick")
        res = {True: "pass", False: "**fail**", None: "not judged (--quick)" if quick else "not measured"}[
            t.get("pass")
        ]
        lines.append(f"| {t.get('description', name)} | {t['op']} {num(t['threshold'])}{unit} "
                     f"| {num(t.get('measured'))}{unit} | {res} |")  # fmt: skip
    tr = bench.get("target_ratios") or {}
    spans = {w: tr.get(f"{k}_range") or [None] for w, k in (("fixed / DAQP warm", "fixed_step_over_daqp_warm"),
             ("successive / fixed", "successive_over_fixed"), ("fixed / dynamics call", "fixed_step_over_dynamics_call"),
             ("successive / dynamics call", "successive_step_over_dynamics_call"),
             ("hybrid / MPC", "hybrid_over_mpc_controller_time"))}  # fmt: skip
    spans = {w: r for w, r in spans.items() if r[0] is not None}  # a record from before a target lacks its range
    if spans:
        lines += ["", "The ratio targets are taken in lockstep: each round runs one loop per linearisation, in turn "
                  f"{LOCKSTEP_CHUNK} control steps each, DAQP warm on the fixed-model loop's QPs after each of its "
                  f"chunks and {LOCKSTEP_DYNAMICS_CALLS} MuJoCo dynamics-terms calls after each of the successive "
                  "loop's, then an MPC and a hybrid loop the same way; a target's value is the median over rounds of "
                  "the round's ratio of medians (of controller times for hybrid / MPC; range over rounds: "
                  + "; ".join(f"{w} {num(r[0])}-{num(r[1])}" for w, r in spans.items()) + ")."]  # fmt: skip
    lines += ["", "Garbage is collected before each timed piece, and what survives stays out of later collections "
              "while the bench runs (`gc.freeze`, as a real-time Python loop would be set up)."]  # fmt: skip
    return "\n".join(lines) + "\n"


_YARDSTICKS = {"mj_step": "one `mj_step` of the plant", "cholesky_solve": "Cholesky factor and solve, MPC Hessian's size",
               "matvec_W_xi": "the fixed-model step's product `W xi`", "matvec_rows": "the rows `[I; A] z`"}  # fmt: skip


def _ratio_lines(bench: dict[str, Any]) -> list[str]:
    """The deadline table of every controller's step, the yardsticks and the peers on the
    fixed-model MPC's QPs (each as a time and as a ratio to DAQP warm), from ``bench``."""
    lines = ["", "Every controller's step against a 1 ms deadline (all repeats):", "",
             "| step | p50 [us] | p99 [us] | p99.9 [us] | max [us] | over 1 ms | longest run over 1 ms |",
             "|---|---:|---:|---:|---:|---:|---:|"]  # fmt: skip
    rows = [(LABEL[c], bench.get(STEP_KEY[c])) for c in BENCH_CONTROLLERS]
    for key, who in (("mpc_step_us_by_linearisation", "MPC"), ("hybrid_step_us_by_linearisation", "hybrid")):
        rows += [(f"{who}, {mode}", get_path(bench, (key, mode))) for mode in LINEARISATION_MODES]
    for label, st in rows:
        st = st or {}
        lines.append(f"| {label} | {num(st.get('p50', st.get('median')))} | {num(st.get('p99'))} | {num(st.get('p99.9'))} "
                     f"| {num(st.get('max'))} | {st.get('deadline_misses', '-')} | {st.get('longest_miss_run', '-')} |")  # fmt: skip
    ys = bench.get("yardsticks_us") or {}
    sizes = bench.get("mpc_sizes") or {}
    if ys:
        lines += ["", f"Yardsticks of this machine, timed in the same run (MPC sizes: {sizes.get('nU')} variables, "
                  f"{sizes.get('nc')} rows; `W` is {sizes.get('W_rows')} x {sizes.get('W_cols')}):", "",
                  "| yardstick | p50 [us] | p99 [us] |", "|---|---:|---:|"]  # fmt: skip
        for k, label in _YARDSTICKS.items():
            lines.append(f"| {label} | {num(get_path(ys, (k, 'median')))} | {num(get_path(ys, (k, 'p99')))} |")
        dyn = bench.get("dynamics_terms_us") or {}
        lines.append(f"| one MuJoCo dynamics-terms call | {num(dyn.get('median'))} | {num(dyn.get('p99'))} |")
    peers = bench.get("peers") or {}
    if peers:
        ref = get_path(peers, ("daqp-warm", "median"))
        fixed = get_path(bench, ("mpc_step_us_by_linearisation", "initial")) or {}
        lines += ["", f"Peers on the fixed-model MPC's {bench.get('peer_qps')} QPs (the hard QP of every step, solved "
                  "in order; warm peers set up once, set-up apart), against the MPC's whole step on the same run:", "",
                  "| solver | p50 [us] | p99 [us] | max [us] | p50 / DAQP warm | set-up [ms] | QPs reached | "
                  "no solution | disagree |", "|---|---:|---:|---:|---:|---:|---:|---:|---:|"]  # fmt: skip
        tr = bench.get("target_ratios") or {}  # the lockstep ratio where measured, else that of the medians
        lockstep = (tr.get("fixed_step_over_daqp_warm_range") or [None])[0] is not None
        r0_text = f"{num(tr['fixed_step_over_daqp_warm'])} (in lockstep)" if lockstep else num(
            fixed.get("median") / ref if fixed.get("median") and ref else None)  # fmt: skip
        lines.append(f"| this project: fixed-model MPC, whole step | {num(fixed.get('median'))} | {num(fixed.get('p99'))} "
                     f"| {num(fixed.get('max'))} | {r0_text} | | | | |")  # fmt: skip
        for name, st in peers.items():
            r = st.get("median") / ref if st.get("median") and ref else None
            lines.append(f"| {name} | {num(st.get('median'))} | {num(st.get('p99'))} | {num(st.get('max'))} | {num(r)} "
                         f"| {num(st.get('setup_ms'))} | {st.get('qps_reached')} | {st.get('failed')} "
                         f"| {st.get('disagree')} |")  # fmt: skip
        skipped = bench.get("peers_skipped") or []
        lines += ["", "Not installed, skipped: " + (", ".join(skipped) if skipped else "none") + ". QPs reached: a "
                  "pass stops after its time budget, so a slow peer covers the first QPs only. No solution: the solver "
                  "reports none (the hard QP is infeasible where the MPC's exact soft limits cross, and "
                  "the MPC then solves its least-violation stages); disagree: a solution more than 1e-4 from "
                  "DAQP warm's."]  # fmt: skip
    return lines
