"""What every sub-command shares: the parser that exits 2 in one line, SIGTERM turned
into an exception (so atomic writes clean up), the checks of output paths made before any
work starts, writing a run's files (metrics, log and the resolved parameter set), the
report of a diverged run, the metrics table."""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from irp6_mj.cli.outputs import Terminated, clear_signals, note_signal
from irp6_mj.cli.targets import check_not_checkout_file, check_target, kind_of
from irp6_mj.errors import ParameterError
from irp6_mj.io import set_handlers

EXIT_BAD_INPUT = 2
"""Exit status of bad input (one line on stderr, no traceback)."""
EXIT_DIVERGED = 3
"""Exit status of a run that diverged (its metrics are written, with status ``diverged``)."""
EXIT_INTERRUPTED = 128 + signal.SIGINT
"""Exit status after Ctrl-C (SIGINT)."""
EXIT_TERMINATED = 128 + signal.SIGTERM
"""Exit status after SIGTERM (the shell's convention, 128 + signal number)."""
EXIT_BROKEN_PIPE = 128 + signal.SIGPIPE
"""Exit status when the reader of standard output went away (``irp6 ... | head``): no
message, as a program killed by SIGPIPE."""


def _on_signal(signum: int, frame: object) -> None:
    note_signal(signum)
    if signum == signal.SIGINT:
        raise KeyboardInterrupt
    raise Terminated(signum)


@contextmanager
def signals_raise() -> Iterator[None]:
    """Within the block, SIGINT raises ``KeyboardInterrupt`` and SIGTERM :class:`Terminated`,
    and both are recorded (:func:`irp6_mj.cli.outputs.interrupted`), so a signal whose
    exception a library swallows still stops the command before it commits any output.
    The previous handlers are restored after; outside the main thread the block runs unchanged.
    """
    clear_signals()
    if threading.current_thread() is not threading.main_thread():  # signal.signal works in the main thread only
        yield
        return
    previous = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        set_handlers(dict.fromkeys(previous, _on_signal))  # a signal meanwhile raises here, inside the try
        yield
    finally:
        set_handlers(previous)  # every one back, even if a signal comes while they are restored


class Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line and exit status 2 (no usage dump)."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message}\n")


def int_at_least(minimum: int, why: str = "") -> Callable[[str], int]:
    """``argparse`` type: an integer >= ``minimum`` (``why`` said in the error, if given)."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            value = None
        if value is None or value < minimum:
            expected = "a positive integer" if minimum == 1 else f"an integer >= {minimum}"
            raise argparse.ArgumentTypeError(f"expected {expected}{why}, got {text!r}") from None
        return value

    return parse


positive_int = int_at_least(1)
"""``argparse`` type: an integer >= 1."""


def print_table(rows: list[dict[str, Any]]) -> None:
    """Print the comparison table of some runs' metrics."""
    from irp6_mj.studies.tables import comparison_table

    print(comparison_table(rows))


def check_out_dir(text: str, option: str = "--out") -> Path:
    """An output folder that exists or can be created, and can be written (the rules of
    :func:`irp6_mj.cli.targets.check_target`: not ``/``, empty, a pseudo file system or
    the package).

    Raises:
        ParameterError: naming the option, the path and what is wrong with it.
    """
    path = Path(text)
    if path.exists() and not path.is_dir():
        raise ParameterError(f"{option} {text!r} is {kind_of(path)}; expected a folder (existing or to be created)")
    check_target(text, option)
    return path


def check_out_file(text: str, option: str = "--out", suffix: str | None = None, *, edits: bool = False) -> Path:
    """An output file whose folder exists or can be created and written, and which is not
    a folder itself (``suffix``: the extension it must have, e.g. ``.mp4``), nor a file of
    the source checkout it would replace (:func:`~irp6_mj.cli.targets.check_not_checkout_file`;
    ``edits``: the command rewrites one generated section of an existing document, which
    it may).

    Raises:
        ParameterError: naming the option, the path and what is wrong with it.
    """
    path = Path(text)
    if suffix is not None and path.suffix != suffix:
        raise ParameterError(f"{option} must name a {suffix} file, got {text!r}")
    if path.is_dir():
        raise ParameterError(f"{option} {text!r} is a folder; expected a file name")
    if not edits:
        check_not_checkout_file(text, option)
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


def write_run(out: Path, result: Any, params: Any, robot_toml: str = "") -> None:
    """Write a run's ``log.npz``, ``metrics.json`` and ``params.toml`` (the resolved
    parameter set, Ts included, and ``robot_toml``, the ``[robot]`` table of an arm that
    is not the IRp-6: ``--params-file out/params.toml`` repeats the run) into ``out``."""
    from irp6_mj.control.overrides import to_toml
    from irp6_mj.io import write_json, write_text

    out.mkdir(parents=True, exist_ok=True)
    result.log.save(str(out / "log.npz"))  # atomic
    write_text(out / "params.toml", to_toml(params) + robot_toml)
    write_json(out / "metrics.json", result.metrics)


def report_divergence(command: str, metrics: dict[str, Any]) -> int:
    """One line on stderr for a diverged run; the exit status (0 if it did not diverge)."""
    if metrics["status"] == "ok":
        return 0
    print(f"irp6 {command}: {metrics['controller']} diverged: {metrics.get('diverged_reason', '')}; the metrics "
          f"cover t = 0 to {metrics['duration_s']:g} s", file=sys.stderr)  # fmt: skip
    return EXIT_DIVERGED


def report_fallbacks(command: str, metrics: dict[str, Any], steps: int) -> None:
    """One line on stderr for a run whose QP fell back at half of its ``steps`` control steps
    or more (each such step holds the last plan, shifted: ``mpc.soft_limits = "hard"`` from a
    start outside Table 1, for example, fails every step), naming why."""
    fallbacks = int(metrics.get("qp_fallbacks", 0))
    if not steps or 2 * fallbacks < steps:
        return
    why = "; ".join(metrics.get("qp_fallback_reasons") or ["the solver failed"])
    print(f"irp6 {command}: warning: {metrics['controller']}'s QP found no plan at {fallbacks} of {steps} control "
          f"steps, which held the last plan shifted instead ({why})", file=sys.stderr)  # fmt: skip


def report_contacts(command: str, name: str, plant: Any, log: Any) -> None:
    """One line on stderr for a run in which the plant's links touched something (the
    floor, another link): contact forces are outside the controllers' model
    (:func:`irp6_mj.simulation.contacts.first_contact`)."""
    from irp6_mj.simulation.contacts import first_contact

    hit = first_contact(plant, log.t, log.q)
    if hit is not None:
        print(f"irp6 {command}: warning: {name}'s links touch ({hit.geoms[0]} and {hit.geoms[1]} from t = {hit.t:.2f} s, "
              f"{hit.steps} of {len(log.t)} steps): the plant's contact forces are not in the controllers' model, so "
              "these numbers measure a collision (docs/your-own-arm.md)", file=sys.stderr)  # fmt: skip


def phase(text: str) -> None:
    """A line on stderr naming the phase of a long command that starts now."""
    print(f"irp6: {text}", file=sys.stderr, flush=True)


def add_scenario_options(p: argparse.ArgumentParser) -> None:
    """``--scenario NAME`` (the robot's, checked when the robot is known) and
    ``--scenario-file FILE.toml`` (:func:`scenario_from_args` reads them)."""
    p.add_argument("--scenario", default=None, metavar="NAME",
                   help="scenario: paper or limits on the IRp-6 (default paper), reach or limits on another arm "
                   "(default reach)")  # fmt: skip
    p.add_argument("--scenario-file", default=None, metavar="FILE.toml",
                   help="your own move: TOML with goal and optional start (keyframe name or pose), move_time [s], "
                   "duration [s], profile (cubic, quintic, septic), name")  # fmt: skip


def add_duration_option(p: argparse.ArgumentParser) -> None:
    """``--duration``: the simulated time, in place of the scenario's."""
    from irp6_mj.simulation.scenarios import MAX_DURATION_S

    p.add_argument("--duration", type=float, default=None,
                   help=f"simulated time [s], at least {MIN_CONTROL_STEPS} control steps and at most {MAX_DURATION_S:g} "
                   "(default: the scenario's)")  # fmt: skip


MIN_CONTROL_STEPS = 5
"""Shortest ``--duration`` in control steps: a shorter run has no metrics worth the name."""


def scenario_from_args(args: argparse.Namespace, Ts: float | None = None, robot: Any = None) -> Any:
    """The scenario the options name for ``robot`` (None: the IRp-6): ``--scenario`` (by
    default ``paper`` on the IRp-6, ``reach`` on another arm) or ``--scenario-file``, with
    ``--duration`` applied (validated: at least :data:`MIN_CONTROL_STEPS` control periods
    ``Ts`` [s] when ``Ts`` is given).

    Raises:
        ParameterError: naming the option, its value and what is allowed.
    """
    from irp6_mj.simulation.scenarios import MAX_DURATION_S, get_scenario, load_scenario_file

    file = getattr(args, "scenario_file", None)
    if file is not None:
        if args.scenario is not None:
            raise ParameterError("--scenario and --scenario-file name two scenarios; expected one of them")
        sc = load_scenario_file(file, robot)
    else:
        irp6 = robot is None or robot.is_irp6
        sc = get_scenario(args.scenario or ("paper" if irp6 else "reach"), robot)
    duration = getattr(args, "duration", None)
    if duration is None:
        return sc
    if Ts is None and hasattr(args, "params"):  # a command that did not pass its Ts: the one its options give
        from irp6_mj.cli.params import params_from_args

        Ts = params_from_args(args)[0].Ts
    lo = MIN_CONTROL_STEPS * (Ts if Ts is not None else 0.0)
    if Ts is not None and not (lo <= duration <= MAX_DURATION_S):  # NaN fails both
        raise ParameterError(f"--duration {duration!r} is outside [{lo:g}, {MAX_DURATION_S:g}] s (at least "
                             f"{MIN_CONTROL_STEPS} control steps of Ts = {Ts:g} s)")  # fmt: skip
    try:
        return sc.with_duration(duration)
    except ParameterError as exc:
        raise ParameterError(f"--duration: {exc}") from None
