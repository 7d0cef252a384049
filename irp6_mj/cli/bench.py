"""``irp6 bench``: the benchmarks, their JSON, table and generated performance section."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from irp6_mj.cli.common import positive_int
from irp6_mj.studies.bench.arm import arm_lines
from irp6_mj.studies.bench.measure import run_bench
from irp6_mj.studies.bench.performance import machine_line
from irp6_mj.studies.bench.report import bench_table

EXIT_TARGETS_MISSED = 1
"""Exit status of a full bench whose measurements miss a target (the JSON is written)."""


def main(args: argparse.Namespace) -> int:
    """Run ``irp6 bench`` with parsed ``args``; the exit status."""
    from irp6_mj.cli.common import check_out_file
    from irp6_mj.io import write_json, write_text

    check_out_file(str(args.json), "--json", suffix=".json")
    if args.table:
        check_out_file(str(args.table), "--table")
    if args.section:
        check_section_target(args.section, args.quick)
    robot = None
    if args.robot is not None:  # converted before anything is timed: a bad arm is one line, exit 2
        from irp6_mj.model.arm_options import load_robot_options
        from irp6_mj.model.robots import load_robot

        if args.params_file:
            from irp6_mj.errors import ParameterError
            from irp6_mj.io import read_toml

            other = sorted(set(read_toml(args.params_file, "parameter file")) - {"robot"})
            if other:
                raise ParameterError(f"--params-file {args.params_file}: bench reads only its [robot] table; the "
                                     f"controllers run with the arm's defaults (remove {other})")  # fmt: skip
        robot = load_robot(args.robot, load_robot_options(args.params_file) if args.params_file else None)
    elif args.params_file:
        from irp6_mj.errors import ParameterError

        raise ParameterError(
            "--params-file goes with --robot (its [robot] table); expected --robot FILE|menagerie:NAME"
        )
    bench = run_bench(
        quick=args.quick,
        repeats=args.repeats,
        render=not args.no_render,
        blas_threads=args.blas_threads,
        progress=lambda msg: print(f"bench: {msg}", file=sys.stderr, flush=True),
        robot=robot,
    )
    table = bench_table(bench) + arm_lines(bench)
    write_json(args.json, bench)
    written = [str(args.json)]
    if args.table:
        write_text(args.table, table)
        written.append(str(args.table))
    if args.section:
        from irp6_mj.studies.docs import performance_body  # imports the model: after the process settings

        write_text(args.section, with_section(args.section, performance_body(bench)))
        written.append(str(args.section))
    print(f"machine: {machine_line(bench)}")
    print(table, end="")
    print(f"wrote {', '.join(written)} ({bench['bench_wall_s']:.1f} s)")
    targets = [t for t in bench["targets"].values() if isinstance(t, dict)]
    if args.quick:
        print("bench --quick: a smoke test; no target judged", file=sys.stderr)
        return 0
    failed = [t["description"] for t in targets if t["pass"] is False]
    if failed:
        print(f"irp6 bench: {len(failed)} of {len(targets)} targets not met: {'; '.join(failed)}", file=sys.stderr)
        return EXIT_TARGETS_MISSED
    return 0


SECTION = "performance"
"""The name of the generated section ``--section`` rewrites (its ``<!-- BEGIN performance -->``
and ``<!-- END performance -->`` markers, as in docs/performance.md)."""


def check_section_target(path: Path, quick: bool) -> None:
    """``--section``'s document, before any work: a file that does not exist yet (it is
    written as the section between its markers), or a text file that holds the section's
    markers (only the section is rewritten); never with ``--quick``, a smoke test.

    Raises:
        ParameterError: naming the option, the file and what it lacks.
    """
    from irp6_mj.cli.common import check_out_file
    from irp6_mj.errors import ParameterError

    if quick:
        raise ParameterError("--section records a measurement and --quick is a smoke test; drop one of them")
    check_out_file(str(path), "--section", edits=True)
    if path.exists():
        text = _document(path)
        begin, end = f"<!-- BEGIN {SECTION} -->", f"<!-- END {SECTION} -->"
        if begin not in text or end not in text.split(begin, 1)[1]:
            raise ParameterError(f"--section {str(path)!r} has no {begin} ... {end} markers; expected a document "
                                 "that holds them (as docs/performance.md does) or a new file name")  # fmt: skip


def with_section(path: Path, body: str) -> str:
    """The text of ``--section``'s document with the section's body replaced (a new file:
    the body between the markers)."""
    from irp6_mj.studies.docs import replace_section

    if not path.exists():
        return f"<!-- BEGIN {SECTION} -->\n{body.rstrip()}\n<!-- END {SECTION} -->\n"
    return replace_section(_document(path), SECTION, body)


def _document(path: Path) -> str:
    """The UTF-8 text of ``--section``'s existing document (a regular file of at most
    :data:`~irp6_mj.io.MAX_INPUT_BYTES`).

    Raises:
        ParameterError: not a regular file, too large, unreadable or not UTF-8 text.
    """
    from irp6_mj.errors import ParameterError
    from irp6_mj.io import check_input_file

    check_input_file(path, "--section", kind="a markdown document")
    try:
        return path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        why = getattr(exc, "strerror", None) or "not UTF-8 text"
        raise ParameterError(f"--section {str(path)!r} cannot be read ({why}); expected a markdown document") from None


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``irp6 bench`` to the CLI's sub-parsers (``argparse`` ``add_subparsers()`` result).

    Returns:
        The new sub-parser.
    """
    p = subparsers.add_parser(
        "bench",
        help="time the controllers, QP, dynamics terms, whole runs and rendering; write JSON and a table",
        description="Measure per-step controller time (CTC-PD, computed torque, MPC, hybrid), the MPC's QP solve, "
        "the dynamics terms, whole paper runs as real-time factors and rendering speed, on this machine; in the "
        "same run yardsticks of the machine (one mj_step, a Cholesky solve, the step's matrix-vector products) "
        "and peer QP solvers on the MPC's own QPs (those of the `bench` extra that are installed); record the "
        "targets, ratios to those, as pass / fail. With --robot, also every controller on that arm and its "
        "fixed-model MPC step against the IRp-6's in the same run.",
    )

    p.add_argument("--json", type=Path, default=Path("runs/bench.json"), help="output JSON (default runs/bench.json)")
    p.add_argument("--table", type=Path, default=Path("runs/bench.md"),
                   help="output markdown table (default runs/bench.md)")  # fmt: skip
    p.add_argument("--section", type=Path, default=None, help="also rewrite the generated performance section (between its BEGIN/END performance markers) of this "
                   "document, e.g. docs/performance.md; a new file gets the section alone")  # fmt: skip
    p.add_argument("--quick", action="store_true",
                   help="small sizes and fewer repeats (irp6_mj.studies.bench.QUICK): a smoke test, not a measurement")  # fmt: skip
    p.add_argument("--repeats", type=positive_int, default=None,
                   help="repeats (default: irp6_mj.studies.bench.FULL's, or QUICK's with --quick)")  # fmt: skip
    p.add_argument("--blas-threads", type=positive_int, default=None,
                   help="set numpy's OpenBLAS to this many threads for the bench (default: as found)")  # fmt: skip
    p.add_argument("--no-render", action="store_true", help="skip the rendering measurement (no OpenGL needed)")
    p.add_argument("--robot", metavar="FILE|menagerie:NAME", help="also time every controller on this arm (an MJCF file or menagerie:NAME), and "
                   "its fixed-model MPC step against the IRp-6's in the same run (docs/your-own-arm.md)")  # fmt: skip
    p.add_argument("--params-file", help="TOML file whose [robot] table completes the arm's model; with --robot")
    p.set_defaults(func=main)
    return p
