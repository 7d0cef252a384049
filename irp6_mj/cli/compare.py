"""``irp6 compare``: every controller on one scenario of the IRp-6 or of any arm
(``--robot``); the comparison table, and on request each run's files, the figures and the
videos."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from irp6_mj.cli.background import in_background
from irp6_mj.cli.common import (
    add_duration_option,
    add_scenario_options,
    phase,
    print_table,
    report_contacts,
    report_divergence,
    scenario_from_args,
    write_run,
)
from irp6_mj.cli.outputs import MARKER, output_folder
from irp6_mj.cli.params import add_params_options, add_robot_option, params_from_args, robot_from_args, robot_toml

SHOWN = ("ctc-pd", "mpc", "hybrid")
"""The controllers of the videos (the paper's three)."""


def check_video_options(width: int, height: int, panels: int = len(SHOWN)) -> None:
    """Check ``--width`` and ``--height`` for the single videos and for the side-by-side
    ``compare.mp4`` (``panels`` times as wide), naming the options the user typed.

    Raises:
        ParameterError: a size outside what H.264 and the framebuffer allow.
    """
    from irp6_mj.errors import ParameterError
    from irp6_mj.visual.mp4 import MAX_FRAME_SIZE, MIN_PANEL_SIZE, check_video_args

    try:
        check_video_args(30.0, width, height, minimum=MIN_PANEL_SIZE)
    except ParameterError as exc:
        raise ParameterError(f"--width {width} --height {height}: {exc}") from None
    if panels * width > MAX_FRAME_SIZE:
        raise ParameterError(f"--width {width} makes the side-by-side compare.mp4 {panels} x {width} = "
                             f"{panels * width} px wide; expected --width <= {MAX_FRAME_SIZE // panels // 2 * 2} "
                             f"(that video is at most {MAX_FRAME_SIZE} px wide)")  # fmt: skip


def main(args: argparse.Namespace) -> int:
    """Run ``irp6 compare`` with parsed ``args``; the exit status (3 if a run diverged).

    Everything is checked before the runs start; the output folder (and ``--video-dir``
    when it is given) is written whole or not at all (:mod:`irp6_mj.cli.outputs`).
    """
    from contextlib import ExitStack

    from irp6_mj.control import CONTROLLERS
    from irp6_mj.io import write_json
    from irp6_mj.simulation.runner import compare

    if args.video_dir is not None and not args.video:
        from irp6_mj.errors import ParameterError

        raise ParameterError(f"--video-dir {args.video_dir!r} goes with --video (no video is rendered without it)")
    if args.video:
        check_video_options(args.width, args.height)
    robot = robot_from_args(args)
    if args.video:
        from irp6_mj.visual.camera import check_visible

        check_visible(robot.plant, f"--robot {robot.source}")  # before the runs, not after them
    params, label = params_from_args(args, robot)
    scenario = scenario_from_args(args, params.Ts, robot)
    with ExitStack() as stack:
        out = stack.enter_context(output_folder(args.out, command="irp6 compare"))
        vdir = None
        if args.video:
            vdir = (out / "videos" if args.video_dir is None
                    else stack.enter_context(output_folder(args.video_dir, "--video-dir", "irp6 compare")))  # fmt: skip
        phase(f"running {', '.join(CONTROLLERS)} on {scenario.name} ({scenario.duration:g} s)")
        results = compare(scenario, params, params_name=label, robot=robot)
        rows = [r.metrics for r in results.values()]
        if args.logs:
            for name, result in results.items():
                write_run(out / name, result, params, robot_toml(args, robot))
        write_json(out / "compare.json", rows)
        caption = f"{scenario.name} ({label})"
        if args.plots and vdir is None:
            phase("writing figures")
            write_figures(results, out, caption)
        if vdir is not None:
            figures = None
            if args.plots:  # on the second core, while the videos render
                phase("writing figures (in a second process)")
                logs = {name: r.log for name, r in results.items()}
                figures = stack.enter_context(in_background(write_log_figures, logs, out, caption))
            phase("rendering videos")
            if args.video_dir is None:  # videos/ in the output: marked as irp6's, so --video-dir may name it later
                vdir.mkdir(exist_ok=True)
                (vdir / MARKER).write_text("irp6 compare\n")
            write_videos(results, vdir, args.width, args.height, robot.plant)
            if figures is not None:
                figures()
    print_table(rows)
    for name, result in results.items():
        report_contacts("compare", name, robot.plant, result.log)
    print(f"wrote {args.out}/compare.json" + (", the logs" if args.logs else "") + (", the figures" if args.plots else "")
          + (f" in {args.out}/" if args.logs or args.plots else "")
          + (f"; the videos in {args.video_dir or args.out + '/videos'}" if args.video else ""))  # fmt: skip
    return max(report_divergence("compare", m) for m in rows)


def write_figures(results: dict[str, Any], out: Path, caption: str) -> None:
    """Each controller's three panels and the comparison figure, as PNG in ``out``."""
    write_log_figures({n: r.log for n, r in results.items()}, out, caption)


def write_log_figures(logs: dict[str, Any], out: Path, caption: str) -> None:
    """:func:`write_figures` of the runs' logs (``{name: RunLog}``, which pickle: a child
    process can draw them)."""
    from irp6_mj.visual.plots import plot_compare, plot_run

    for name, log in logs.items():
        plot_run(log, out / f"{name}.png", title=f"{name} on {caption}")
    plot_compare(logs, out / "compare.png")


def write_videos(results: dict[str, Any], vdir: Path, width: int, height: int, model: Any = None) -> None:
    """One video per controller of :data:`SHOWN` and the side-by-side ``compare.mp4``, of
    ``model`` (the runs' plant; default the IRp-6's ``models/scene.xml``).

    Each controller's frames are drawn once, for its own video and its panel; every
    video uses one camera fitted to the runs of all the controllers in ``results``.
    A run whose links would go below the floor is reported on stderr.
    """
    import numpy as np

    from irp6_mj.model.mjcf import load_model
    from irp6_mj.visual.floor import check_floor
    from irp6_mj.visual.video import clip_times, render_videos, scenario_camera

    model = load_model() if model is None else model
    logs = {n: r.log for n, r in results.items()}
    camera = scenario_camera(model, {n: logs[n] for n in SHOWN}, width=width, height=height)
    times = clip_times(logs, 30)
    for name, log in logs.items():
        check = check_floor(model, np.vstack(log.sample(times)))
        if check is not None and check.through_floor:
            print(
                f"irp6 compare: warning: {name} puts {check.geom} {-check.clearance:.3f} m below the floor "
                f"at t = {times[check.pose_index % len(times)]:.2f} s (the floor is only drawn, the model has no "
                "contact with it: its video shows the link through it)",
                file=sys.stderr,
            )
    render_videos(
        model, {n: logs[n] for n in SHOWN}, {n: vdir / f"{n}.mp4" for n in SHOWN},
        compare_path=vdir / "compare.mp4", width=width, height=height, camera=camera, progress=True,
    )  # fmt: skip


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``irp6 compare`` to the sub-parsers of :func:`irp6_mj.cli.build_parser`."""
    from irp6_mj.simulation.scenarios import scenario_help

    p = subparsers.add_parser("compare", help="run every controller on one scenario and compare",
                              description="Run every controller on one scenario and compare them. Scenarios: "
                              + scenario_help() + ".")  # fmt: skip
    add_robot_option(p)
    add_scenario_options(p)
    add_duration_option(p)
    p.add_argument("--out", default="runs/compare", help="output folder for compare.json, the logs, figures and "
                   "videos, replaced whole (default runs/compare)")  # fmt: skip
    p.add_argument(
        "--logs", action="store_true", help="also write each controller's metrics.json, log.npz and params.toml"
    )
    p.add_argument("--plots", action="store_true", help="write per-controller and comparison figures (PNG)")
    p.add_argument("--video", action="store_true", help="write ctc-pd, mpc, hybrid and side-by-side compare videos")
    p.add_argument("--video-dir", default=None, help="folder for the videos, replaced whole (default: videos/ in "
                   "--out)")  # fmt: skip
    p.add_argument("--width", type=int, default=480, help="width [px] of a video or panel (default 480)")
    p.add_argument("--height", type=int, default=360, help="video height [px] (default 360)")
    add_params_options(p)
    p.set_defaults(func=main)
    return p
