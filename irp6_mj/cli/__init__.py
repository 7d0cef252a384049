"""The ``irp6`` command line: one module per sub-command, each with its parser
(``add_parser``) and its ``main``, imported by :func:`build_parser` (so that :func:`main`
makes the process settings of :mod:`irp6_mj.cli.setup` before numpy and mujoco load).
Bad input prints one line and exits with status 2."""

from __future__ import annotations

import os
import signal
import sys
from collections.abc import Sequence

from irp6_mj.cli.common import (
    EXIT_BAD_INPUT,
    EXIT_BROKEN_PIPE,
    EXIT_INTERRUPTED,
    EXIT_TERMINATED,
    Parser,
    Terminated,
    signals_raise,
)
from irp6_mj.cli.outputs import interrupted
from irp6_mj.cli.setup import announce_numba_compilation, process_settings
from irp6_mj.errors import Irp6Error

__all__ = ["EXIT_BAD_INPUT", "build_parser", "console", "main"]

DESCRIPTION = ("CTC-PD, linear MPC and their hybrid on the IRp-6 arm, simulated in MuJoCo. Bad input prints one "
               "line and exits with status 2; a diverged run exits with status 3.")  # fmt: skip


def build_parser() -> Parser:
    """The ``irp6`` parser with every sub-command."""
    from irp6_mj import __version__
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

    parser = Parser(prog="irp6", description=DESCRIPTION)
    parser.add_argument("--version", action="version", version=f"irp6 {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=Parser)
    parser.set_defaults(_commands=sub.choices)  # each sub-command's parser, for its own errors (main)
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
    (SIGINT), 143 terminated (SIGTERM), 141 standard output's reader went away (no
    message); an interrupted command leaves none of its output behind.
    """
    process_settings()  # before the sub-commands import numpy and mujoco
    announce_numba_compilation()
    parser = build_parser()
    words = list(sys.argv[1:] if argv is None else argv)
    args, unknown = parser.parse_known_args(words)
    if unknown:  # said by the parser whose part of the line holds them: "irp6 run: error: ..." after the command
        before = words[: words.index(args.command)] if args.command in words else words
        mine = [u for u in unknown if u in before]  # irp6's own part of the line
        if mine:
            parser.error(f"unrecognized arguments: {' '.join(mine)}")
        args._commands[args.command].error(f"unrecognized arguments: {' '.join(unknown)}")
    try:
        with signals_raise():
            status = int(args.func(args) or 0)
        if interrupted() is not None:  # a signal whose exception a library swallowed: no output was committed
            return _stopped()
        return status
    except (KeyboardInterrupt, Terminated):
        return _stopped()
    except Irp6Error as exc:
        if interrupted() is not None:  # e.g. a child process killed by the same Ctrl-C
            return _stopped()
        print(f"irp6 {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except OSError as exc:  # a file system or resource error the checks could not foresee
        if interrupted() is not None:  # ffmpeg or a worker killed by the same Ctrl-C: a broken pipe
            return _stopped()
        if isinstance(exc, BrokenPipeError) and _stdout_closed():  # `irp6 ... | head`: the reader has what it wanted
            _silence_stdout()
            return EXIT_BROKEN_PIPE
        where = f" {str(exc.filename)!r}" if exc.filename else ""
        print(f"irp6 {args.command}: error: cannot write{where}: {exc.strerror or exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except MemoryError:
        print(f"irp6 {args.command}: error: out of memory; expected smaller sizes (horizons, durations, frames)",
              file=sys.stderr)  # fmt: skip
        return EXIT_BAD_INPUT


def console() -> None:
    """The ``irp6`` console script: :func:`main`, then exit with its status. Once the
    command has finished (its output complete or removed), SIGINT and SIGTERM are ignored
    while the interpreter tears its modules down (a few tenths of a second): a Ctrl-C then
    has nothing left to stop, and must not turn a finished command's status into 130."""
    status = main()
    for s in (signal.SIGINT, signal.SIGTERM):
        signal.signal(s, signal.SIG_IGN)
    try:
        sys.stdout.flush()
    except BrokenPipeError:
        _silence_stdout()
    sys.exit(status)


def _stdout_closed() -> bool:
    """Whether standard output is a pipe whose reader has closed it."""
    try:
        import select

        poll = select.poll()
        poll.register(sys.stdout.fileno(), select.POLLOUT)
        return any(events & select.POLLERR for _, events in poll.poll(0))
    except (AttributeError, OSError, ValueError):  # no poll, no file descriptor: not a closed pipe
        return False


def _silence_stdout() -> None:
    """Point standard output at /dev/null, so the interpreter's last flush has nowhere to fail."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (AttributeError, OSError, ValueError):
        pass


def _stopped() -> int:
    """Report an interruption (Ctrl-C: 130) or termination (SIGTERM: 143); its exit status."""
    if interrupted() == signal.SIGTERM:
        print("irp6: terminated", file=sys.stderr)
        return EXIT_TERMINATED
    print("irp6: interrupted", file=sys.stderr)
    return EXIT_INTERRUPTED
