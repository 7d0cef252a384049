"""Summaries of timing samples (medians, p99, spreads over repeats) and JSON-safe values."""

from __future__ import annotations

import math
from typing import Any

import numpy as np


def _num(x: Any) -> float | None:
    """A JSON-safe float (None for NaN / inf / missing)."""
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


def _spread(values: list[float]) -> list[float | None]:
    v = [float(x) for x in values if x is not None and math.isfinite(x)]
    return [min(v), max(v)] if v else [None, None]


def _median(values: list[float]) -> float | None:
    v = [float(x) for x in values if x is not None and math.isfinite(x)]
    return float(np.median(v)) if v else None


def _step_summary(per_repeat: list[np.ndarray]) -> dict[str, Any]:
    """Median and p99 [us] of each repeat's samples [s]; the medians over repeats, with spreads."""
    med = [float(np.median(x)) * 1e6 for x in per_repeat if x.size]
    p99 = [float(np.percentile(x, 99)) * 1e6 for x in per_repeat if x.size]
    mx = [float(np.max(x)) * 1e6 for x in per_repeat if x.size]
    return {
        "median": _median(med),
        "p99": _median(p99),
        "max": max(mx) if mx else None,
        "samples": int(sum(x.size for x in per_repeat)),
        "spread": {"median": _spread(med), "p99": _spread(p99)},
    }


def _json_safe(x: Any) -> Any:
    if isinstance(x, dict):
        return {str(k): _json_safe(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_json_safe(v) for v in x]
    if isinstance(x, bool | int | str) or x is None:
        return x
    if isinstance(x, float | np.floating):
        return _num(x)
    if isinstance(x, np.integer):
        return int(x)
    return str(x)


def _get(bench: dict[str, Any], path: tuple[str, ...]) -> Any:
    x: Any = bench
    for key in path:
        if not isinstance(x, dict) or key not in x:
            return None
        x = x[key]
    return x
