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


def step_summary(per_repeat: list[np.ndarray]) -> dict[str, Any]:
    """Median and p99 [us] of each repeat's samples [s]; the medians over repeats, with spreads."""
    med = [float(np.median(x)) * 1e6 for x in per_repeat if x.size]
    p99 = [float(np.percentile(x, 99)) * 1e6 for x in per_repeat if x.size]
    mx = [float(np.max(x)) * 1e6 for x in per_repeat if x.size]
    return {
        "median": finite_median(med),
        "p99": finite_median(p99),
        "max": max(mx) if mx else None,
        "samples": int(sum(x.size for x in per_repeat)),
        "spread": {"median": finite_range(med), "p99": finite_range(p99)},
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
