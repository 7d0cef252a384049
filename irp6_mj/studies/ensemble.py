"""Ensembles of runs whose metrics move under a round-off-level perturbation.

A closed loop that amplifies round-off (the hybrid with the paper's kp3 = 20000 is
linearly unstable between its torque limits, Reading 19) gives numbers that change with
the BLAS kernel, the compiler or the CPU: one run of it is one sample. :func:`ensemble`
runs a study (any function that builds its runs with
:func:`~irp6_mj.simulation.runner.run`) once as it is and once with every run's initial
state moved by :func:`perturbation` (:data:`PERTURBATION_RAD` per joint); if any run
record moves by more than the tolerance (:func:`largest_move`), the study runs again
for each of :data:`ENSEMBLE_SEEDS` seeds. A run record that does not move keeps its
unperturbed values in every member, so it prints as one number; the timings always come
from the unperturbed run. :func:`merge_texts` renders the members' reports into one:
each number that differs between members becomes the ensemble's median and range
(:func:`spread_text`, the one rounding rule), each word that differs (a verdict) lists
what the members read.
"""

from __future__ import annotations

import math
import re
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Generic, TypeVar

import numpy as np

from irp6_mj.errors import ParameterError

T = TypeVar("T")

PERTURBATION_RAD = 1e-9
"""Size of the initial-state perturbation of each joint [rad] (round-off of a pose of ~1 rad
is 1e-16; 1e-9 stays far below anything a sensor resolves)."""
ENSEMBLE_SEEDS = 16
"""Members of an ensemble: one perturbed run of the study per seed 0 .. 15."""
MOVE_RTOL = 1e-3
"""Relative change of a metric counted as a move [-]."""
MOVE_ATOL = 1e-6
"""Absolute change below which a metric has not moved (rad, N m, s, counts alike): final
errors of 1e-16 rad that become 1e-10 rad are round-off, not a different run."""
ROUND_OFF_FLOOR = 1e-12
"""Magnitude below which a printed metric is round-off [rad, N m]: shown as ``< 1e-12``
(:func:`below_floor_text`); such digits differ between BLAS kernels even in stable runs."""
TIMING_KEYS = frozenset({"controller_time_us", "controller_time_total_s", "wall_time_s", "versions",
                         "initial_state_offset_rad", "step_us_median"})  # fmt: skip
"""Keys of a run record never compared between members, and always taken from the
unperturbed run (timings vary with the machine, not with the perturbation)."""


def perturbation(seed: int) -> np.ndarray:
    """The initial-state offset [rad], (6,), of ensemble member ``seed``: each joint moved
    by +- :data:`PERTURBATION_RAD`, the signs drawn from ``numpy.random.default_rng(seed)``
    (deterministic)."""
    if not isinstance(seed, int | np.integer) or seed < 0:
        raise ParameterError(f"ensemble seed must be an integer >= 0, got {seed!r}")
    return PERTURBATION_RAD * np.random.default_rng(int(seed)).choice([-1.0, 1.0], size=6)


def _is_number(x: Any) -> bool:
    return isinstance(x, int | float | np.integer | np.floating) and not isinstance(x, bool)


def largest_move(a: Any, b: Any) -> float:
    """The largest change between two JSON-like records (nested dicts / lists / numbers /
    strings), each number's change in units of its tolerance
    ``MOVE_ATOL + MOVE_RTOL * max(|x_a|, |x_b|)``: above 1 the records differ. Keys in
    :data:`TIMING_KEYS` are skipped; a difference of structure, string or non-finite value
    is ``inf``."""
    if isinstance(a, dict) and isinstance(b, dict):
        if set(a) - TIMING_KEYS != set(b) - TIMING_KEYS:
            return math.inf
        return max((largest_move(a[k], b[k]) for k in a if k not in TIMING_KEYS), default=0.0)
    if isinstance(a, list | tuple) and isinstance(b, list | tuple):
        if len(a) != len(b):
            return math.inf
        return max((largest_move(x, y) for x, y in zip(a, b, strict=True)), default=0.0)
    if _is_number(a) and _is_number(b):
        x, y = float(a), float(b)
        if x == y:
            return 0.0
        if not (math.isfinite(x) and math.isfinite(y)):
            return math.inf
        return abs(x - y) / (MOVE_ATOL + MOVE_RTOL * max(abs(x), abs(y)))
    return 0.0 if a == b else math.inf


def _is_run_record(x: Any) -> bool:
    return isinstance(x, dict) and "controller" in x


def settled(nominal: Any, member: Any) -> Any:
    """``member`` with every run record (a dict with a ``controller`` key) that did not move
    from ``nominal`` (:func:`largest_move` <= 1) replaced by the nominal one, and the
    :data:`TIMING_KEYS` of every moved record taken from the nominal one."""
    if _is_run_record(nominal) and _is_run_record(member):
        if largest_move(nominal, member) <= 1.0:
            return nominal
        return {k: (nominal[k] if k in TIMING_KEYS and k in nominal else v) for k, v in member.items()}
    if isinstance(nominal, dict) and isinstance(member, dict) and set(nominal) == set(member):
        return {k: settled(nominal[k], member[k]) for k in nominal}
    if isinstance(nominal, list) and isinstance(member, list) and len(nominal) == len(member):
        return [settled(x, y) for x, y in zip(nominal, member, strict=True)]
    return member


@dataclass(frozen=True)
class Ensemble(Generic[T]):
    """A study run unperturbed (``nominal``) and, if it moved, once per seed (``members``,
    each :func:`settled` against the nominal; empty when nothing moved).

    Attributes:
        nominal: the study's record without perturbation.
        members: the perturbed records, seeds 0 .. n-1 (empty: the study does not move).
        moved_by: :func:`largest_move` between the nominal and seed 0 [tolerances].
    """

    nominal: T
    members: tuple[T, ...]
    moved_by: float

    def validated(self) -> Ensemble[T]:
        """This ensemble, checked: ``moved_by`` >= 0, and members exactly when it moved."""
        if not self.moved_by >= 0:
            raise ParameterError(f"Ensemble.moved_by must be >= 0, got {self.moved_by!r}")
        if bool(self.members) != (self.moved_by > 1.0):
            raise ParameterError(f"Ensemble.members: {len(self.members)} members with moved_by = "
                                 f"{self.moved_by:.3g}; expected members exactly when moved_by > 1")  # fmt: skip
        return self

    @property
    def moves(self) -> bool:
        """Whether any run of the study moved under the perturbation."""
        return bool(self.members)

    @property
    def samples(self) -> tuple[T, ...]:
        """The records to render: the members, or the nominal alone."""
        return self.members or (self.nominal,)


def _member(task: tuple[Callable[[], Any], int]) -> dict[str, Any]:
    """One member of :func:`ensemble` in a worker process: (produce, seed) -> its record."""
    from irp6_mj.simulation.runner import initial_state_offset

    produce, seed = task
    with initial_state_offset(perturbation(seed)):
        return {"record": produce()}


def ensemble(produce: Callable[[], T], seeds: int = ENSEMBLE_SEEDS, nominal: T | None = None,
             workers: int | None = 1) -> Ensemble[T]:  # fmt: skip
    """``produce()`` (a study built from :func:`~irp6_mj.simulation.runner.run`, returning a
    JSON-like record) unperturbed (or ``nominal``, if already run), then with seed 0's
    :func:`perturbation`; if the two differ (:func:`largest_move` > 1), once more for each
    seed up to ``seeds``: in this process (``workers=1``, the default) or on a process pool
    of ``workers`` (None: all CPUs; ``produce`` must then pickle, e.g. a module-level
    function or a :func:`functools.partial` of one), the members the same either way."""
    from irp6_mj.studies.robustness.backends import execute

    if not isinstance(seeds, int) or seeds < 2:
        raise ParameterError(f"ensemble seeds must be an integer >= 2, got {seeds!r}")
    base = produce() if nominal is None else nominal
    first = _member((produce, 0))["record"]
    moved = largest_move(base, first)
    if moved <= 1.0:
        return Ensemble(base, (), moved).validated()
    tasks = [(produce, s) for s in range(1, seeds)]
    if workers == 1:
        rest = [_member(t)["record"] for t in tasks]
    else:
        rest = [d["record"] for d in execute(tasks, workers=workers, worker=_member, desc="ensemble")]  # type: ignore[arg-type]
    return Ensemble(base, tuple(settled(base, m) for m in (first, *rest)), moved).validated()


# ----------------------------------------------------------------------------- rendering
def spread_text(values: Sequence[float]) -> str:
    r"""An ensemble's numbers as ``median (low to high)``, printed to the digits the range
    allows: the resolution ``r`` is the place of the first digit in which the range's
    width ``hi - lo`` is nonzero, never finer than 4 significant digits of the median;
    the median is rounded to ``r`` and the range outwards to ``r`` (so it holds every
    member). All equal: that value, 4 significant digits.

    .. math:: r = \max\left(10^{\lfloor \log_{10}(x_{max} - x_{min}) \rfloor},
              10^{\lfloor \log_{10} |\tilde x| \rfloor - 3}\right)
    """
    v = np.asarray(values, dtype=float)
    if v.size == 0 or not np.all(np.isfinite(v)):
        raise ParameterError(f"spread_text needs finite values, got {list(values)!r}")
    lo, hi, med = float(v.min()), float(v.max()), float(np.median(v))
    if hi == lo:
        return f"{lo:.4g}"
    e = math.floor(math.log10(hi - lo))
    if med != 0:
        e = max(e, math.floor(math.log10(abs(med))) - 3)
    r = 10.0**e
    dec = max(0, -e)

    def f(x: float) -> str:
        s = f"{x:.{dec}f}"
        return "0" if float(s) == 0 else s

    return f"{f(round(med / r) * r)} ({f(math.floor(lo / r) * r)} to {f(math.ceil(hi / r) * r)})"


def below_floor_text(x: float, digits: int = 4) -> str:
    """``x`` to ``digits`` significant digits, or ``< 1e-12`` for a nonzero magnitude below
    :data:`ROUND_OFF_FLOOR` (round-off, which differs between BLAS kernels)."""
    return f"< {ROUND_OFF_FLOOR:g}" if 0 < abs(x) < ROUND_OFF_FLOOR else f"{x:.{digits}g}"


_NUMBER = re.compile(r"(?<![\w.])[-+]?(?:\d+(?:\.\d+)?|\.\d+)(?:[eE][-+]?\d+)?(?![\w]|\.\w)")
"""A number in a report's text: not part of a word or a dotted name (``4.2.0``), and one that
ends a sentence (``max 1.252e+03.``) is a number, its full stop kept as text."""


def _split(text: str) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """(text pieces between numbers, numbers) of ``text``."""
    nums = tuple(m.group(0) for m in _NUMBER.finditer(text))
    return tuple(_NUMBER.split(text)), nums


def merge_piece(texts: list[str]) -> str:
    """One piece of text (a line or a table cell) as the members printed it: unchanged if
    all agree; else each number that differs as :func:`spread_text` and, where the words
    between the numbers differ (a verdict), each wording in sorted order joined by
    ``" or "`` and marked ``(varies with round-off)``; where even the count of numbers
    differs, each distinct wording merged on its own and joined the same way."""
    if len(set(texts)) == 1:
        return texts[0]
    split = [_split(t) for t in texts]
    if len({len(nums) for _, nums in split}) == 1:
        out = []
        for i, pieces in enumerate(zip(*(p for p, _ in split), strict=True)):
            if i:
                col = [nums[i - 1] for _, nums in split]
                out.append(col[0] if len(set(col)) == 1 else spread_text([float(x) for x in col]))
            out.append(pieces[0] if len(set(pieces)) == 1 else _words_or(sorted(set(pieces))))
        return "".join(out)
    groups: dict[tuple[str, ...], list[str]] = {}
    for t, (pieces, _) in zip(texts, split, strict=True):
        groups.setdefault(pieces, []).append(t)
    return " or ".join(sorted(merge_piece(g) for g in groups.values())) + _VARIES


_VARIES = " (varies with round-off)"


def _words_or(pieces: list[str]) -> str:
    """Distinct wordings as ``common start + "a or b" + marker + common end``, the common
    parts cut at a space."""
    import os

    head = os.path.commonprefix(pieces)
    head = head[: head.rfind(" ") + 1] if not all(p.startswith(head + " ") or p == head for p in pieces) else head
    tail = os.path.commonprefix([p[len(head) :][::-1] for p in pieces])[::-1]
    tail = tail[tail.find(" ") :] if " " in tail else ""
    mids = [p[len(head) : len(p) - len(tail)] for p in pieces]
    return head + " or ".join(mids) + _VARIES + tail


def merge_texts(texts: Sequence[str]) -> str:
    """The members' reports (same lines, same order) as one: each line, or each cell of a
    markdown table row, merged by :func:`merge_piece`.

    Raises:
        ParameterError: if the texts have different numbers of lines.
    """
    if not texts:
        raise ParameterError("merge_texts needs at least one text, got none")
    split = [t.split("\n") for t in texts]
    if len({len(s) for s in split}) != 1:
        raise ParameterError(f"merge_texts needs texts of equal line counts, got {sorted({len(s) for s in split})}")
    out = []
    for lines in zip(*split, strict=True):
        cells = [ln.split(" | ") for ln in lines]
        if lines[0].startswith("|") and len({len(c) for c in cells}) == 1:
            out.append(" | ".join(merge_piece(list(col)) for col in zip(*cells, strict=True)))
        else:
            out.append(merge_piece(list(lines)))
    return "\n".join(out)


def ensemble_note(counts: Counter[str] | dict[str, int]) -> str:
    """A sentence naming the studies that moved (``{study: members}``, 0 for those that did not)."""
    moved = [k for k, n in counts.items() if n]
    still = [k for k, n in counts.items() if not n]
    members = max(counts.values(), default=0) or ENSEMBLE_SEEDS
    return (f"Ensembles: every run started once as the scenario says and once {PERTURBATION_RAD:g} rad off per "
            "joint; " + (f"{', '.join(moved)} moved (by more than {MOVE_RTOL:g} relative plus {MOVE_ATOL:g} "
            f"absolute) and are shown as the median (range) of {members} perturbed runs, to the digits the "
            "range allows. " if moved else "") + (f"{', '.join(still)} did not move: single runs. " if still else "")
            + f"Values below {ROUND_OFF_FLOOR:g} print as round-off.")  # fmt: skip
