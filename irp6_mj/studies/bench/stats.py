"""Summaries of timing samples (medians, p99, spreads over repeats) and JSON-safe values."""

from __future__ import annotations

import math
from typing import Any

import numpy as np


def json_number(x: Any) -> float | None:
    """A JSON-safe float (None for NaN / inf / missing)."""
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


def finite_range(values: list[float]) -> list[float | None]:
    """[min, max] of the finite values ([None, None] if there are none)."""
    v = [float(x) for x in values if x is not None and math.isfinite(x)]
    return [min(v), max(v)] if v else [None, None]


def finite_median(values: list[float]) -> float | None:
    """Median of the finite values (None if there are none)."""
    v = [float(x) for x in values if x is not None and math.isfinite(x)]
    return float(np.median(v)) if v else None


DEADLINE_S = 1e-3
"""The control deadline a step is counted against [s] (a 1 kHz loop; Franka's interface
aborts after 20 missed cycles in a row)."""


def longest_run(flags: np.ndarray) -> int:
    """The longest run of consecutive True entries of ``flags``."""
    best = cur = 0
    for f in np.asarray(flags, bool):
        cur = cur + 1 if f else 0
        best = max(best, cur)
    return best


def step_summary(per_repeat: list[np.ndarray]) -> dict[str, Any]:
    """Median (= p50), p99 and p99.9 [us] of each repeat's samples [s], the medians over
    repeats with spreads; the largest sample, and the samples over :data:`DEADLINE_S`
    (``deadline_misses``, all repeats) with the longest run of them in a row within a repeat."""
    xs = [np.asarray(x, float) for x in per_repeat if np.size(x)]
    med = [float(np.median(x)) * 1e6 for x in xs]
    p99 = [float(np.percentile(x, 99)) * 1e6 for x in xs]
    p999 = [float(np.percentile(x, 99.9)) * 1e6 for x in xs]
    mx = [float(np.max(x)) * 1e6 for x in xs]
    return {
        "median": finite_median(med),
        "p50": finite_median(med),
        "p99": finite_median(p99),
        "p99.9": finite_median(p999),
        "max": max(mx) if mx else None,
        "samples": int(sum(x.size for x in xs)),
        "deadline_misses": int(sum(int(np.sum(x > DEADLINE_S)) for x in xs)),
        "longest_miss_run": max((longest_run(x > DEADLINE_S) for x in xs), default=0),
        "spread": {"median": finite_range(med), "p99": finite_range(p99), "p99.9": finite_range(p999)},
    }


def json_safe(x: Any) -> Any:
    """``x`` with NaN and inf as None, keys as strings, tuples as lists, numpy scalars as numbers."""
    if isinstance(x, dict):
        return {str(k): json_safe(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [json_safe(v) for v in x]
    if isinstance(x, bool | int | str) or x is None:
        return x
    if isinstance(x, float | np.floating):
        return json_number(x)
    if isinstance(x, np.integer):
        return int(x)
    return str(x)


def get_path(bench: dict[str, Any], path: tuple[str, ...]) -> Any:
    """The value at ``path`` of nested dicts, None where a key is missing."""
    x: Any = bench
    for key in path:
        if not isinstance(x, dict) or key not in x:
            return None
        x = x[key]
    return x
