"""``irp6 equilibria``: the model's zero-torque equilibria."""

from __future__ import annotations

import argparse
from typing import Any


def main(args: argparse.Namespace) -> int:
    """Run ``irp6 equilibria`` with parsed ``args``; the exit status."""
    from irp6_mj.model.equilibria import zero_torque_equilibria

    for e in zero_torque_equilibria():
        q = ", ".join(f"{v / 3.141592653589793:+.3f}pi" for v in e.q)
        print(f"q = [{q}]  free joints {[j + 1 for j in e.free]}  {'stable' if e.stable else 'unstable'}")
    return 0


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``irp6 equilibria`` to the sub-parsers of :func:`irp6_mj.cli.build_parser`."""
    p = subparsers.add_parser("equilibria", help="list the model's zero-torque equilibria",
                              description="The poses where gravity needs no torque, with their stability.")  # fmt: skip
    p.set_defaults(func=main)
    return p
