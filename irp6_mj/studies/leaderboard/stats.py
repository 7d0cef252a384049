"""Scores with 95 % bootstrap intervals, and the ranking with its ties.

A score is the share of successful runs [%] over a criterion's levels and seeds (the
mean over levels of each level's share, every level weighing the same), or the mean of
such scores over criteria (``overall``). Its interval is a percentile bootstrap over the
seeds and levels: each of :data:`RESAMPLES` resamples draws, within every level of every
criterion, that level's seeds with replacement (the level grid is the design, so its
levels are strata, kept), and recomputes the score; the interval is the 2.5 and 97.5
percentiles of the resampled scores. The generator is seeded from the names of what is
scored, so the intervals are the same on every run and machine.

A criterion without a random draw (one run per level) has no seed-to-seed spread: its
interval is its score, resolved to one level (the tolerance beside it says where).

Ranking: entries sorted by score; an entry's rank is 1 + the number of entries whose
interval lies wholly above its own, so entries whose intervals overlap share a rank
unless a third separates them, and each entry names those it ties with (overlapping
intervals).
"""

from __future__ import annotations

import hashlib
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

RESAMPLES = 2000
"""Bootstrap resamples per score."""
CONFIDENCE = 0.95
"""Two-sided coverage of an interval."""

Outcomes = Sequence[Sequence[bool]]
"""A criterion's outcomes: per level, the success flag of each seed."""


def _rng(label: str) -> np.random.Generator:
    return np.random.default_rng(int.from_bytes(hashlib.sha256(label.encode()).digest()[:8], "little"))


def _share(levels: Outcomes) -> float:
    return float(np.mean([np.mean(np.asarray(x, float)) for x in levels]))


def _resampled(levels: Outcomes, rng: np.random.Generator, n: int) -> np.ndarray:
    """``n`` bootstrap replicates of :func:`_share` (seeds resampled within each level)."""
    total = np.zeros(n)
    for x in levels:
        x = np.asarray(x, float)
        if x.size == 1:
            total += x[0]
        else:
            total += x[rng.integers(0, x.size, (n, x.size))].mean(axis=1)
    return total / len(levels)


def interval(criteria: Mapping[str, Outcomes], label: str, resamples: int = RESAMPLES) -> dict[str, float]:
    """The score [%] of the mean over ``criteria`` of each one's share, with its 95 % interval.

    Args:
        criteria: per criterion, its outcomes (per level, per seed).
        label: names what is scored (seeds the generator: same label, same interval).
        resamples: bootstrap resamples.

    Returns:
        ``{"score", "lo", "hi"}`` [%], rounded to 0.1.
    """
    if not criteria or any(not levels or any(len(x) == 0 for x in levels) for levels in criteria.values()):
        raise ValueError(f"interval of {label!r}: every criterion needs levels with at least one outcome")
    rng = _rng(label)
    score = float(np.mean([_share(levels) for levels in criteria.values()]))
    reps = np.mean([_resampled(levels, rng, resamples) for levels in criteria.values()], axis=0)
    alpha = (1.0 - CONFIDENCE) / 2.0
    lo, hi = np.quantile(reps, [alpha, 1.0 - alpha])
    return {"score": round(100.0 * score, 1), "lo": round(100.0 * float(lo), 1), "hi": round(100.0 * float(hi), 1)}


def overlaps(a: Mapping[str, float], b: Mapping[str, float]) -> bool:
    """Whether two intervals ``{"lo", "hi"}`` share a point (a tie)."""
    return a["lo"] <= b["hi"] and b["lo"] <= a["hi"]


def rank(scored: Mapping[str, Mapping[str, float]]) -> list[dict[str, Any]]:
    """The ranking of ``scored`` (name -> ``{"score", "lo", "hi"}``), best first.

    Returns:
        One ``{"name", "rank", "ties"}`` per entry, sorted by score (then by the given
        order): ``rank`` is 1 + the number of entries whose ``lo`` exceeds this one's ``hi``;
        ``ties`` the other entries whose intervals overlap this one's, in ranking order.
    """
    names = list(scored)
    order = sorted(names, key=lambda n: (-scored[n]["score"], names.index(n)))
    out = []
    for n in order:
        better = sum(1 for m in names if scored[m]["lo"] > scored[n]["hi"])
        ties = [m for m in order if m != n and overlaps(scored[m], scored[n])]
        out.append({"name": n, "rank": 1 + better, "ties": ties})
    return out
