"""A whole leaderboard: :class:`LeaderboardSpec`, :func:`plan`, and :func:`run_leaderboard`
(plan, skip the runs already saved in ``DIR/runs/``, execute the rest, score)."""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from irp6_mj.errors import ParameterError
from irp6_mj.model.plant import check_count
from irp6_mj.studies.leaderboard.criteria import BY_NAME, CRITERIA, setup_for
from irp6_mj.studies.leaderboard.success import SUCCESS_RULE, TRACKING_RULE, judge, level_shares, scores
from irp6_mj.studies.leaderboard.tasks import Entry, Task, default_entries, make_task

FULL_LEVELS, FULL_SEEDS = 11, 5
QUICK_LEVELS, QUICK_SEEDS = 3, 2
RUNS_DIR = "runs"
"""Sub-folder of the output folder holding one JSON record per finished run."""


@dataclass(frozen=True)
class LeaderboardSpec:
    """What a leaderboard runs.

    Attributes:
        scenario: scenario name.
        levels: levels per criterion, integer >= 2 (nominal to max, evenly spaced).
        seeds: seeds per level of a random criterion, integer >= 1 (seeds 0 .. seeds - 1).
        entries: the rows (default :func:`~irp6_mj.studies.leaderboard.tasks.default_entries`).
        criteria: criterion names (default all, in :data:`~irp6_mj.studies.leaderboard.criteria.CRITERIA` order).
    """

    scenario: str = "paper"
    levels: int = FULL_LEVELS
    seeds: int = FULL_SEEDS
    entries: tuple[Entry, ...] | None = None
    criteria: tuple[str, ...] | None = None

    @classmethod
    def quick(cls, scenario: str = "paper") -> LeaderboardSpec:
        return cls(scenario=scenario, levels=QUICK_LEVELS, seeds=QUICK_SEEDS)

    def validated(self) -> LeaderboardSpec:
        from irp6_mj.simulation.scenarios import get_scenario

        if not isinstance(self.scenario, str):
            raise ParameterError(f"scenario must be a scenario name, got {self.scenario!r}")
        get_scenario(self.scenario)
        levels = check_count(self.levels, "levels", 2)
        seeds = check_count(self.seeds, "seeds", 1)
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
        return replace(self, levels=levels, seeds=seeds, criteria=criteria, entries=entries)

    def describe(self) -> dict[str, Any]:
        from irp6_mj.simulation.scenarios import get_scenario

        return {"scenario": self.scenario, "duration_s": get_scenario(self.scenario).duration,
                "levels_per_criterion": self.levels, "seeds_per_random_level": self.seeds,
                "entries": {e.name: {"controller": e.controller, "params": e.params_name,
                                     "overrides": dict(e.overrides)} for e in self.entries or ()}}  # fmt: skip


def plan(spec: LeaderboardSpec) -> tuple[list[Task], list[dict[str, Any]], dict[str, list[float]]]:
    """The unique runs and, for every (entry, criterion, level, seed), which run it reads.

    Returns:
        ``(tasks, points, levels)``: equal runs (same controller, parameters and setup)
        appear once; ``points[i]["task"]`` indexes ``tasks``; ``levels`` per criterion.
    """
    from irp6_mj.simulation.scenarios import get_scenario

    spec = spec.validated()
    duration = get_scenario(spec.scenario).duration
    tasks: list[Task] = []
    by_key: dict[str, int] = {}
    points: list[dict[str, Any]] = []
    levels = {c: list(BY_NAME[c].levels(spec.levels)) for c in spec.criteria}
    for entry in spec.entries:
        params = entry.params()
        for c in spec.criteria:
            seeds = range(spec.seeds) if BY_NAME[c].random else (0,)
            for level in levels[c]:
                for seed in seeds:
                    task = make_task(len(tasks), entry.controller, params, spec.scenario, duration,
                                     setup_for(c, level, seed))  # fmt: skip
                    if task.key not in by_key:
                        by_key[task.key] = len(tasks)
                        tasks.append(task)
                    points.append({"entry": entry.name, "criterion": c, "level": level,
                                   "seed": seed if BY_NAME[c].random else None, "task": by_key[task.key]})  # fmt: skip
    return tasks, points, levels


def load_saved(runs_dir: Path, tasks: list[Task]) -> dict[str, dict[str, Any]]:
    """Records in ``runs_dir`` of planned runs whose identity matches (others are ignored)."""
    out = {}
    for t in tasks:
        path = runs_dir / f"{t.key}.json"
        if not path.is_file():
            continue
        try:
            record = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError):
            continue  # unreadable: run again
        if isinstance(record, dict) and record.get("identity") == json.loads(json.dumps(t.identity)):
            out[t.key] = record
    return out


def _save(runs_dir: Path):
    from irp6_mj.io import write_json

    def on_result(task: Task, record: dict[str, Any]) -> None:
        write_json(runs_dir / f"{task.key}.json", record)

    return on_result


def run_leaderboard(
    spec: LeaderboardSpec,
    out: str | Path,
    *,
    backend: str = "local",
    workers: int | None = None,
    address: str | None = None,
    progress: bool | None = None,
) -> tuple[dict[str, Any], dict[str, Any]]:
    """Run (or resume) the leaderboard into ``out``.

    Every finished run is saved at once as ``out/runs/<key>.json``; runs already saved
    there are not run again, so an interrupted leaderboard resumes where it stopped and
    ends with the same document as an uninterrupted one.

    Returns:
        ``(document, execution)``: the JSON document (no wall times in it) and how it
        ran (backend, workers, runs planned and run now, wall time [s]).
    """
    import irp6_mj.studies.leaderboard.tasks as task_module
    from irp6_mj.studies.robustness.backends import check_backend, execute

    spec = spec.validated()
    backend, workers, address = check_backend(backend, workers, address)
    tasks, points, levels = plan(spec)
    runs_dir = Path(out) / RUNS_DIR
    saved = load_saved(runs_dir, tasks)
    todo = [t for t in tasks if t.key not in saved]
    t0 = time.perf_counter()
    if todo:
        records = execute(todo, backend=backend, workers=workers, address=address, progress=progress,
                          worker=task_module.execute_task, on_result=_save(runs_dir), desc="leaderboard")  # fmt: skip
        saved.update({t.key: r for t, r in zip(todo, records, strict=True)})
    wall = time.perf_counter() - t0
    execution = {"backend": backend, "workers": workers, "runs": len(tasks), "ran": len(todo), "wall_time_s": wall}
    return document(spec, tasks, points, levels, saved), execution


def document(spec: LeaderboardSpec, tasks: list[Task], points: list[dict[str, Any]],
             levels: dict[str, list[float]], records: dict[str, dict[str, Any]]) -> dict[str, Any]:  # fmt: skip
    """The leaderboard's JSON document from the runs' records (deterministic: no timings)."""
    runs = []
    for p in points:
        task = tasks[p["task"]]
        summary = records[task.key]["summary"]
        runs.append({**{k: v for k, v in p.items() if k != "task"}, "run": task.key, "setup": task.setup.label(),
                     **judge(summary), "summary": summary})  # fmt: skip
    crits = tuple(spec.criteria or ())
    main = scores(runs, crits)
    ranked = sorted(main, key=lambda e: (-main[e]["overall"], list(main).index(e)))
    return {
        "leaderboard": spec.describe(),
        "criteria": {c: BY_NAME[c].describe() for c in crits},
        "levels": levels,
        "success_rule": SUCCESS_RULE,
        "tracking_rule": TRACKING_RULE,
        "ranking": ranked,
        "scores": main,
        "tracking_scores": scores(runs, crits, "tracking_success"),
        "level_scores": level_shares(runs),
        "unique_runs": len(tasks),
        "runs": runs,
    }
