"""What every sub-command shares: the parser that exits 2 in one line, writing a run's
files, the metrics table."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

EXIT_BAD_INPUT = 2
"""Exit status of bad input (one line on stderr, no traceback)."""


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
