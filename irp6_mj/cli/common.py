"""What every sub-command shares: the parser that exits 2 in one line, SIGTERM turned
into an exception (so atomic writes clean up), the checks of output paths made before any
work starts, writing a run's files (metrics, log and the resolved parameter set), the
report of a diverged run, the metrics table."""

from __future__ import annotations

import argparse
import os
import signal
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from irp6_mj.errors import ParameterError

EXIT_BAD_INPUT = 2
"""Exit status of bad input (one line on stderr, no traceback)."""
EXIT_DIVERGED = 3
"""Exit status of a run that diverged (its metrics are written, with status ``diverged``)."""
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


def _nearest_existing(path: Path) -> Path:
    p = path
    while not p.exists() and p != p.parent:
        p = p.parent
    return p


def check_out_dir(text: str, option: str = "--out") -> Path:
    """An output folder that exists or can be created, and can be written.

    Raises:
        ParameterError: naming the option, the path and what is wrong with it.
    """
    path = Path(text)
    if path.exists() and not path.is_dir():
        raise ParameterError(f"{option} {text!r} is a file; expected a folder (existing or to be created)")
    base = _nearest_existing(path)
    if not base.is_dir():
        raise ParameterError(f"{option} {text!r}: {str(base)!r} is a file, so no folder can be made below it")
    if not os.access(base, os.W_OK | os.X_OK):
        raise ParameterError(f"{option} {text!r}: {str(base)!r} is not writable; expected a folder you can write")
    return path


def check_out_file(text: str, option: str = "--out", suffix: str | None = None) -> Path:
    """An output file whose folder exists or can be created and written, and which is not
    a folder itself (``suffix``: the extension it must have, e.g. ``.mp4``).

    Raises:
        ParameterError: naming the option, the path and what is wrong with it.
    """
    path = Path(text)
    if suffix is not None and path.suffix != suffix:
        raise ParameterError(f"{option} must name a {suffix} file, got {text!r}")
    if path.is_dir():
        raise ParameterError(f"{option} {text!r} is a folder; expected a file name")
    check_out_dir(str(path.parent), option=f"{option} {text!r}: its folder")
    return path


@contextmanager
def removed_on_failure(*paths: Path, folders: tuple[Path, ...] = ()) -> Iterator[None]:
    """Remove ``paths`` (files this command writes) and, of ``folders``, those it created
    and left empty, if the block fails or is interrupted: a failed command leaves none of
    its output behind."""
    existed = {p: p.exists() for p in (*paths, *folders)}
    try:
        yield
    except BaseException:
        for p in paths:
            if p.is_file() and not existed[p]:
                p.unlink()
        for d in sorted(folders, key=lambda d: len(d.parts), reverse=True):  # deepest first
            if d.is_dir() and not existed[d] and not any(d.iterdir()):
                d.rmdir()
        raise


def write_run(out: Path, result: Any, params: Any) -> None:
    """Write a run's ``log.npz``, ``metrics.json`` and ``params.toml`` (the resolved
    parameter set, Ts included: ``--params-file out/params.toml`` repeats the run) into
    ``out``."""
    from irp6_mj.control.overrides import to_toml
    from irp6_mj.io import write_json, write_text

    out.mkdir(parents=True, exist_ok=True)
    result.log.save(str(out / "log.npz"))  # atomic
    write_text(out / "params.toml", to_toml(params))
    write_json(out / "metrics.json", result.metrics)


def report_divergence(command: str, metrics: dict[str, Any]) -> int:
    """One line on stderr for a diverged run; the exit status (0 if it did not diverge)."""
    if metrics["status"] == "ok":
        return 0
    print(f"irp6 {command}: {metrics['controller']} diverged: {metrics.get('diverged_reason', '')}; the metrics "
          f"cover t = 0 to {metrics['duration_s']:g} s", file=sys.stderr)  # fmt: skip
    return EXIT_DIVERGED


def phase(text: str) -> None:
    """A line on stderr naming the phase of a long command that starts now."""
    print(f"irp6: {text}", file=sys.stderr, flush=True)


def add_duration_option(p: argparse.ArgumentParser) -> None:
    """``--duration``: the simulated time, in place of the scenario's."""
    from irp6_mj.simulation.scenarios import MAX_DURATION_S

    p.add_argument("--duration", type=float, default=None,
                   help=f"simulated time [s], in (0, {MAX_DURATION_S:g}] (default: the scenario's)")  # fmt: skip


def scenario_from_args(args: argparse.Namespace) -> Any:
    """The scenario the options name, with ``--duration`` applied (validated)."""
    from irp6_mj.simulation.scenarios import get_scenario

    sc = get_scenario(args.scenario)
    return sc if getattr(args, "duration", None) is None else sc.with_duration(args.duration)
