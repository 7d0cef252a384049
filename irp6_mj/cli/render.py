"""``irp6 render``: one controller's run as an mp4 video (every option checked before the
run; exit 3 if the run diverged, the video then shows it up to the divergence)."""

from __future__ import annotations

import argparse
from typing import Any

from irp6_mj.cli.common import add_duration_option, report_divergence, scenario_from_args
from irp6_mj.cli.params import add_params_options, params_from_args


def main(args: argparse.Namespace) -> int:
    """Run ``irp6 render`` with parsed ``args``; the exit status."""
    from irp6_mj.cli.outputs import output_file
    from irp6_mj.model.mjcf import load_model
    from irp6_mj.simulation.runner import run
    from irp6_mj.visual.mp4 import MIN_PANEL_SIZE, check_video_args
    from irp6_mj.visual.video import render_run

    check_video_args(args.fps, args.width, args.height, minimum=MIN_PANEL_SIZE)
    params, label = params_from_args(args)
    scenario = scenario_from_args(args)
    with output_file(args.out, suffix=".mp4") as tmp:  # the video appears whole under --out, or not at all
        result = run(args.controller, scenario, params, params_name=label)
        info = render_run(load_model(), result.log, tmp, label=args.controller, fps=args.fps,
                          width=args.width, height=args.height, progress=True)  # fmt: skip
    print(f"wrote {args.out}: {info.n_frames} frames, {info.width}x{info.height}, {info.size_bytes / 1e6:.2f} MB")
    return report_divergence("render", result.metrics)


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``irp6 render`` to the sub-parsers of :func:`irp6_mj.cli.build_parser`."""
    from irp6_mj.control import CONTROLLERS
    from irp6_mj.simulation.scenarios import SCENARIOS, scenario_help

    p = subparsers.add_parser("render", help="run one controller and render the run as an mp4 video",
                              description="Run one controller and render the run as an H.264 mp4 video. "
                              "Scenarios: " + scenario_help() + ".")  # fmt: skip
    p.add_argument("--controller", required=True, choices=CONTROLLERS)
    p.add_argument("--scenario", default="paper", choices=sorted(SCENARIOS), help="scenario (default paper)")
    add_duration_option(p)
    p.add_argument("--out", required=True, help="output .mp4 file")
    p.add_argument("--fps", type=float, default=30.0, help="frames per second of simulated time (default 30)")
    p.add_argument("--width", type=int, default=480, help="frame width [px] (default 480)")
    p.add_argument("--height", type=int, default=360, help="frame height [px] (default 360)")
    add_params_options(p)
    p.set_defaults(func=main)
    return p
