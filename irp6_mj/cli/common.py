"""What every sub-command shares: the parser that exits 2 in one line, SIGTERM turned
into an exception (so atomic writes clean up), writing a run's files, the metrics table."""

from __future__ import annotations

import argparse
import signal
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

EXIT_BAD_INPUT = 2
"""Exit status of bad input (one line on stderr, no traceback)."""
EXIT_TERMINATED = 128 + signal.SIGTERM
"""Exit status after SIGTERM (the shell's convention, 128 + signal number)."""


class Terminated(BaseException):
    """Raised in the main thread on SIGTERM, so that ``finally`` blocks and the atomic
    writes' clean-up run as they do for Ctrl-C (a ``BaseException``, like ``KeyboardInterrupt``)."""


def _raise_terminated(signum: int, frame: object) -> None:
    raise Terminated(signum)


@contextmanager
def sigterm_raises() -> Iterator[None]:
    """Within the block, SIGTERM raises :class:`Terminated`; the previous handler is restored after.

    Only the main thread can install a handler; elsewhere the block runs unchanged.
    """
    try:
        previous = signal.signal(signal.SIGTERM, _raise_terminated)
    except ValueError:  # not the main thread
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


class Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line and exit status 2 (no usage dump)."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message}\n")


def positive_int(text: str) -> int:
    """``argparse`` type: an integer >= 1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    return value


def print_table(rows: list[dict[str, Any]]) -> None:
    """Print the comparison table of some runs' metrics."""
    from irp6_mj.studies.tables import comparison_table

    print(comparison_table(rows))


def write_run(out: Path, result: Any) -> None:
    """Write a run's ``log.npz`` and ``metrics.json`` into ``out``."""
    from irp6_mj.io import write_json

    out.mkdir(parents=True, exist_ok=True)
    result.log.save(str(out / "log.npz"))
    write_json(out / "metrics.json", result.metrics)
