"""``irp6 bench``: the benchmarks, their JSON, table and README section."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from irp6_mj.cli.common import positive_int
from irp6_mj.studies.bench.arm import arm_lines
from irp6_mj.studies.bench.measure import run_bench
from irp6_mj.studies.bench.performance import machine_line, performance_markdown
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
        check_out_file(str(args.section), "--section", edits=True)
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
        write_text(args.section, performance_markdown(bench))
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
    p.add_argument("--section", type=Path, default=None, help="also write the README Performance section here")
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
