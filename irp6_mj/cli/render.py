"""``irp6 render``: one controller's run as an mp4 video, on the IRp-6 or any arm
(``--robot``); every option (the arm, its parameters and scenario included) checked before
the run; exit 3 if the run diverged, the video then shows it up to the divergence."""

from __future__ import annotations

import argparse
from typing import Any

from irp6_mj.cli.common import add_duration_option, add_scenario_options, report_divergence, scenario_from_args
from irp6_mj.cli.params import add_params_options, add_robot_option, params_from_args, robot_from_args


def main(args: argparse.Namespace) -> int:
    """Run ``irp6 render`` with parsed ``args``; the exit status."""
    from irp6_mj.cli.outputs import output_file
    from irp6_mj.simulation.runner import run
    from irp6_mj.visual.mp4 import MIN_PANEL_SIZE, check_video_args
    from irp6_mj.visual.video import render_run

    check_video_args(args.fps, args.width, args.height, minimum=MIN_PANEL_SIZE)
    robot = robot_from_args(args)
    from irp6_mj.visual.camera import check_visible

    check_visible(robot.plant, f"--robot {robot.source}")
    params, label = params_from_args(args, robot)
    scenario = scenario_from_args(args, params.Ts, robot)
    with output_file(args.out, suffix=".mp4") as tmp:  # the video appears whole under --out, or not at all
        result = run(args.controller, scenario, params, robot=robot, params_name=label)
        info = render_run(robot.plant, result.log, tmp, label=args.controller, fps=args.fps,
                          width=args.width, height=args.height, progress=True)  # fmt: skip
    print(f"wrote {args.out}: {info.n_frames} frames, {info.width}x{info.height}, {info.size_bytes / 1e6:.2f} MB")
    return report_divergence("render", result.metrics)


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``irp6 render`` to the sub-parsers of :func:`irp6_mj.cli.build_parser`."""
    from irp6_mj.control import CONTROLLERS
    from irp6_mj.simulation.scenarios import scenario_help

    p = subparsers.add_parser("render", help="run one controller and render the run as an mp4 video",
                              description="Run one controller and render the run as an H.264 mp4 video: the arm "
                              "(the IRp-6, or --robot), the desired pose as a ghost, links of joints beyond their "
                              "range in red, one gauge per joint. Scenarios: " + scenario_help() + ".")  # fmt: skip
    p.add_argument("--controller", required=True, choices=CONTROLLERS)
    add_robot_option(p)
    add_scenario_options(p)
    add_duration_option(p)
    p.add_argument("--out", required=True, help="output .mp4 file")
    p.add_argument("--fps", type=float, default=30.0, help="frames per second of simulated time (default 30)")
    p.add_argument("--width", type=int, default=480, help="frame width [px] (default 480)")
    p.add_argument("--height", type=int, default=360, help="frame height [px] (default 360)")
    add_params_options(p)
    p.set_defaults(func=main)
    return p
