"""The acceptance grid's ensemble (:mod:`irp6_mj.studies.ensemble`): the grid's runs that
move under a round-off-level perturbation of the initial state, run again once per seed
(:func:`acceptance_ensemble`), each run as the grid ran it (:func:`rerun_rows`).
:func:`~irp6_mj.studies.acceptance.acceptance_markdown` judges the grid on its members."""

from __future__ import annotations

from typing import Any

from irp6_mj.control.params import ControllerSet
from irp6_mj.studies.acceptance import cell_params, row_of


def rerun_rows(rows: list[dict[str, Any]], params: str = "paper") -> list[dict[str, Any]]:
    """Each row of :func:`~irp6_mj.studies.acceptance.acceptance_grid` run again as its fields say (under whatever
    :func:`~irp6_mj.simulation.runner.initial_state_offset` is active): the same row with
    its measured fields replaced. A row's ``params`` names its parameter set (``params``
    where it names none)."""
    from irp6_mj.control.sets import parameter_set
    from irp6_mj.model.mjcf import load_model
    from irp6_mj.simulation.runner import run
    from irp6_mj.simulation.scenarios import get_scenario

    plant = load_model()
    bases: dict[str, ControllerSet] = {}
    out = []
    for r in rows:
        name = r.get("params", params)
        if name not in bases:
            bases[name] = parameter_set(name)
        base = bases[name]
        p = cell_params(base, r["controller"], r["linearisation"], r["coupling"], r)
        out.append({**r, **row_of(run(r["controller"], get_scenario(r["scenario"]), p, plant=plant).metrics, None)})
    return out


ENSEMBLE_CHUNK = 24
"""Runs per task of the ensemble's process pool."""


def _perturbed_task(task: tuple[int, list[dict[str, Any]], str]) -> dict[str, Any]:
    """One task of :func:`acceptance_ensemble`'s pool: (seed, rows, params) rerun with that
    seed's perturbation."""
    from irp6_mj.simulation.runner import initial_state_offset
    from irp6_mj.studies.ensemble import perturbation

    seed, rows, params = task
    with initial_state_offset(perturbation(seed)):
        return {"rows": rerun_rows(rows, params)}


def _perturbed(
    rows: list[dict[str, Any]], seeds: range, params: str, workers: int | None
) -> list[list[dict[str, Any]]]:
    """``rows`` rerun under each seed's perturbation, one list per seed, on ``workers``
    processes (default all CPUs; 1: this process), each run the same as in this process."""
    from irp6_mj.studies.robustness.backends import execute

    tasks = [(s, rows[i : i + ENSEMBLE_CHUNK], params) for s in seeds for i in range(0, len(rows), ENSEMBLE_CHUNK)]
    done = execute(tasks, workers=workers, worker=_perturbed_task, desc="acceptance ensemble")  # type: ignore[arg-type]
    per_seed: dict[int, list[dict[str, Any]]] = {s: [] for s in seeds}
    for (s, _, _), d in zip(tasks, done, strict=True):
        per_seed[s] += d["rows"]
    return [per_seed[s] for s in seeds]


def acceptance_ensemble(rows: list[dict[str, Any]], seeds: int, params: str = "paper",
                        workers: int | None = None) -> list[list[dict[str, Any]]]:  # fmt: skip
    """The grid's ensemble (:mod:`irp6_mj.studies.ensemble`): every row of
    :func:`~irp6_mj.studies.acceptance.acceptance_grid` (``rows``, unperturbed) run once with seed 0's perturbation; if
    none moves (:func:`~irp6_mj.studies.ensemble.largest_move` <= 1), no members. Else one
    member per seed 0 .. ``seeds`` - 1: the rows that moved under seed 0 run with that seed's
    perturbation, the others as unperturbed (running only the moved rows keeps the 16 passes
    of the 2,520 runs to the chaotic ones). The runs share ``workers`` processes (default
    all CPUs; 1: this process); the members do not depend on how many."""
    from irp6_mj.studies.ensemble import largest_move, settled

    (first,) = _perturbed(rows, range(1), params, workers)
    moved = [i for i, (a, b) in enumerate(zip(rows, first, strict=True)) if largest_move(a, b) > 1.0]
    if not moved:
        return []
    members = [settled(rows, first)]
    for again in _perturbed([rows[i] for i in moved], range(1, seeds), params, workers):
        member = list(rows)
        for i, r in zip(moved, again, strict=True):
            member[i] = settled(rows[i], r)
        members.append(member)
    return members
