"""What the README says of the reproduction's numbers (generated from the record of
:func:`irp6_mj.studies.report.run_reproduction`): the results tables with each ensemble's
median and range (:func:`results_markdown`, :func:`readme_results`), and which numbers are
exact, which are ensembles and which depend on the machine (:func:`numbers_markdown`)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from irp6_mj.studies.reproduction import ensemble_samples


def results_markdown(data: dict[str, Any]) -> str:
    """The README's results: the summary table of every scenario and parameter set from
    the record of :func:`run_reproduction`, each ensemble's numbers as median (range)."""
    from irp6_mj.studies.ensemble import merge_texts
    from irp6_mj.studies.tables import summary_table

    def one(d: dict[str, Any]) -> str:
        out = []
        for key, res in d["results"].items():
            scenario, params = key.split("-", 1)
            out += [f"**Scenario `{scenario}`, parameter set `{params}`**", "", summary_table(res), ""]
        return "\n".join(out).rstrip("\n")

    return merge_texts([one(d) for d in ensemble_samples(data)])


def readme_results(runs: Path) -> str:
    """:func:`results_markdown` of ``runs/reproduction.json`` (written by ``irp6 report``)."""
    import json

    return results_markdown(json.loads((Path(runs) / "reproduction.json").read_text()))


def moved_runs(data: dict[str, Any]) -> tuple[list[str], list[str]]:
    """The compare runs of the record of :func:`run_reproduction` that are ensembles (their
    members differ) and those that are single runs, each as ``"<controller> on <scenario>,
    parameter set <params>"``."""
    members = (data.get("ensembles") or {}).get("results") or []
    moved, still = [], []
    for key, res in data["results"].items():
        scenario, params = key.split("-", 1)
        for name, m in res.items():
            label = f"{name} on `{scenario}`, parameter set `{params}`"
            (moved if any(s[key][name] != m for s in members) else still).append(label)
    return moved, still


def moved_acceptance(data: dict[str, Any]) -> tuple[list[str], int]:
    """The acceptance grid's runs that are ensembles in the record of :func:`run_reproduction`:
    the variants they belong to (``"<controller> on <scenarios>"``) and how many runs."""
    rows = data.get("acceptance") or []
    members = (data.get("ensembles") or {}).get("acceptance") or []
    moved = [r for i, r in enumerate(rows) if any(m[i] != r for m in members)]
    where: dict[str, set[str]] = {}
    for r in moved:
        variant = f"{r['controller']}{' (coupling predicted)' if r.get('coupling') == 'predicted' else ''}"
        variant += "" if r.get("params", "paper") == "paper" else f" (PD gains `{r['params']}`)"
        where.setdefault(variant, set()).add(f"`{r['scenario']}`")
    labels = [f"{v} on {' and '.join(sorted(s))}" for v, s in sorted(where.items())]
    return labels, len(moved)


def numbers_markdown(data: dict[str, Any]) -> str:
    """The README's "Which numbers hold on your machine" section from the record of
    :func:`run_reproduction`: what is exact, what is an ensemble (the runs named from the
    record), where a reader's machine differs, what depends on the machine."""
    from irp6_mj.control.sets import parameter_set
    from irp6_mj.studies.ensemble import ENSEMBLE_SEEDS, MOVE_ATOL, MOVE_RTOL, PERTURBATION_RAD, ROUND_OFF_FLOOR
    from irp6_mj.studies.kernel import PINNED_KERNEL

    kp3 = parameter_set("paper").hybrid.gains.kp[2]
    moved, still = moved_runs(data)
    grid, n_grid = moved_acceptance(data)
    kernels = sorted(set((data.get("blas") or {}).values()))
    seeds = int(data.get("seeds") or ENSEMBLE_SEEDS)  # the record's ensembles, or the default for an older record
    return "\n".join(
        [
            "Three kinds of numbers appear in this README and in REPRODUCTION.md:",
            "",
            "* **Exact** (the same on every machine to the digits printed): every run whose metrics move by less than "
            f"{MOVE_RTOL:g} relative (plus {MOVE_ATOL:g} absolute) when its initial state is moved by "
            f"{PERTURBATION_RAD:g} rad per joint ({'; '.join(still) or 'none'} among the compare runs), and the "
            "parameter tables, the equilibria, the torque q_d needs. They are printed as single numbers. Values "
            f"below {ROUND_OFF_FLOOR:g} print as `< {ROUND_OFF_FLOOR:g}`: such digits are round-off and differ "
            "between BLAS kernels.",
            f"* **Ensembles** (a distribution, not a number): runs that move by more than that ({'; '.join(moved) or 'none'} "
            "among the compare runs; in the T_ref sweep, the hybrid's cells; in the acceptance grid, "
            + (f"{n_grid} of its {len(data.get('acceptance') or [])} runs, of {', '.join(grid)}" if n_grid else "none")
            + "). The hybrid with the paper's "
            f"kp3 = {kp3:g} is linearly unstable between its torque limits (Reading 19) and amplifies round-off, "
            "so one run of it is one sample, and a different BLAS kernel, CPU or compiler draws another. Such a run is "
            f"shown as `median (low to high)` over {seeds} runs, each started {PERTURBATION_RAD:g} rad off "
            "per joint (deterministic seeds), printed to the digits the range allows "
            "(`irp6_mj.studies.ensemble.spread_text`); a verdict that differs between members names each reading, "
            "marked `(varies with round-off)`, and the acceptance grid judges each such run on its ensemble (the "
            f"median of its numbers over the {seeds} runs; a fallback, or a joint that never enters its range, in any of "
            "them counts), counting beside it the single runs in which a cell fails.",
            "* **Where your machine differs.** `irp6 report` computes with one BLAS thread under one OpenBLAS "
            f"kernel, `OPENBLAS_CORETYPE={PINNED_KERNEL}`, the baseline every x86-64 CPU runs (`irp6_mj.studies.kernel`"
            + (f"; the committed record ran numpy's OpenBLAS {', '.join(kernels)} kernel" if kernels else "")
            + "): on any x86-64 machine with the same numpy and MuJoCo, REPRODUCTION.md and the tables here come out "
            "the same but for timings, ensembles included. On another architecture (an ARM laptop) or with a numpy "
            "built on another BLAS, and in `irp6 run` and `irp6 compare`, which use the kernel your CPU picks (as do "
            "the robustness studies and the leaderboard in docs/), exact numbers stay, while an ensemble draws its own "
            f"{seeds} samples: expect the same verdicts and ranges that overlap, not the same digits.",
            "* **Timings** (controller time per step, whole-run times, `irp6 bench`): they depend on the CPU, its "
            "load and the BLAS kernel. `irp6 bench` states its targets as ratios to yardsticks and peers it measures "
            "in the same run (one `mj_step`, one dynamics-terms call, a Cholesky solve, DAQP called directly), the "
            "ratios in lockstep (the MPC's linearisations and DAQP on the same QPs, and the MPC and the hybrid, take "
            "turns every few dozen control steps, so a machine whose speed drifts moves both sides of a ratio alike), so they pass or "
            "fail alike on a faster or slower machine; its absolute microseconds are this machine's.",
        ]
    )


def readme_numbers(runs: Path) -> str:
    """:func:`numbers_markdown` of ``runs/reproduction.json`` (written by ``irp6 report``)."""
    import json

    return numbers_markdown(json.loads((Path(runs) / "reproduction.json").read_text()))
