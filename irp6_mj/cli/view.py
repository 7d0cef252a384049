"""``irp6 view``: MuJoCo's interactive viewer with a controller stepping in real time, on
the IRp-6 or any arm (``--robot``).

Bad input (the arm, its parameters, the scenario) is refused first, then a missing display
(exit status 2), before anything is built."""

from __future__ import annotations

import argparse
from typing import Any

from irp6_mj.cli.common import add_scenario_options, scenario_from_args
from irp6_mj.cli.params import add_params_options, add_robot_option, params_from_args, robot_from_args
from irp6_mj.simulation.stepping import Simulation
from irp6_mj.visual.viewer import run_viewer
from irp6_mj.visual.viewer_window import DisplayUnavailable, display_problem


def main(args: argparse.Namespace) -> int:
    """Run ``irp6 view`` with parsed ``args``; the exit status."""
    robot = robot_from_args(args)  # bad input first, whatever the display
    params = params_from_args(args, robot)[0]
    scenario = scenario_from_args(args, params.Ts, robot)
    problem = display_problem()  # say so before building anything
    if problem:
        raise DisplayUnavailable(f"cannot open the MuJoCo viewer: {problem} (run it on a desktop session)")
    sim = Simulation.from_scenario(scenario, args.controller, params, robot=robot)
    run_viewer(sim, speed=args.speed, repeat=args.repeat, hold=args.hold, ghost=not args.no_ghost)
    return 0


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``irp6 view`` to the sub-parsers of :func:`irp6_mj.cli.build_parser`."""
    from irp6_mj.cli.common import add_duration_option
    from irp6_mj.control import CONTROLLERS

    p = subparsers.add_parser(
        "view",
        help="open MuJoCo's interactive viewer and run a controller in real time (needs a display)",
        description="Open MuJoCo's interactive viewer and step a controller in real time, with what the videos "
        "show: a translucent ghost of the desired pose, links beyond their range in red, the header and per-joint "
        "gauges. Space pauses and resumes, the right arrow steps one frame while paused; the viewer closes when the "
        "run ends unless --hold. Exits with status 2 where no display is available.",
    )
    p.add_argument("--controller", default="ctc-pd", choices=CONTROLLERS, help="controller (default ctc-pd)")
    add_robot_option(p)
    add_scenario_options(p)
    add_duration_option(p)
    p.add_argument("--speed", type=float, default=1.0, help="simulated seconds per wall-clock second (default 1)")
    p.add_argument("--repeat", action="store_true", help="start again at the end")
    p.add_argument("--hold", action="store_true", help="hold the final pose until the window is closed")
    p.add_argument("--no-ghost", action="store_true", help="do not draw the desired pose")
    add_params_options(p)
    p.set_defaults(func=main)
    return p
