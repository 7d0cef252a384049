"""The named parameter sets: ``paper`` (the paper's values) and ``tuned`` (the paper's
with the PD gains of ``irp6 tune``).

The tuned gains are read from ``irp6_mj/control/tuned.json``, written by the systematic
search of :mod:`irp6_mj.studies.tuning`; nothing here is typed by hand.
"""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

from irp6_mj.control.params import ControllerSet, PdGains
from irp6_mj.errors import ParameterError

TUNED_JSON = Path(__file__).resolve().parent / "tuned.json"
"""The search's record of the tuned gains (package data)."""


def load_tuned(path: Path = TUNED_JSON) -> ControllerSet:
    """Build the tuned set from the search's JSON record."""
    try:
        record = json.loads(path.read_text())
        ctc = PdGains(kp=tuple(record["ctc-pd"]["kp"]), kv=tuple(record["ctc-pd"]["kv"]))
        hyb = PdGains(kp=tuple(record["hybrid"]["kp"]), kv=tuple(record["hybrid"]["kv"]))
    except (OSError, KeyError, TypeError, ValueError) as exc:
        raise ParameterError(
            f"tuned parameter file {str(path)!r} is missing or malformed ({exc}); run `irp6 tune`"
        ) from None
    base = ControllerSet()
    return replace(base, ctc_pd=ctc, hybrid=replace(base.hybrid, gains=hyb))


PARAMETER_SET_NAMES = ("paper", "tuned")
"""Named parameter sets: the paper's, and the result of the gain search (``irp6 tune``)."""


def parameter_set(name: str) -> ControllerSet:
    """Return a named parameter set (``paper`` or ``tuned``), validated."""
    if name == "paper":
        return ControllerSet().validated()
    if name == "tuned":
        return load_tuned().validated()
    raise ParameterError(f"unknown parameter set {name!r}; expected one of {list(PARAMETER_SET_NAMES)}")


def resolve_parameter_set(params: ControllerSet | str) -> ControllerSet:
    """A parameter set given by name (:data:`PARAMETER_SET_NAMES`) or as a record, validated.

    Raises:
        ParameterError: on an unknown name or a value out of range.
    """
    return parameter_set(params) if isinstance(params, str) else params.validated()
