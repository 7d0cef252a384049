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
    leaderboard,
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

DESCRIPTION = ("CTC-PD, linear MPC and their hybrid on the IRp-6 arm, simulated in MuJoCo. Bad input prints one "
               "line and exits with status 2; a diverged run exits with status 3.")  # fmt: skip


def build_parser() -> Parser:
    """The ``irp6`` parser with every sub-command."""
    parser = Parser(prog="irp6", description=DESCRIPTION)
    sub = parser.add_subparsers(dest="command", required=True, parser_class=Parser)
    for command in (
        check_dynamics,
        equilibria,
        run,
        compare,
        render,
        view,
        robustness,
        leaderboard,
        bench,
        beyond,
        report,
        tune,
    ):
        command.add_parser(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``irp6`` console script.

    Exit status: 0 done, 2 bad input (or a file that cannot be written; one line on
    stderr, no traceback), 3 a run diverged (its metrics are written), 130 interrupted
    (SIGINT), 143 terminated (SIGTERM); an interrupted command leaves none of its output
    behind.
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        with sigterm_raises():
            return int(args.func(args) or 0)
    except Irp6Error as exc:
        print(f"irp6 {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except OSError as exc:  # a file system or resource error the checks could not foresee
        where = f" {str(exc.filename)!r}" if exc.filename else ""
        print(f"irp6 {args.command}: error: cannot write{where}: {exc.strerror or exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except MemoryError:
        print(f"irp6 {args.command}: error: out of memory; expected smaller sizes (horizons, durations, frames)",
              file=sys.stderr)  # fmt: skip
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("irp6: interrupted", file=sys.stderr)
        return 130
    except Terminated:
        print("irp6: terminated", file=sys.stderr)
        return EXIT_TERMINATED
