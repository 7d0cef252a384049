"""``irp6 view``: MuJoCo's interactive viewer with a controller stepping in real time.

Bad parameters are refused first, then a missing display (exit status 2), before
anything is built."""

from __future__ import annotations

import argparse
from typing import Any

from irp6_mj.cli.params import add_params_options, params_from_args
from irp6_mj.simulation.stepping import Simulation
from irp6_mj.visual.viewer import DisplayUnavailable, display_problem, run_viewer


def main(args: argparse.Namespace) -> int:
    """Run ``irp6 view`` with parsed ``args``; the exit status."""
    params = params_from_args(args)[0]  # bad parameters first, whatever the display
    problem = display_problem()  # say so before building anything
    if problem:
        raise DisplayUnavailable(f"cannot open the MuJoCo viewer: {problem} (run it on a desktop session)")
    sim = Simulation.from_scenario(args.scenario, args.controller, params, duration=args.duration)
    run_viewer(sim, speed=args.speed, repeat=args.repeat, hold=args.hold, ghost=not args.no_ghost)
    return 0


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``irp6 view`` to the sub-parsers of :func:`irp6_mj.cli.build_parser`."""
    from irp6_mj.control import CONTROLLERS
    from irp6_mj.simulation.scenarios import SCENARIOS

    p = subparsers.add_parser(
        "view",
        help="open MuJoCo's interactive viewer and run a controller in real time (needs a display)",
        description="Open MuJoCo's interactive viewer and step a controller in real time, with what the videos "
        "show: a translucent ghost of the desired pose, links beyond their range in red, the header and per-joint "
        "gauges. Space pauses and resumes, the right arrow steps one frame while paused; the viewer closes when the "
        "run ends unless --hold. Exits with status 2 where no display is available.",
    )
    p.add_argument("--controller", default="ctc-pd", choices=CONTROLLERS, help="controller (default ctc-pd)")
    p.add_argument("--scenario", default="paper", choices=sorted(SCENARIOS), help="scenario (default paper)")
    p.add_argument("--duration", type=float, default=None, help="simulated time [s] (default: the scenario's)")
    p.add_argument("--speed", type=float, default=1.0, help="simulated seconds per wall-clock second (default 1)")
    p.add_argument("--repeat", action="store_true", help="start again at the end")
    p.add_argument("--hold", action="store_true", help="hold the final pose until the window is closed")
    p.add_argument("--no-ghost", action="store_true", help="do not draw the desired pose")
    add_params_options(p)
    p.set_defaults(func=main)
    return p
