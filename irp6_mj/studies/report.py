"""The reproduction report (REPRODUCTION.md): fresh runs of both scenarios with both
parameter sets (:func:`run_reproduction`, which writes each ``compare.json``), rendered
from those records (:func:`~irp6_mj.studies.reproduction.reproduction_markdown`)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np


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


def osqp_runs(params: Any) -> list[dict[str, Any]]:
    """The OSQP backend on the MPC's problems (why it is not the default): one record per
    controller and scenario (fallbacks, solved steps, iterations)."""
    from dataclasses import replace

    from irp6_mj.simulation.runner import run

    out = []
    for scenario in ("paper", "limits"):
        for name in ("mpc", "hybrid"):
            p = replace(params, mpc=replace(params.mpc, solver="osqp"),
                        hybrid=replace(params.hybrid, mpc=replace(params.hybrid.mpc, solver="osqp")))  # fmt: skip
            m = run(name, scenario, p).metrics
            out.append({"controller": name, "scenario": scenario, "qp_fallbacks": m["qp_fallbacks"],
                        "qp_solved_steps": m["qp_solved_steps"], "qp_iterations": m["qp_iterations"]})  # fmt: skip
    return out


SCENARIOS = ("paper", "limits")
PARAMETER_SETS = ("paper", "tuned")


def compare_all() -> dict[str, dict[str, dict[str, Any]]]:
    """``compare`` of every controller on each of :data:`SCENARIOS` with each of
    :data:`PARAMETER_SETS`: ``{"<scenario>-<params>": {controller: metrics}}``."""
    from irp6_mj.simulation.runner import compare

    return {f"{scenario}-{params}": {k: r.metrics for k, r in compare(scenario, params).items()}
            for scenario in SCENARIOS for params in PARAMETER_SETS}  # fmt: skip


ENSEMBLE_SECTIONS = ("results", "osqp", "sweep", "acceptance")
"""The parts of the reproduction record re-run as ensembles (:func:`irp6_mj.studies.ensemble.ensemble`)
when a run in them moves: the compare runs, the OSQP runs, the T_ref sweep, and the acceptance
grid (:func:`irp6_mj.studies.acceptance_ensemble.acceptance_ensemble`: of its 2,520 runs only those that
moved run once per seed). The robustness study (a process pool, runs of the MPC alone) and the
torque q_d needs are single."""


def run_reproduction(runs_dir: Path | None = None, progress: Callable[[str], None] | None = None,
                     seeds: int | None = None) -> dict[str, Any]:  # fmt: skip
    """Everything REPRODUCTION.md shows, measured: ``compare`` on both scenarios with both
    parameter sets (each ``compare.json`` written under ``runs_dir``), the OSQP runs, the
    torque q_d needs, M0(3,3), the "Beyond the paper" study and the acceptance grid; each
    part of :data:`ENSEMBLE_SECTIONS` also as an ensemble of ``seeds`` (default
    :data:`~irp6_mj.studies.ensemble.ENSEMBLE_SEEDS`) perturbed runs where it moves
    (``ensembles``: the members per part, empty where nothing moved). Also written as
    ``runs_dir/reproduction.json``, from which
    :func:`~irp6_mj.studies.reproduction.reproduction_markdown` renders.
    ``progress`` is told each phase as it starts. Computed under one BLAS kernel
    (:func:`irp6_mj.studies.kernel.call_pinned`, in a child process on x86-64, so ``progress``
    must pickle: a module-level function), so the record is the same on any x86-64 machine."""
    from irp6_mj.studies.kernel import call_pinned

    return call_pinned(_reproduce, runs_dir, progress, seeds)


def _reproduce(runs_dir: Path | None, progress: Callable[[str], None] | None, seeds: int | None) -> dict[str, Any]:
    """:func:`run_reproduction` in this process, under whatever BLAS kernel it runs."""
    from functools import partial

    from irp6_mj.control.sets import parameter_set
    from irp6_mj.io import write_json
    from irp6_mj.model.dynamics import MujocoDynamics
    from irp6_mj.model.mjcf import load_model
    from irp6_mj.simulation.scenarios import get_scenario
    from irp6_mj.studies.acceptance import acceptance_record
    from irp6_mj.studies.acceptance_ensemble import acceptance_ensemble
    from irp6_mj.studies.bench.machine import blas_info
    from irp6_mj.studies.beyond import pressure_sweep, run_beyond
    from irp6_mj.studies.beyond_output import plot_pressure
    from irp6_mj.studies.ensemble import ENSEMBLE_SEEDS, ensemble
    from irp6_mj.studies.reference_choice import reference_runs

    runs_dir = Path("runs") if runs_dir is None else Path(runs_dir)
    say = progress or (lambda text: None)
    seeds = ENSEMBLE_SEEDS if seeds is None else seeds
    say("every controller on both scenarios with both parameter sets")
    results = compare_all()
    for key, metrics in results.items():
        write_json(runs_dir / key / "compare.json", list(metrics.values()))
    say("the MPC beyond the paper (T_ref sweep, robustness by linearisation)")
    beyond = run_beyond()
    write_json(runs_dir / "beyond" / "beyond.json", beyond)
    plot_pressure(beyond, runs_dir / "beyond" / "beyond.png")
    say("the exact soft limits at any tracking pressure (T_ref x psi grid)")
    acceptance = acceptance_record()
    write_json(runs_dir / "beyond" / "acceptance.json", acceptance)
    say("the MPC under both references")
    reference = reference_runs()
    say("the OSQP backend, the torque q_d needs")
    osqp = osqp_runs(parameter_set("paper"))
    t_refs = tuple(beyond["t_refs"])
    producers: dict[str, tuple[Callable[[], Any], Any]] = {  # picklable: the members run on a process pool
        "results": (compare_all, results),
        "osqp": (partial(osqp_runs, parameter_set("paper")), osqp),
        "sweep": (partial(pressure_sweep, t_refs=t_refs), beyond["sweep"]),
    }
    ensembles: dict[str, list[Any]] = {}
    for name in ENSEMBLE_SECTIONS[:-1]:
        produce, nominal = producers[name]
        say(f"round-off check of the {name} ({seeds} perturbed runs of each where it moves)")
        ensembles[name] = list(ensemble(produce, seeds, nominal=nominal, workers=None).members)
    say(f"round-off check of the acceptance grid ({seeds} perturbed runs of each run that moves)")
    ensembles["acceptance"] = acceptance_ensemble(acceptance, seeds)
    dyn = MujocoDynamics(load_model())
    M0 = dyn(np.zeros(6), np.zeros(6)).M  # the model the `initial` linearisation holds
    data = {
        "runs_dir": str(runs_dir),
        "results": results,
        "osqp": osqp,
        "required_torque_nm": required_torque(get_scenario("paper")).tolist(),
        "M0_33": float(M0[2, 2]),
        "M_44": {
            "q0": float(M0[3, 3]),
            "limits_goal": float(dyn(get_scenario("limits").q_goal, np.zeros(6)).M[3, 3]),
        },
        "beyond": beyond,
        "acceptance": acceptance,
        "reference": reference,
        "ensembles": ensembles,
        "seeds": seeds,
        "blas": {name: lib["kernel"] for name, lib in blas_info()["openblas"].items()},
    }
    write_json(runs_dir / "reproduction.json", data)
    return data


def write_reproduction(path: Path, runs_dir: Path | None = None, progress: Callable[[str], None] | None = None,
                       seeds: int | None = None) -> Path:  # fmt: skip
    """:func:`run_reproduction`, then the report rendered from its record to ``path``."""
    from irp6_mj.io import write_text
    from irp6_mj.studies.reproduction import reproduction_markdown

    path = Path(path)
    write_text(path, reproduction_markdown(run_reproduction(runs_dir, progress, seeds)))
    return path
