"""Markdown from a bench JSON object: :func:`bench_table`, :func:`machine_line` and the
README "Performance" section (:func:`performance_markdown`)."""

from __future__ import annotations

from typing import Any

from irp6_mj.studies.bench.settings import (
    BENCH_CONTROLLERS,
    LABEL,
    LINEARISATION_MODES,
    LOCKSTEP_CHUNK,
    RENDER_SIZE,
    SCENARIO,
    STEP_KEY,
)
from irp6_mj.studies.bench.stats import get_path

PAPER_EXECUTION_TIME_S = {"ctc-pd": 11.05, "mpc": 16.50, "hybrid": 13.40}
"""The paper's MATLAB execution times [s] (simulated duration not stated; Reading 22)."""
PAPER_CLAIMED_SAVING = 0.26
"""The paper's conclusion: the hybrid "saves over 26%" of MPC's computation effort."""


def _f(x: Any, digits: int = 3) -> str:
    """A number with ``digits`` significant digits (integers in full); '-' if missing."""
    if x is None:
        return "-"
    x = float(x)
    if abs(x) >= 10 ** (digits - 1):
        return f"{x:,.0f}"
    return f"{x:.{digits}g}"


def _range(sp: Any, digits: int = 3) -> str:
    if not sp or sp[0] is None:
        return ""
    return f" ({_f(sp[0], digits)}-{_f(sp[1], digits)})"


def _pct(x: float | None) -> str:
    return "-" if x is None else f"{100.0 * x:.1f}%"


def bench_table(bench: dict[str, Any]) -> str:
    """Markdown tables of a bench JSON object: per controller, components, targets."""
    s = bench.get("settings", {})
    lines = [
        f"Per controller, `{bench.get('scenario', SCENARIO)}` scenario ({_f(bench.get('duration_s'))} s simulated, "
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
            f"| {LABEL[c]} | {_f(st.get('median'))}{_range(ssp.get('median'))} "
            f"| {_f(st.get('p99'))}{_range(ssp.get('p99'))} "
            f"| {_f(get_path(bench, ('controller_time_total_ms', c)))}{_range(get_path(sp, ('controller_time_total_ms', c)))} "
            f"| {_f(get_path(bench, ('run_wall_ms', c)))}{_range(get_path(sp, ('run_wall_ms', c)))} "
            f"| {_f(get_path(bench, ('realtime_factor', c)))}{_range(get_path(sp, ('realtime_factor', c)))} "
            f"| {_f(get_path(bench, ('realtime_factor_cpu', c)))}{_range(get_path(sp, ('realtime_factor_cpu', c)))} "
            f"| {_f(get_path(bench, ('realtime_factor_end_to_end', c)))} |"
        )
    qs = bench.get("qp_solve_us") or {}
    dyn = bench.get("dynamics_terms_us") or {}
    rne = bench.get("analytic_rne_us") or {}
    mpcq = get_path(bench, ("qp", "mpc")) or {}
    hq = get_path(bench, ("qp", "hybrid")) or {}
    it = bench.get("qp_iterations") or {}
    size = "x".join(str(v) for v in s.get("render_size", RENDER_SIZE))
    render = _f(bench.get("render_fps")) + _range(sp.get("render_fps")) if bench.get("render_fps") is not None else (
        f"not measured: {bench.get('render_error')}")  # fmt: skip
    lines += [
        "",
        "| quantity | median | p99 | note |",
        "|---|---:|---:|---|",
        f"| MPC QP solve, one backend call [us] | {_f(qs.get('median'))}{_range(get_path(qs, ('spread', 'median')))} "
        f"| {_f(qs.get('p99'))} | {bench.get('qp_solver')}; {mpcq.get('backend_calls_per_run')} calls per run, "
        f"{mpcq.get('qp_skipped_per_run')} of {mpcq.get('steps_per_run')} steps skip the solver; "
        f"QP share of MPC controller time {_pct(mpcq.get('share_of_controller_time'))} |",
        f"| hybrid QP solve, one backend call [us] | {_f(get_path(hq, ('solve_us', 'median')))} "
        f"| {_f(get_path(hq, ('solve_us', 'p99')))} | {hq.get('backend_calls_per_run')} calls per run; "
        f"QP share of hybrid controller time {_pct(hq.get('share_of_controller_time'))} |",
        f"| MuJoCo dynamics terms, one call [us] | {_f(dyn.get('median'))}{_range(get_path(dyn, ('spread', 'median')))} "
        f"| {_f(dyn.get('p99'))} | `MujocoDynamics(validate=False)`, M, N, G, F |",
        f"| analytic Newton-Euler, one call [us] | {_f(rne.get('median'))}{_range(get_path(rne, ('spread', 'median')))} "
        f"| {_f(rne.get('p99'))} | `AnalyticDynamics`, numpy |",
        f"| rendering {size} [frames/s] | {render} | | ghost and overlay, encoder excluded; "
        f"MUJOCO_GL={get_path(bench, ('machine', 'mujoco_gl'))} |",
        f"| MPC QP iterations per solved step | {_f(it.get('median'))} | max {_f(it.get('max'))} "
        f"| {bench.get('qp_solved_steps')} solved steps; fallbacks {bench.get('qp_fallbacks')} |",
        f"| hybrid / MPC controller time | {_f(bench.get('hybrid_over_mpc_controller_time'))}"
        f"{_range(sp.get('hybrid_over_mpc_controller_time'))} | | whole run: "
        f"{_f(bench.get('hybrid_over_mpc_run_time'))} |",
        "",
        "MPC step by linearisation (`mpc.linearisation`, `hybrid.mpc.linearisation`), median over repeats:",
        "",
        "| linearisation | MPC step median [us] | MPC step p99 [us] | hybrid step median [us] | hybrid step p99 [us] |",
        "|---|---:|---:|---:|---:|",
    ]
    for mode in LINEARISATION_MODES:
        m_, h_ = get_path(bench, ("mpc_step_us_by_linearisation", mode)) or {}, get_path(
            bench, ("hybrid_step_us_by_linearisation", mode)) or {}  # fmt: skip
        lines.append(f"| {mode} | {_f(m_.get('median'))} | {_f(m_.get('p99'))} | {_f(h_.get('median'))} "
                     f"| {_f(h_.get('p99'))} |")  # fmt: skip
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
        lines.append(f"| {t.get('description', name)} | {t['op']} {_f(t['threshold'])}{unit} "
                     f"| {_f(t.get('measured'))}{unit} | {res} |")  # fmt: skip
    tr = bench.get("target_ratios") or {}
    spans = {w: tr.get(f"{k}_range") or [None] for w, k in (("fixed / DAQP warm", "fixed_step_over_daqp_warm"),
             ("successive / fixed", "successive_over_fixed"), ("hybrid / MPC", "hybrid_over_mpc_controller_time"))}  # fmt: skip
    if all(r[0] is not None for r in spans.values()):
        lines += ["", "The ratio targets are taken in lockstep: each round runs one loop per linearisation, in turn "
                  f"{LOCKSTEP_CHUNK} control steps each, and DAQP warm on the fixed-model loop's QPs after each of its "
                  "chunks, then an MPC and a hybrid loop the same way; a target's value is the median over rounds of "
                  "the round's ratio of medians (of controller times for hybrid / MPC; range over rounds: "
                  + "; ".join(f"{w} {_f(r[0])}-{_f(r[1])}" for w, r in spans.items()) + ")."]  # fmt: skip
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
        lines.append(f"| {label} | {_f(st.get('p50', st.get('median')))} | {_f(st.get('p99'))} | {_f(st.get('p99.9'))} "
                     f"| {_f(st.get('max'))} | {st.get('deadline_misses', '-')} | {st.get('longest_miss_run', '-')} |")  # fmt: skip
    ys = bench.get("yardsticks_us") or {}
    sizes = bench.get("mpc_sizes") or {}
    if ys:
        lines += ["", f"Yardsticks of this machine, timed in the same run (MPC sizes: {sizes.get('nU')} variables, "
                  f"{sizes.get('nc')} rows; `W` is {sizes.get('W_rows')} x {sizes.get('W_cols')}):", "",
                  "| yardstick | p50 [us] | p99 [us] |", "|---|---:|---:|"]  # fmt: skip
        for k, label in _YARDSTICKS.items():
            lines.append(f"| {label} | {_f(get_path(ys, (k, 'median')))} | {_f(get_path(ys, (k, 'p99')))} |")
        dyn = bench.get("dynamics_terms_us") or {}
        lines.append(f"| one MuJoCo dynamics-terms call | {_f(dyn.get('median'))} | {_f(dyn.get('p99'))} |")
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
        r0_text = f"{_f(tr['fixed_step_over_daqp_warm'])} (in lockstep)" if lockstep else _f(
            fixed.get("median") / ref if fixed.get("median") and ref else None)  # fmt: skip
        lines.append(f"| this project: fixed-model MPC, whole step | {_f(fixed.get('median'))} | {_f(fixed.get('p99'))} "
                     f"| {_f(fixed.get('max'))} | {r0_text} | | | | |")  # fmt: skip
        for name, st in peers.items():
            r = st.get("median") / ref if st.get("median") and ref else None
            lines.append(f"| {name} | {_f(st.get('median'))} | {_f(st.get('p99'))} | {_f(st.get('max'))} | {_f(r)} "
                         f"| {_f(st.get('setup_ms'))} | {st.get('qps_reached')} | {st.get('failed')} "
                         f"| {st.get('disagree')} |")  # fmt: skip
        skipped = bench.get("peers_skipped") or []
        lines += ["", "Not installed, skipped: " + (", ".join(skipped) if skipped else "none") + ". QPs reached: a "
                  "pass stops after its time budget, so a slow peer covers the first QPs only. No solution: the solver "
                  "reports none (the hard QP is infeasible where the MPC's exact soft limits cross, and "
                  "the MPC then solves its least-violation stages); disagree: a solution more than 1e-4 from "
                  "DAQP warm's."]  # fmt: skip
    return lines


def machine_line(bench: dict[str, Any]) -> str:
    """One sentence naming the machine and software of a bench JSON object."""
    m = bench.get("machine") or {}
    load = m.get("load_average_start")
    load_end = m.get("load_average_end")
    text = (
        f"{m.get('cpu_model')}, {m.get('cpu_count')} cores ({m.get('cpu_usable')} usable), {m.get('platform')}; "
        f"Python {m.get('python')}, numpy {m.get('numpy')}, SciPy {m.get('scipy')}, MuJoCo {m.get('mujoco')}, "
        f"OSQP {m.get('osqp')}, DAQP {m.get('daqp')}"
        + "".join(f", {k} {v}" for k, v in (m.get("peers") or {}).items() if v)
        + f"; MUJOCO_GL={m.get('mujoco_gl')}"
    )
    if m.get("gl_renderer"):
        text += f" ({m['gl_renderer']})"
    blas = m.get("blas") or {}
    if blas.get("numpy_blas"):
        text += f"; numpy's BLAS {blas['numpy_blas']}"
        kernels = sorted({v.get("kernel") for v in (blas.get("openblas") or {}).values() if v.get("kernel")})
        if kernels:
            text += f" (kernel {', '.join(kernels)})"
        n = _numpy_blas_threads(bench)
        if n is not None:
            text += f" with {n} thread{'s' if n != 1 else ''}"
    if load:
        text += f"; 1/5/15-minute load average {'/'.join(_f(x) for x in load)} at the start"
        if load_end:
            text += f", {'/'.join(_f(x) for x in load_end)} at the end"
    return text


def _numpy_blas_threads(bench: dict[str, Any]) -> int | None:
    """Threads of numpy's bundled OpenBLAS in a bench JSON object (the first library listed)."""
    libs = get_path(bench, ("machine", "blas", "openblas")) or {}
    for v in libs.values():
        return v.get("threads")
    return None


def performance_markdown(bench: dict[str, Any]) -> str:
    """The README "Performance" section from a bench JSON object.

    Every number is read from ``bench`` or is one of the paper's stated values
    (:data:`PAPER_EXECUTION_TIME_S`, :data:`PAPER_CLAIMED_SAVING`).
    """
    s = bench.get("settings", {})
    p = PAPER_EXECUTION_TIME_S
    paper = {"mpc/ctc-pd": p["mpc"] / p["ctc-pd"], "hybrid/mpc": p["hybrid"] / p["mpc"],
             "hybrid/ctc-pd": p["hybrid"] / p["ctc-pd"]}  # fmt: skip
    rt = get_path(bench, ("ratios", "run_time")) or {}
    ct = get_path(bench, ("ratios", "controller_time")) or {}
    quick = " This was a `--quick` run (a smoke test): do not quote it." if s.get("quick") else ""
    out = [
        "## Performance",
        "",
        f"Measured by `irp6 bench` ({s.get('repeats')} repeats after {s.get('warmup_rounds')} warm-up round, "
        f"controllers run round-robin; medians, min-max over repeats in parentheses) on: {machine_line(bench)}. "
        f"The MPC's QP backend: {bench.get('qp_solver')}.{quick} Wall-clock times include the time slices "
        "lost to other processes on the machine (a whole run takes milliseconds, a slice several); the "
        "real-time factor by thread CPU time leaves those out.",
        "",
        bench_table(bench).rstrip("\n"),
        "",
        "### Against the paper",
        "",
        f"The paper reports MATLAB execution times of {p['ctc-pd']:.2f} s (CTC-PD), {p['mpc']:.2f} s (MPC) and "
        f"{p['hybrid']:.2f} s (hybrid), for a simulated duration it does not state, on unstated hardware. The "
        "language and the machine differ, so the seconds do not compare; the ratios do. The paper's times are "
        "presumably whole simulations, closest to the whole-run column here; the controller-time column counts "
        "the control law alone.",
        "",
        "| ratio | paper (MATLAB execution time) | here: whole run | here: controller time |",
        "|---|---:|---:|---:|",
    ]
    for key, label in (("mpc/ctc-pd", "MPC / CTC-PD"), ("hybrid/mpc", "hybrid / MPC"),
                       ("hybrid/ctc-pd", "hybrid / CTC-PD")):  # fmt: skip
        out.append(f"| {label} | {paper[key]:.3f} | {_f(get_path(rt, (key, 'median')))}{_range(get_path(rt, (key, 'spread')))} "
                   f"| {_f(get_path(ct, (key, 'median')))}{_range(get_path(ct, (key, 'spread')))} |")  # fmt: skip
    paper_saving = 1.0 - paper["hybrid/mpc"]
    h_ct = get_path(ct, ("hybrid/mpc", "median"))
    h_rt = get_path(rt, ("hybrid/mpc", "median"))
    claim = f"over {PAPER_CLAIMED_SAVING * 100:.0f}%"
    out += [
        "",
        f'The paper\'s conclusion says the hybrid "saves {claim} of the computation effort" of MPC; its own '
        f"times give {p['hybrid']:.2f} / {p['mpc']:.2f} = {paper['hybrid/mpc']:.3f}, a saving of "
        f"{_pct(paper_saving)} (Reading 22), so the claim presumably counts something other than the whole "
        "execution time.",
    ]
    if h_ct is not None and h_rt is not None:
        verdict = "more than" if 1.0 - h_ct > PAPER_CLAIMED_SAVING else "less than"
        out[-1] += (
            f" Here the hybrid saves {_pct(1.0 - h_ct)} of the MPC's controller time ({verdict} the claimed "
            f"{PAPER_CLAIMED_SAVING * 100:.0f}%) and {_pct(1.0 - h_rt)} of its whole-run time; the physics "
            f"and the loop cost the same under every controller, which dilutes the whole-run saving."
        )
    mpc_ct = get_path(ct, ("mpc/ctc-pd", "median"))
    if mpc_ct is not None:
        out += [
            "",
            f"MPC / CTC-PD: the paper's whole-run ratio is {paper['mpc/ctc-pd']:.3f}; here the MPC's controller "
            f"costs {_f(mpc_ct)} times CTC-PD's, because CTC-PD is a handful of vector operations "
            f"({_f(get_path(bench, ('ctc_pd_step_us', 'median')))} us a step) while the MPC forms a QP every step and "
            f"hands it to the solver at {get_path(bench, ('qp', 'mpc', 'qp_solves_per_run'))} of "
            f"{get_path(bench, ('qp', 'mpc', 'steps_per_run'))} steps "
            f"({_f(get_path(bench, ('mpc_step_us', 'median')))} us a step, of which the solver takes "
            f"{_pct(get_path(bench, ('qp', 'mpc', 'share_of_controller_time')))}).",
        ]
    n = _numpy_blas_threads(bench)
    if n is not None and n > 1:
        out += [
            "",
            f"numpy's OpenBLAS ran with {n} threads. Where other processes load the cores, its worker threads "
            "compete with the loop, which shows as wall-clock time above thread CPU time (compare the two "
            "real-time-factor columns); `irp6 bench --blas-threads 1` measures with one.",
        ]
    return "\n".join(out) + "\n"
