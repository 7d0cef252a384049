"""The parameter options every simulating sub-command shares: --params, --params-file, --set."""

from __future__ import annotations

import argparse
from typing import Any

from irp6_mj.control.overrides import load_overrides, parse_assignment, with_overrides
from irp6_mj.control.params import ControllerSet
from irp6_mj.control.sets import PARAMETER_SET_NAMES, parameter_set


def add_params_options(p: argparse.ArgumentParser) -> None:
    """Add ``--params``, ``--params-file`` and ``--set`` to a sub-command's parser."""
    p.add_argument("--params", default="paper", choices=PARAMETER_SET_NAMES, help="parameter set (default: paper)")
    p.add_argument("--params-file", help="TOML file of overrides: tables [ctc-pd], [computed-torque], [mpc], [hybrid]")
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="override one parameter, e.g. mpc.Np=20")


def params_from_args(args: argparse.Namespace) -> tuple[ControllerSet, str]:
    """The validated parameter set the options name, and its label for the metrics.

    Raises:
        ParameterError: naming the key, the value and what is allowed.
    """
    base = parameter_set(args.params)
    overrides: dict[str, Any] = {}
    if args.params_file:
        overrides.update(load_overrides(args.params_file))
    for text in args.set or []:
        key, value = parse_assignment(text)
        overrides[key] = value
    label = args.params + ("+overrides" if overrides else "")
    return (with_overrides(base, overrides) if overrides else base), label
