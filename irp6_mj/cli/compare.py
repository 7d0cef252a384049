"""``irp6 compare``: every controller on one scenario; the comparison table, and on request
each run's files, the figures and the videos."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from irp6_mj.cli.common import (
    add_duration_option,
    check_out_dir,
    phase,
    print_table,
    removed_on_failure,
    report_divergence,
    scenario_from_args,
    write_run,
)
from irp6_mj.cli.params import add_params_options, params_from_args

SHOWN = ("ctc-pd", "mpc", "hybrid")
"""The controllers of the videos (the paper's three)."""


def main(args: argparse.Namespace) -> int:
    """Run ``irp6 compare`` with parsed ``args``; the exit status (3 if a run diverged)."""
    from irp6_mj.control import CONTROLLERS
    from irp6_mj.io import write_json
    from irp6_mj.simulation.runner import compare

    out = check_out_dir(args.out)
    vdir = check_out_dir(args.video_dir, "--video-dir") if args.video else None
    if args.video:
        from irp6_mj.visual.mp4 import check_video_args

        check_video_args(30.0, args.width, args.height)
    params, label = params_from_args(args)
    scenario = scenario_from_args(args)
    written = [out / "compare.json"]
    if args.logs:
        written += [out / c / f for c in CONTROLLERS for f in ("metrics.json", "log.npz", "params.toml")]
    if args.plots:
        written += [out / f"{c}.png" for c in CONTROLLERS] + [out / "compare.png"]
    if vdir is not None:
        written += [vdir / f"{c}.mp4" for c in SHOWN] + [vdir / "compare.mp4"]
    phase(f"running {', '.join(CONTROLLERS)} on {scenario.name} ({scenario.duration:g} s)")
    results = compare(scenario, params, params_name=label)
    rows = [r.metrics for r in results.values()]
    folders = (out, *(out / c for c in CONTROLLERS), *((vdir,) if vdir is not None else ()))
    with removed_on_failure(*written, folders=folders):
        if args.logs:
            for name, result in results.items():
                write_run(out / name, result, params)
        write_json(out / "compare.json", rows)
        print_table(rows)
        print(f"wrote {out / 'compare.json'}")
        if args.plots:
            phase("writing figures")
            write_figures(results, out, f"{args.scenario} ({label})")
            print(f"wrote figures to {out}")
        if vdir is not None:
            phase(f"rendering videos into {vdir}")
            write_videos(results, vdir, args.width, args.height)
            print(f"wrote videos to {vdir}")
    return max(report_divergence("compare", m) for m in rows)


def write_figures(results: dict[str, Any], out: Path, caption: str) -> None:
    """Each controller's three panels and the comparison figure, as PNG in ``out``."""
    from irp6_mj.visual.plots import plot_compare, plot_run

    for name, r in results.items():
        plot_run(r.log, out / f"{name}.png", title=f"{name} on {caption}")
    plot_compare({n: r.log for n, r in results.items()}, out / "compare.png")


def write_videos(results: dict[str, Any], vdir: Path, width: int, height: int) -> None:
    """One video per controller of :data:`SHOWN` and the side-by-side ``compare.mp4``.

    Each controller's frames are drawn once, for its own video and its panel; every
    video uses one camera fitted to the runs of all the controllers in ``results``.
    A run whose links would go below the floor is reported on stderr.
    """
    import numpy as np

    from irp6_mj.model.mjcf import load_model
    from irp6_mj.visual.floor import check_floor
    from irp6_mj.visual.video import clip_times, render_videos, scenario_camera

    model = load_model()
    logs = {n: r.log for n, r in results.items()}
    camera = scenario_camera(model, {n: logs[n] for n in SHOWN}, width=width, height=height)
    times = clip_times(logs, 30)
    for name, log in logs.items():
        check = check_floor(model, np.vstack(log.sample(times)))
        if check is not None and check.through_floor:
            print(
                f"irp6 compare: warning: {name} puts {check.geom} {-check.clearance:.3f} m below the floor "
                f"at t = {times[check.pose_index % len(times)]:.2f} s",
                file=sys.stderr,
            )
    render_videos(
        model, {n: logs[n] for n in SHOWN}, {n: vdir / f"{n}.mp4" for n in SHOWN},
        compare_path=vdir / "compare.mp4", width=width, height=height, camera=camera, progress=True,
    )  # fmt: skip


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``irp6 compare`` to the sub-parsers of :func:`irp6_mj.cli.build_parser`."""
    from irp6_mj.simulation.scenarios import SCENARIOS, scenario_help

    p = subparsers.add_parser("compare", help="run every controller on one scenario and compare",
                              description="Run every controller on one scenario and compare them. Scenarios: "
                              + scenario_help() + ".")  # fmt: skip
    p.add_argument("--scenario", default="paper", choices=sorted(SCENARIOS), help="scenario (default paper)")
    add_duration_option(p)
    p.add_argument("--out", default="runs/compare", help="output folder for compare.json (default runs/compare)")
    p.add_argument(
        "--logs", action="store_true", help="also write each controller's metrics.json, log.npz and params.toml"
    )
    p.add_argument("--plots", action="store_true", help="write per-controller and comparison figures (PNG)")
    p.add_argument("--video", action="store_true", help="write ctc-pd, mpc, hybrid and side-by-side compare videos")
    p.add_argument("--video-dir", default="videos", help="folder for the videos (default videos/)")
    p.add_argument("--width", type=int, default=480, help="width [px] of a video or panel (default 480)")
    p.add_argument("--height", type=int, default=360, help="video height [px] (default 360)")
    add_params_options(p)
    p.set_defaults(func=main)
    return p
