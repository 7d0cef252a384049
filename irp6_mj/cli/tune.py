"""``irp6 tune``: the systematic PD-gain search that writes a tuned set."""

from __future__ import annotations

import argparse
from typing import Any


def main(args: argparse.Namespace) -> int:
    """Run ``irp6 tune`` with parsed ``args``; the exit status."""
    from irp6_mj.cli.outputs import output_file
    from irp6_mj.io import write_json
    from irp6_mj.studies.tuning import tune_all

    with output_file(args.out, suffix=".json") as tmp:
        record = tune_all(args.scenario, progress=True)
        write_json(tmp, record)
    print(f"wrote {args.out}")
    return 0


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``irp6 tune`` to the sub-parsers of :func:`irp6_mj.cli.build_parser`."""
    from irp6_mj.simulation.scenarios import SCENARIOS

    p = subparsers.add_parser("tune", help="systematic PD-gain search (the paper's criterion); writes a tuned set",
                              description="Search the PD gains of CTC-PD and the hybrid (closest tracking without "
                              "overshoot) and write them as JSON. The package's own tuned set (--params tuned) is "
                              "replaced only by scripts/regenerate.py --tune.")  # fmt: skip
    p.add_argument(
        "--scenario", default="paper", choices=sorted(SCENARIOS), help="scenario searched on (default paper)"
    )
    p.add_argument("--out", default="runs/tune/tuned.json", help="output JSON (default runs/tune/tuned.json)")
    p.set_defaults(func=main)
    return p
