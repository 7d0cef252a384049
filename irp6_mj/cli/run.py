"""``irp6 run``: one controller on one scenario of the IRp-6 or of any arm (``--robot``):
``metrics.json``, ``log.npz`` and the resolved ``params.toml`` in ``--out`` (written whole or
not at all); exit 3 if the run diverged."""

from __future__ import annotations

import argparse
from typing import Any

from irp6_mj.cli.common import (
    add_duration_option,
    add_scenario_options,
    print_table,
    report_contacts,
    report_divergence,
    report_fallbacks,
    scenario_from_args,
    write_run,
)
from irp6_mj.cli.outputs import output_folder
from irp6_mj.cli.params import add_params_options, add_robot_option, params_from_args, robot_from_args, robot_toml


def main(args: argparse.Namespace) -> int:
    """Run ``irp6 run`` with parsed ``args``; the exit status."""
    from irp6_mj.simulation.runner import run

    robot = robot_from_args(args)
    params, label = params_from_args(args, robot)
    scenario = scenario_from_args(args, params.Ts, robot)
    with output_folder(args.out, command="irp6 run") as tmp:
        result = run(args.controller, scenario, params, robot=robot, params_name=label)
        write_run(tmp, result, params, robot_toml(args, robot))
        if args.plots:
            from irp6_mj.visual.plots import plot_run

            plot_run(result.log, tmp / f"{args.controller}.png", title=f"{args.controller} on {scenario.name}")
    print_table([result.metrics])
    print(f"wrote {args.out}/: metrics.json, log.npz, params.toml" + (f", {args.controller}.png" if args.plots else ""))
    report_fallbacks("run", result.metrics, len(result.log.compute_time))
    report_contacts("run", args.controller, robot.plant, result.log)
    return report_divergence("run", result.metrics)


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``irp6 run`` to the sub-parsers of :func:`irp6_mj.cli.build_parser`."""
    from irp6_mj.control import CONTROLLERS
    from irp6_mj.simulation.scenarios import scenario_help

    p = subparsers.add_parser("run", help="run one controller on one scenario",
                              description="Run one controller on one scenario. Scenarios: " + scenario_help() + ".")  # fmt: skip
    p.add_argument("--controller", required=True, choices=CONTROLLERS)
    add_robot_option(p)
    add_scenario_options(p)
    add_duration_option(p)
    p.add_argument("--out", default="runs/run", help="output folder for metrics.json, log.npz and params.toml, "
                   "replaced whole (default runs/run)")  # fmt: skip
    p.add_argument("--plots", action="store_true", help="also write the paper's three panels as PNG")
    add_params_options(p)
    p.set_defaults(func=main)
    return p
