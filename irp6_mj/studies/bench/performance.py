"""The README "Performance" section from a bench JSON object (:func:`performance_markdown`),
the sentence naming its machine (:func:`machine_line`) and the paper's execution times it
is set against (:data:`PAPER_EXECUTION_TIME_S` [s], :data:`PAPER_CLAIMED_SAVING` [-])."""

from __future__ import annotations

from typing import Any

from irp6_mj.studies.bench.report import bench_table, num, pct, span
from irp6_mj.studies.bench.stats import get_path

PAPER_EXECUTION_TIME_S = {"ctc-pd": 11.05, "mpc": 16.50, "hybrid": 13.40}
"""The paper's MATLAB execution times [s] (simulated duration not stated; Reading 22)."""
PAPER_CLAIMED_SAVING = 0.26
"""The paper's conclusion: the hybrid "saves over 26%" of MPC's computation effort."""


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
        text += f"; 1/5/15-minute load average {'/'.join(num(x) for x in load)} at the start"
        if load_end:
            text += f", {'/'.join(num(x) for x in load_end)} at the end"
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
        out.append(f"| {label} | {paper[key]:.3f} | {num(get_path(rt, (key, 'median')))}{span(get_path(rt, (key, 'spread')))} "
                   f"| {num(get_path(ct, (key, 'median')))}{span(get_path(ct, (key, 'spread')))} |")  # fmt: skip
    paper_saving = 1.0 - paper["hybrid/mpc"]
    h_ct = get_path(ct, ("hybrid/mpc", "median"))
    h_rt = get_path(rt, ("hybrid/mpc", "median"))
    claim = f"over {PAPER_CLAIMED_SAVING * 100:.0f}%"
    out += [
        "",
        f'The paper\'s conclusion says the hybrid "saves {claim} of the computation effort" of MPC; its own '
        f"times give {p['hybrid']:.2f} / {p['mpc']:.2f} = {paper['hybrid/mpc']:.3f}, a saving of "
        f"{pct(paper_saving)} (Reading 22), so the claim presumably counts something other than the whole "
        "execution time.",
    ]
    if h_ct is not None and h_rt is not None:
        verdict = "more than" if 1.0 - h_ct > PAPER_CLAIMED_SAVING else "less than"
        out[-1] += (
            f" Here the hybrid saves {pct(1.0 - h_ct)} of the MPC's controller time ({verdict} the claimed "
            f"{PAPER_CLAIMED_SAVING * 100:.0f}%) and {pct(1.0 - h_rt)} of its whole-run time; the physics "
            f"and the loop cost the same under every controller, which dilutes the whole-run saving."
        )
    mpc_ct = get_path(ct, ("mpc/ctc-pd", "median"))
    if mpc_ct is not None:
        out += [
            "",
            f"MPC / CTC-PD: the paper's whole-run ratio is {paper['mpc/ctc-pd']:.3f}; here the MPC's controller "
            f"costs {num(mpc_ct)} times CTC-PD's, because CTC-PD is a handful of vector operations "
            f"({num(get_path(bench, ('ctc_pd_step_us', 'median')))} us a step) while the MPC forms a QP every step and "
            f"hands it to the solver at {get_path(bench, ('qp', 'mpc', 'qp_solves_per_run'))} of "
            f"{get_path(bench, ('qp', 'mpc', 'steps_per_run'))} steps "
            f"({num(get_path(bench, ('mpc_step_us', 'median')))} us a step, of which the solver takes "
            f"{pct(get_path(bench, ('qp', 'mpc', 'share_of_controller_time')))}).",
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
