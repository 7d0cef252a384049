"""A whole leaderboard: :class:`LeaderboardSpec`, :func:`plan`, and :func:`run_leaderboard`
(plan, keep the good records already saved in ``DIR/runs/``, run the rest, score)."""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from irp6_mj.errors import ParameterError
from irp6_mj.model.plant import check_count
from irp6_mj.studies.leaderboard.arm_tasks import arm_spec_fields
from irp6_mj.studies.leaderboard.arms import ArmRef, arm_robot, not_applicable
from irp6_mj.studies.leaderboard.criteria import BY_NAME, CRITERIA, Setup, setup_for
from irp6_mj.studies.leaderboard.tasks import IRP6_TASKS, Entry, Run, Task, default_entries, make_run

FULL_LEVELS, FULL_SEEDS, FULL_SEEDS_MIXED = 8, 4, 16
QUICK_LEVELS, QUICK_SEEDS, QUICK_SEEDS_MIXED = 2, 2, 4
RUNS_DIR = "runs"
"""Sub-folder of the output folder holding one JSON record per finished run."""
NOMINAL = "nominal"
"""The ``criterion`` of a point that is the nominal run."""


@dataclass(frozen=True)
class LeaderboardSpec:
    """What a leaderboard runs.

    Attributes:
        tasks: the tasks (default :data:`~irp6_mj.studies.leaderboard.tasks.IRP6_TASKS`).
        levels: levels per criterion off nominal, integer >= 1 (first level to max).
        seeds: seeds per level of a random criterion, integer >= 1 (seeds 0 .. seeds - 1).
        seeds_mixed: seeds of a level whose first ``seeds`` runs disagree (some succeed,
            some fail), integer >= ``seeds``: the levels that carry a score's uncertainty
            get the runs (seeds ``seeds`` .. ``seeds_mixed - 1`` are added there).
        entries: the rows (default :func:`~irp6_mj.studies.leaderboard.tasks.default_entries`).
        criteria: criterion names (default all, in :data:`~irp6_mj.studies.leaderboard.criteria.CRITERIA` order).
        arm: the arm (None: the IRp-6); another arm's tasks, entries and criteria default to
            its own (:func:`~irp6_mj.studies.leaderboard.arm_tasks.arm_spec_fields`).
    """

    tasks: tuple[Task, ...] | None = None
    levels: int = FULL_LEVELS
    seeds: int = FULL_SEEDS
    seeds_mixed: int = FULL_SEEDS_MIXED
    entries: tuple[Entry, ...] | None = None
    criteria: tuple[str, ...] | None = None
    arm: ArmRef | None = None

    @classmethod
    def quick(cls) -> LeaderboardSpec:
        return cls(levels=QUICK_LEVELS, seeds=QUICK_SEEDS, seeds_mixed=QUICK_SEEDS_MIXED)

    def validated(self) -> LeaderboardSpec:
        levels = check_count(self.levels, "levels", 1)
        seeds = check_count(self.seeds, "seeds", 1)
        seeds_mixed = check_count(self.seeds_mixed, "seeds_mixed", 1)
        if seeds_mixed < seeds:
            raise ParameterError(
                f"seeds_mixed = {seeds_mixed} is below seeds = {seeds}; expected an integer >= {seeds}"
            )
        own = arm_spec_fields(self.arm) if self.arm is not None else {}
        if own:
            self = replace(self, **{k: v for k, v in own.items() if getattr(self, k) is None})
        tasks = IRP6_TASKS if self.tasks is None else tuple(self.tasks)
        if not tasks or len({t.name for t in tasks}) != len(tasks):
            raise ParameterError(f"tasks must be distinct named tasks, got {[t.name for t in tasks]}")
        tasks = tuple(t.validated() for t in tasks)
        criteria = tuple(c.name for c in CRITERIA) if self.criteria is None else tuple(self.criteria)
        for c in criteria:
            if c not in BY_NAME:
                raise ParameterError(f"criteria: unknown criterion {c!r}; expected some of {list(BY_NAME)}")
        if not criteria or len(set(criteria)) != len(criteria):
            raise ParameterError(f"criteria must name distinct criteria of {list(BY_NAME)}, got {list(criteria)}")
        entries = default_entries() if self.entries is None else tuple(self.entries)
        if not entries or len({e.name for e in entries}) != len(entries):
            raise ParameterError(f"entries must be distinct named rows, got {[e.name for e in entries]}")
        for e in entries:
            e.params()  # raises ParameterError on a bad set or override
        return replace(self, tasks=tasks, levels=levels, seeds=seeds, seeds_mixed=seeds_mixed, criteria=criteria,
                       entries=entries)  # fmt: skip

    def describe(self) -> dict[str, Any]:
        arm = "irp6" if self.arm is None or self.arm.is_irp6 else self.arm.name
        return {"arm": arm, "tasks": {t.name: t.to_dict() for t in self.tasks or ()},
                "levels_per_criterion": self.levels,
                "seeds_per_random_level": self.seeds, "seeds_per_mixed_level": self.seeds_mixed,
                "entries": {e.name: {"controller": e.controller, "params": e.params_name,
                                     "overrides": dict(e.overrides)} for e in self.entries or ()}}  # fmt: skip


def plan(spec: LeaderboardSpec) -> tuple[list[Run], list[dict[str, Any]], dict[str, list[float]]]:
    """The distinct runs and, for every (task, entry, criterion, level, seed), which run it reads.

    Every (task, entry) has one nominal point (criterion :data:`NOMINAL`), then each
    criterion's levels off nominal (and seeds, where random).

    Returns:
        ``(runs, points, levels)``: equal runs (same content key) appear once;
        ``points[i]["run"]`` indexes ``runs``; ``levels`` per criterion.
    """
    spec = spec.validated()
    runs: list[Run] = []
    by_key: dict[str, int] = {}
    points: list[dict[str, Any]] = []
    levels = {c: list(BY_NAME[c].levels(spec.levels)) for c in spec.criteria or ()}

    def add(point: dict[str, Any], run: Run) -> None:
        if run.key not in by_key:
            by_key[run.key] = len(runs)
            runs.append(run)
        points.append({**point, "run": by_key[run.key]})

    for task in spec.tasks or ():
        for entry in spec.entries or ():
            params = entry.params()
            base = {"task": task.name, "arm": task.arm, "entry": entry.name}
            add({**base, "criterion": NOMINAL, "level": None, "seed": None},
                make_run(entry.controller, params, task, Setup()))  # fmt: skip
            for c in spec.criteria or ():
                random = BY_NAME[c].random
                for level in levels[c]:
                    for seed in range(spec.seeds) if random else (0,):
                        add({**base, "criterion": c, "level": level, "seed": seed if random else None},
                            make_run(entry.controller, params, task, setup_for(c, level, seed)))  # fmt: skip
    return runs, points, levels


def prune(runs: list[Run], points: list[dict[str, Any]],
          failed: set[tuple[str, str]]) -> tuple[list[Run], list[dict[str, Any]]]:  # fmt: skip
    """The plan without the perturbed points of the (task, entry) pairs in ``failed`` (those
    that fail the task at nominal: they are not ranked there, so their runs are not needed);
    the runs re-indexed, the unused ones left out."""
    kept_runs: list[Run] = []
    index: dict[int, int] = {}
    kept = []
    for p in points:
        if p["criterion"] != NOMINAL and (p["task"], p["entry"]) in failed:
            continue
        if p["run"] not in index:
            index[p["run"]] = len(kept_runs)
            kept_runs.append(runs[p["run"]])
        kept.append({**p, "run": index[p["run"]]})
    return kept_runs, kept


def extend(spec: LeaderboardSpec, runs: list[Run], points: list[dict[str, Any]],
           success: dict[str, bool]) -> tuple[list[Run], list[dict[str, Any]]]:  # fmt: skip
    """The plan with seeds ``spec.seeds`` .. ``spec.seeds_mixed - 1`` added at every level of a
    random criterion whose runs disagree (``success``: run key -> the rule's verdict)."""
    spec = spec.validated()
    groups: dict[tuple[str, str, str, float], list[bool]] = {}
    for p in points:
        if p["seed"] is not None:
            groups.setdefault((p["task"], p["entry"], p["criterion"], p["level"]), []).append(
                success[runs[p["run"]].key]
            )
    tasks = {t.name: t for t in spec.tasks or ()}
    entries = {e.name: e for e in spec.entries or ()}
    runs, points = list(runs), list(points)
    by_key = {r.key: i for i, r in enumerate(runs)}
    for (task, entry, c, level), flags in groups.items():
        if all(flags) or not any(flags):
            continue
        e = entries[entry]
        for seed in range(spec.seeds, spec.seeds_mixed):
            run = make_run(e.controller, e.params(), tasks[task], setup_for(c, level, seed))
            if run.key not in by_key:
                by_key[run.key] = len(runs)
                runs.append(run)
            points.append({"task": task, "arm": tasks[task].arm, "entry": entry, "criterion": c, "level": level,
                           "seed": seed, "run": by_key[run.key]})  # fmt: skip
    return runs, points


def run_leaderboard(
    spec: LeaderboardSpec,
    out: str | Path,
    *,
    backend: str = "local",
    workers: int | None = None,
    address: str | None = None,
    progress: bool | None = None,
) -> tuple[dict[str, Any], list[dict[str, Any]], dict[str, Any]]:
    """Run (or resume) the leaderboard into ``out``.

    First every (task, entry)'s nominal run; then the perturbed runs of the pairs that
    pass it (a pair that fails is listed with its clauses, not ranked, so its perturbed
    runs would be wasted); then the extra seeds of the levels whose runs disagree
    (:func:`extend`). Every finished run is saved at once, atomically, as
    ``out/runs/<key>.json``; good records already there are not run again (bad ones are
    named on stderr and run again), so an interrupted leaderboard resumes where it
    stopped and ends with the same document as an uninterrupted one.

    Returns:
        ``(document, rows, execution)``: the JSON document (no wall times in it), one row
        per point (:func:`~irp6_mj.studies.leaderboard.scoring.run_rows`), and how it ran
        (backend, workers, runs needed and run now, wall time [s]).
    """
    from irp6_mj.studies.leaderboard.pool import check_workers, run_all
    from irp6_mj.studies.leaderboard.records import load_records, save_record
    from irp6_mj.studies.leaderboard.scoring import document, run_rows
    from irp6_mj.studies.leaderboard.success import judge
    from irp6_mj.studies.robustness.backends import check_backend

    spec = spec.validated()
    backend, _, address = check_backend(backend, None, address)
    workers = check_workers(workers, backend, address)
    runs, points, levels = plan(spec)
    runs_dir = Path(out) / RUNS_DIR
    saved = load_records(runs_dir, {r.key: r.spec for r in runs})
    t0 = time.perf_counter()
    ran: list[Run] = []

    def keep(record: dict[str, Any]) -> None:
        save_record(runs_dir, record)
        saved[record["key"]] = record

    def run_missing(wanted: list[Run]) -> None:
        todo = list({r.key: r for r in wanted if r.key not in saved}.values())
        run_all(todo, keep, backend=backend, workers=workers, address=address, progress=progress)
        ran.extend(todo)

    nominal = [p for p in points if p["criterion"] == NOMINAL]
    run_missing([runs[p["run"]] for p in nominal])
    failed = {(p["task"], p["entry"]) for p in nominal if not judge(saved[runs[p["run"]].key]["summary"])["success"]}
    runs, points = prune(runs, points, failed)
    run_missing(runs)
    runs, points = extend(spec, runs, points, {r.key: judge(saved[r.key]["summary"])["success"] for r in runs})
    run_missing(runs)
    wall = time.perf_counter() - t0
    execution = {"backend": backend, "workers": workers, "runs": len(runs), "ran": len(ran), "wall_time_s": wall,
                 "run_time_s": sum(saved[r.key]["wall_time_s"] for r in ran)}  # fmt: skip
    summaries = [saved[r.key]["summary"] for r in runs]
    doc = document(spec, runs, points, levels, summaries)
    doc["not_applicable"] = not_applicable(arm_robot(spec.arm)) if spec.arm is not None else {}
    doc["arm_identity"] = spec.arm.identity() if spec.arm is not None else "irp6"  # what each run's key holds of it
    return doc, run_rows(doc, runs, points, summaries), execution
