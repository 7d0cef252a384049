"""Input validation shared by every layer: one function per kind of input, one error type
per kind (:class:`~irp6_mj.errors.StateError` for joint states,
:class:`~irp6_mj.errors.ParameterError` for parameters). Each message names the key,
the value and what is allowed. Nothing here needs MuJoCo."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from irp6_mj.errors import ParameterError, StateError

WEIGHT_MAX = 1e12
"""Largest MPC weight (``psi``, ``lam``) [1/rad^2, 1/(N m)^2]. The condensed QP's Hessian
adds lam to psi times the squared input gain; once psi / lam passes 1/eps (about 4.5e15
in double precision) lam is lost in round-off, the Hessian is singular to the solver, and
further on DAQP's setup fails (exit flag -5 at psi = 1e50). With the paper's lam >= 1e-6,
1e12 keeps psi / lam below 1e18, within a factor of the limit, and far above any tuning."""
WEIGHT_WHY = " (larger weights exceed what the QP solver's double-precision arithmetic resolves)"

__all__ = [
    "WEIGHT_MAX",
    "WEIGHT_WHY",
    "check_count",
    "check_int",
    "check_real",
    "check_vector",
    "parameter_vector",
    "show",
]


def show(value: Any) -> str:
    """A value as the user would write it (arrays and tuples as lists)."""
    return repr(value.tolist() if isinstance(value, np.ndarray) else list(value) if isinstance(value, tuple) else value)


def check_vector(x: object, name: str, n: int) -> np.ndarray:
    """A joint state ``x`` as a finite float vector of length ``n``.

    Raises:
        StateError: if ``x`` has the wrong shape or holds NaN or inf.
    """
    try:
        arr = np.asarray(x, dtype=float)
    except (TypeError, ValueError):
        raise StateError(f"{name} must be a sequence of {n} numbers, got {x!r}") from None
    if arr.shape != (n,):
        raise StateError(f"{name} must have shape ({n},), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise StateError(f"{name} must be finite, got {np.array2string(arr, precision=4)}")
    return arr


def _is_number(x: Any) -> bool:
    """A real number as a user types it: an int or a float (numpy's too), never a bool or a string."""
    return isinstance(x, (int, float, np.integer, np.floating)) and not isinstance(x, (bool, np.bool_))


def parameter_vector(
    name: str,
    value: Any,
    n: int,
    *,
    positive: bool = False,
    nonneg: bool = False,
    hi: float | None = None,
    why_hi: str = "",
) -> np.ndarray:
    """A parameter of ``n`` entries (a scalar is repeated), finite, read-only.

    Entries must be numbers: a string (``"1300"``) or a boolean is refused, not converted.

    Raises:
        ParameterError: on a wrong length, a non-number, NaN or inf, a sign outside
            ``positive`` (> 0) / ``nonneg`` (>= 0), or an entry above ``hi`` (``why_hi``
            says why the bound is there).
    """
    entries = list(np.asarray(value, dtype=object).reshape(-1)) if np.ndim(value) else [value]
    if not entries or not all(_is_number(x) for x in entries):
        raise ParameterError(f"{name} must be a number or a list of {n} numbers, got {show(value)}")
    try:
        arr = np.array(value, dtype=float).reshape(-1) if np.ndim(value) else np.full(n, float(value))
    except (TypeError, ValueError, OverflowError):
        raise ParameterError(f"{name} must be a number or a list of {n} numbers, got {show(value)}") from None
    if arr.shape != (n,):
        raise ParameterError(f"{name} must have {n} entries, got {arr.size}: {show(value)}")
    if not np.all(np.isfinite(arr)):
        raise ParameterError(f"{name} must be finite, got {show(value)}")
    if positive and np.any(arr <= 0):
        raise ParameterError(f"{name} must be > 0 in every entry, got {show(value)}")
    if nonneg and np.any(arr < 0):
        raise ParameterError(f"{name} must be >= 0 in every entry, got {show(value)}")
    if hi is not None and np.any(arr > hi):
        raise ParameterError(f"{name} must be <= {hi:g} in every entry{why_hi}, got {show(value)}")
    arr.setflags(write=False)
    return arr


def check_real(key: str, value: Any, lo: float, hi: float, allowed: str, *, open_lo: bool = False) -> float:
    """A finite number in [lo, hi] ((lo, hi] with ``open_lo``); ``allowed`` describes the
    range to the user (units included).

    Raises:
        ParameterError: naming ``key``, the value and ``allowed``.
    """
    if not _is_number(value):  # "0.01" and true are not numbers
        raise ParameterError(f"{key} must be a number in {allowed}, got {value!r}")
    try:
        x = float(value)
    except OverflowError:  # an integer too large for a float
        x = math.inf
    if not math.isfinite(x) or x > hi or x < lo or (open_lo and x == lo):
        raise ParameterError(f"{key} = {value!r} is outside the allowed range {allowed}")
    return x


def check_int(key: str, value: Any, lo: int, hi: int | None = None) -> int:
    """An integer (not a bool, not a float) in [lo, hi] (no upper end if ``hi`` is None).

    Raises:
        ParameterError: naming ``key``, the value and the range.
    """
    allowed = f"an integer in [{lo}, {hi}]" if hi is not None else f"an integer >= {lo}"
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise ParameterError(f"{key} must be {allowed}, got {value!r}")
    if value < lo or (hi is not None and value > hi):
        raise ParameterError(f"{key} = {value!r} is outside the allowed range: {allowed}")
    return int(value)


def check_count(value: Any, key: str, minimum: int = 0) -> int:
    """An integer >= ``minimum`` (seed counts, seeds, workers); a float with an integral
    value (``4.0``, from a command line or a TOML file) is accepted.

    Raises:
        ParameterError: naming ``key``, the value and the minimum.
    """
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        try:
            as_float = float(value) if _is_number(value) else math.nan
        except OverflowError:
            as_float = math.nan
        if not (math.isfinite(as_float) and as_float == int(as_float)):
            raise ParameterError(f"{key} must be an integer >= {minimum}, got {value!r}")
        value = int(as_float)
    if value < minimum:
        raise ParameterError(f"{key} = {value!r} is outside the allowed range: an integer >= {minimum}")
    return int(value)
