"""A whole study: :func:`run_study` (plan, execute, summarise) and its :class:`StudyResult`."""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

from irp6_mj.studies.robustness.backends import check_backend, execute
from irp6_mj.studies.robustness.spec import StudySpec
from irp6_mj.studies.robustness.summary import summarise, tolerance
from irp6_mj.studies.robustness.tasks import plan

TIMING_KEYS = frozenset({"controller_time_us", "controller_time_total_s", "wall_time_s"})
"""Metric keys that measure wall time (excluded when runs are compared)."""


@dataclass
class StudyResult:
    """A finished study: the spec, every run's record, per-level summaries, tolerances."""

    spec: StudySpec
    points: list[dict[str, Any]]
    skipped: list[dict[str, str]]
    runs: list[dict[str, Any]]
    summary: list[dict[str, Any]]
    tolerance: dict[str, dict[str, Any]]
    backend: str
    workers: int | None
    wall_time_s: float

    def to_json(self) -> dict[str, Any]:
        return {
            "study": {**self.spec.describe(), "skipped_faults": self.skipped},
            "execution": {"backend": self.backend, "workers": self.workers, "wall_time_s": self.wall_time_s},
            "tolerance": self.tolerance,
            "summary": self.summary,
            "points": self.points,
            "runs": self.runs,
        }


def run_study(
    spec: StudySpec,
    *,
    backend: str = "local",
    workers: int | None = None,
    address: str | None = None,
    progress: bool | None = None,
) -> StudyResult:
    """Validate ``spec``, run its grid (and fault cases) and summarise it."""
    spec = spec.validated()
    backend, workers, address = check_backend(backend, workers, address)
    tasks, points, skipped = plan(spec)
    t0 = time.perf_counter()
    runs = execute(tasks, backend=backend, workers=workers, address=address, progress=progress)
    wall = time.perf_counter() - t0
    summary = summarise(points, runs)
    return StudyResult(spec, points, skipped, runs, summary, tolerance(summary), backend, workers, wall)


def strip_timing(obj: Any) -> Any:
    """``obj`` without wall-time fields (to compare two runs of a study)."""
    if isinstance(obj, dict):
        return {k: strip_timing(v) for k, v in obj.items() if k not in TIMING_KEYS and k != "execution"}
    if isinstance(obj, list):
        return [strip_timing(v) for v in obj]
    return obj
