"""``irp6 report``: REPRODUCTION.md from fresh runs of both scenarios, with the runs'
records beside it, in one output folder (written whole or not at all)."""

from __future__ import annotations

import argparse
from typing import Any

from irp6_mj.cli.common import int_at_least


def main(args: argparse.Namespace) -> int:
    """Run ``irp6 report`` with parsed ``args``; the exit status."""
    from irp6_mj.cli.common import phase
    from irp6_mj.cli.outputs import output_folder
    from irp6_mj.io import write_json, write_text

    with output_folder(args.out, command="irp6 report") as tmp:
        from irp6_mj.studies.report import run_reproduction
        from irp6_mj.studies.reproduction import reproduction_markdown

        data = run_reproduction(tmp, progress=phase, seeds=args.seeds)
        data["runs_dir"] = args.out  # the folder's name once it is in place, not the temporary one's
        write_json(tmp / "reproduction.json", data)
        write_text(tmp / "REPRODUCTION.md", reproduction_markdown(data))
    print(f"wrote {args.out}/REPRODUCTION.md and {args.out}/<scenario>-<params>/compare.json")
    return 0


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``irp6 report`` to the sub-parsers of :func:`irp6_mj.cli.build_parser`."""
    p = subparsers.add_parser("report", help="REPRODUCTION.md from fresh runs of both scenarios",
                              description="Run every controller on both scenarios with both parameter sets, and the "
                              "MPC study beyond the paper, and write REPRODUCTION.md with the runs' records. Each part whose "
                              "runs move under a 1e-9 rad perturbation of the initial state runs again once per seed "
                              "and is shown as the ensemble's median and range. The runs compute on one BLAS thread and, on x86-64, under OpenBLAS's "
                              "baseline kernel (OPENBLAS_CORETYPE=Prescott, in a child process), so the report is the "
                              "same on any x86-64 machine but for timings. The repository's copy is updated by "
                              "scripts/regenerate.py.")  # fmt: skip
    p.add_argument("--out", default="runs/report", help="output folder for REPRODUCTION.md and the runs' records, "
                   "replaced whole (default runs/report)")  # fmt: skip
    p.add_argument("--seeds", type=int_at_least(2, " (an ensemble needs two runs)"), default=16,
                   help="perturbed runs of each ensemble (default 16; >= 2)")  # fmt: skip
    p.set_defaults(func=main)
    return p
