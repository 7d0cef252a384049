"""Overrides of a parameter set: ``--set KEY=VALUE``, TOML parameter files, and nested
keys such as ``hybrid.mpc.psi``; the result is validated as a whole."""

from __future__ import annotations

import json
import tomllib
from dataclasses import fields, is_dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from irp6_mj.control.params import CONTROLLER_SECTIONS, ControllerSet
from irp6_mj.errors import ParameterError


def _apply(obj: Any, key: str, value: Any, where: str) -> Any:
    """Return a copy of dataclass ``obj`` with dotted ``key`` set to ``value``."""
    head, _, rest = key.partition(".")
    head = CONTROLLER_SECTIONS.get(head, head)
    names = {f.name for f in fields(obj)}
    if head not in names:
        spelled = {name: user for user, name in CONTROLLER_SECTIONS.items()}
        raise ParameterError(
            f"unknown parameter {where!r}; allowed keys here: {sorted(spelled.get(n, n) for n in names)}"
        )
    current = getattr(obj, head)
    is_table = is_dataclass(current)
    if rest:
        if not is_table:
            raise ParameterError(f"unknown parameter {where!r}: {where[: len(where) - len(rest) - 1]!r} is a value, "
                                 "not a table")  # fmt: skip
        return replace(obj, **{head: _apply(current, rest, value, where)})
    if isinstance(value, dict):
        if not is_table:
            raise ParameterError(f"{where} must be a value, got a table {value!r}")
        sub = current
        for k, v in value.items():
            sub = _apply(sub, k, v, f"{where}.{k}")
        return replace(obj, **{head: sub})
    if is_table:
        keys = sorted(f.name for f in fields(current))
        raise ParameterError(f"{where} is a table of {keys}; expected a table or dotted keys, got {value!r}")
    if isinstance(value, list) and any(isinstance(v, (list, dict)) for v in value):
        raise ParameterError(f"{where} must be a number or a flat list of numbers, got {value!r}")
    return replace(obj, **{head: tuple(value) if isinstance(value, list) else value})


def with_overrides(base: ControllerSet, overrides: dict[str, Any]) -> ControllerSet:
    """Apply ``{"mpc.psi": [...], "Ts": 0.005, ...}`` (or nested tables) and validate."""
    out = base
    for key, value in overrides.items():
        out = _apply(out, key, value, key)
    return out.validated()


def load_overrides(path: str | Path) -> dict[str, Any]:
    """Read a TOML parameter file (tables ``[ctc-pd]``, ``[mpc]``, ``[hybrid]``, keys ``Ts``
    and ``joints``; a ``[robot]`` table is the robot's, read by
    :func:`irp6_mj.model.arm_options.load_robot_options`)."""
    from irp6_mj.io import read_toml

    return read_toml(path, "parameter file")


def parse_assignment(text: str) -> tuple[str, Any]:
    """Parse a ``--set key=value`` option; the value is read as TOML (``[1, 2]``, ``3e-6``)."""
    key, sep, raw = text.partition("=")
    if not sep or not key.strip():
        raise ParameterError(f"--set expects KEY=VALUE such as mpc.Np=20, got {text!r}")
    if any(not part.strip() for part in key.split(".")):
        raise ParameterError(f"--set {text!r}: the key {key.strip()!r} has an empty part; expected dotted names "
                             "such as mpc.Np=20")  # fmt: skip
    try:
        value = tomllib.loads(f"v = {raw.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw.strip()
    return key.strip(), value


def toml_value(value: Any) -> str:
    """``value`` (a bool, number, string or flat sequence) as a TOML value that reads back exactly."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        return repr(float(value))  # the shortest string that reads back as the same float
    if isinstance(value, str):
        return json.dumps(value)  # a TOML basic string
    if isinstance(value, (list, tuple, np.ndarray)):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    raise TypeError(f"cannot write {value!r} as TOML")


def to_toml(params: ControllerSet) -> str:
    """The whole parameter set as a TOML parameter file: :func:`load_overrides` reads it
    back, and :func:`with_overrides` of it on any named set gives ``params`` exactly (a
    value that is None, the default, is left out)."""
    lines = ["# Parameter set of a run, every value resolved (irp6 ... --params-file this file).",
             f"Ts = {toml_value(params.Ts)}", f"joints = {toml_value(params.joints)}"]  # fmt: skip

    def table(name: str, record: Any) -> None:
        lines.extend(["", f"[{name}]"])
        nested = []
        for f in fields(record):
            value = getattr(record, f.name)
            if value is None:
                continue
            if hasattr(value, "__dataclass_fields__"):
                nested.append((f"{name}.{f.name}", value))
            else:
                lines.append(f"{f.name} = {toml_value(value)}")
        for sub, value in nested:
            table(sub, value)

    for controller, attr in CONTROLLER_SECTIONS.items():
        table(controller, getattr(params, attr))
    return "\n".join(lines) + "\n"
