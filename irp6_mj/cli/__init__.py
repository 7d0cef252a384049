"""The ``irp6`` command line: one module per sub-command, each with its parser
(``add_parser``) and its ``main``. Bad input prints one line and exits with status 2."""

from __future__ import annotations

import sys
from collections.abc import Sequence

from irp6_mj.cli import (
    bench,
    beyond,
    check_dynamics,
    compare,
    equilibria,
    render,
    report,
    robustness,
    run,
    tune,
    view,
)
from irp6_mj.cli.common import EXIT_BAD_INPUT, EXIT_TERMINATED, Parser, Terminated, sigterm_raises
from irp6_mj.errors import Irp6Error

__all__ = ["EXIT_BAD_INPUT", "build_parser", "main"]


def build_parser() -> Parser:
    """The ``irp6`` parser with every sub-command."""
    parser = Parser(prog="irp6", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True, parser_class=Parser)
    for command in (check_dynamics, equilibria, run, compare, render, view, robustness, bench, beyond, report, tune):
        command.add_parser(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``irp6`` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        with sigterm_raises():
            return int(args.func(args) or 0)
    except Irp6Error as exc:
        print(f"irp6 {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("irp6: interrupted", file=sys.stderr)
        return 130
    except Terminated:
        print("irp6: terminated", file=sys.stderr)
        return EXIT_TERMINATED
