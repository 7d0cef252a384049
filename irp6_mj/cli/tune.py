"""``irp6 tune``: the systematic PD-gain search that writes the tuned set."""

from __future__ import annotations

import argparse
from typing import Any


def main(args: argparse.Namespace) -> int:
    """Run ``irp6 tune`` with parsed ``args``; the exit status."""
    from irp6_mj.cli.common import check_out_file
    from irp6_mj.io import write_json
    from irp6_mj.studies.tuning import tune_all

    out = check_out_file(args.out, suffix=".json")
    record = tune_all(args.scenario, progress=True)
    write_json(out, record)
    print(f"wrote {args.out}")
    return 0


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``irp6 tune`` to the sub-parsers of :func:`irp6_mj.cli.build_parser`."""
    from irp6_mj.control.sets import TUNED_JSON
    from irp6_mj.simulation.scenarios import SCENARIOS

    p = subparsers.add_parser("tune", help="systematic PD-gain search (the paper's criterion); writes the tuned set",
                              description="Search the PD gains of CTC-PD and the hybrid (closest tracking without "
                              "overshoot). By default this replaces the package's tuned set (--params tuned); give "
                              "--out to keep it.")  # fmt: skip
    p.add_argument(
        "--scenario", default="paper", choices=sorted(SCENARIOS), help="scenario searched on (default paper)"
    )
    p.add_argument("--out", default=str(TUNED_JSON), help=f"output JSON (default {TUNED_JSON.name} in the package)")
    p.set_defaults(func=main)
    return p
