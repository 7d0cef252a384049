"""``irp6 run``: one controller on one scenario."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from irp6_mj.cli.common import print_table, write_run
from irp6_mj.cli.params import add_params_options, params_from_args


def main(args: argparse.Namespace) -> int:
    """Run ``irp6 run`` with parsed ``args``; the exit status."""
    from irp6_mj.simulation.runner import run

    params, label = params_from_args(args)
    result = run(args.controller, args.scenario, params, params_name=label)
    out = Path(args.out)
    write_run(out, result)
    if args.plots:
        from irp6_mj.visual.plots import plot_run

        plot_run(result.log, out / f"{args.controller}.png", title=f"{args.controller} on {args.scenario}")
    print_table([result.metrics])
    print(f"wrote {out / 'metrics.json'} and {out / 'log.npz'}")
    return 0


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``irp6 run`` to the sub-parsers of :func:`irp6_mj.cli.build_parser`."""
    from irp6_mj.control import CONTROLLERS
    from irp6_mj.simulation.scenarios import SCENARIOS

    p = subparsers.add_parser("run", help="run one controller on one scenario")
    p.add_argument("--controller", required=True, choices=CONTROLLERS)
    p.add_argument("--scenario", default="paper", choices=sorted(SCENARIOS))
    p.add_argument("--out", required=True, help="output folder for metrics.json and log.npz")
    p.add_argument("--plots", action="store_true", help="also write the paper's three panels as PNG")
    add_params_options(p)
    p.set_defaults(func=main)
    return p
