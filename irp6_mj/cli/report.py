"""``irp6 report``: REPRODUCTION.md from fresh runs of both scenarios."""

from __future__ import annotations

import argparse
from typing import Any


def main(args: argparse.Namespace) -> int:
    """Run ``irp6 report`` with parsed ``args``; the exit status."""
    from irp6_mj.cli.common import check_out_dir, check_out_file, phase
    from irp6_mj.studies.report import write_reproduction

    out = check_out_file(args.out, suffix=".md")
    runs = check_out_dir(args.runs, "--runs")
    path = write_reproduction(out, runs, progress=phase, seeds=args.seeds)
    print(f"wrote {path} and {args.runs}/<scenario>-<params>/compare.json")
    return 0


def ensemble_seeds(text: str) -> int:
    """``argparse`` type of ``--seeds``: an integer >= 2 (an ensemble needs two runs)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer >= 2, got {text!r}") from None
    if value < 2:
        raise argparse.ArgumentTypeError(f"expected an integer >= 2 (an ensemble needs two runs), got {text!r}")
    return value


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``irp6 report`` to the sub-parsers of :func:`irp6_mj.cli.build_parser`."""
    p = subparsers.add_parser("report", help="regenerate REPRODUCTION.md from fresh runs of both scenarios",
                              description="Run every controller on both scenarios with both parameter sets, and the "
                              "MPC study beyond the paper, and write REPRODUCTION.md. Each part whose runs move under "
                              "a 1e-9 rad perturbation of the initial state runs again once per seed and is shown as "
                              "the ensemble's median and range (about ten minutes on 2 cores).")  # fmt: skip
    p.add_argument("--out", default="REPRODUCTION.md", help="report file (default REPRODUCTION.md)")
    p.add_argument("--runs", default="runs", help="folder for the compare.json of each run (default runs/)")
    p.add_argument("--seeds", type=ensemble_seeds, default=16,
                   help="perturbed runs of each ensemble (default 16; >= 2)")  # fmt: skip
    p.set_defaults(func=main)
    return p
