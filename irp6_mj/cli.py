"""The ``irp6`` command line. Bad input prints one line and exits with status 2."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from irp6_mj.cli_params import add_params_options, params_from_args
from irp6_mj.errors import Irp6Error, ParameterError

EXIT_BAD_INPUT = 2


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, exit 2, no usage dump
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message}\n")


# ---------------------------------------------------------------- sub-commands
def _cmd_check_dynamics(args: argparse.Namespace) -> int:
    from irp6_mj.check import ABS_TOL, REL_TOL, cross_check

    rows = cross_check(samples=args.samples, seed=args.seed, model_path=args.model)
    print(
        f"MuJoCo (mj_fullM, qfrc_bias, qfrc_passive) vs analytic Newton-Euler, {args.samples} states, seed {args.seed}"
    )
    print(f"{'term':<6}{'max abs diff':>16}{'max rel diff':>16}  verdict")
    for r in rows:
        print(f"{r.term:<6}{r.max_abs:>16.3e}{r.max_rel:>16.3e}  {'ok' if r.ok else 'DISAGREE'}")
    ok = all(r.ok for r in rows)
    print(f"{'agree' if ok else 'DISAGREE'} to {REL_TOL:g} relative ({ABS_TOL:g} absolute near zero)")
    return 0 if ok else 1


def _cmd_equilibria(args: argparse.Namespace) -> int:
    from irp6_mj.equilibria import zero_torque_equilibria

    for e in zero_torque_equilibria():
        q = ", ".join(f"{v / 3.141592653589793:+.3f}pi" for v in e.q)
        print(f"q = [{q}]  free joints {[j + 1 for j in e.free]}  {'stable' if e.stable else 'unstable'}")
    return 0


def _print_table(rows: list[dict[str, Any]]) -> None:
    from irp6_mj.report import comparison_table

    print(comparison_table(rows))


def _write_run(out: Path, result: Any) -> None:
    from irp6_mj.io import write_json

    out.mkdir(parents=True, exist_ok=True)
    result.log.save(str(out / "log.npz"))
    write_json(out / "metrics.json", result.metrics)


def _cmd_run(args: argparse.Namespace) -> int:
    from irp6_mj.runner import run

    params, label = params_from_args(args)
    result = run(args.controller, args.scenario, params, params_name=label)
    out = Path(args.out)
    _write_run(out, result)
    if args.plots:
        from irp6_mj.plots import plot_run

        plot_run(result.log, out / f"{args.controller}.png", title=f"{args.controller} on {args.scenario}")
    _print_table([result.metrics])
    print(f"wrote {out / 'metrics.json'} and {out / 'log.npz'}")
    return 0


def _cmd_compare(args: argparse.Namespace) -> int:
    from irp6_mj.io import write_json
    from irp6_mj.runner import compare

    params, label = params_from_args(args)
    out = Path(args.out)
    results = compare(args.scenario, params, params_name=label)
    if args.logs:
        for name, result in results.items():
            _write_run(out / name, result)
    rows = [r.metrics for r in results.values()]
    write_json(out / "compare.json", rows)
    _print_table(rows)
    print(f"wrote {out / 'compare.json'}")
    if args.plots:
        from irp6_mj.plots import plot_compare, plot_run

        for name, r in results.items():
            plot_run(r.log, out / f"{name}.png", title=f"{name} on {args.scenario} ({label})")
        plot_compare({n: r.log for n, r in results.items()}, out / "compare.png")
        print(f"wrote figures to {out}")
    if args.video:
        from irp6_mj.model import load_model
        from irp6_mj.video import render_compare, render_run

        model = load_model()
        vdir = Path(args.video_dir)
        shown = ("ctc-pd", "mpc", "hybrid")
        for name in shown:
            render_run(model, results[name].log, vdir / f"{name}.mp4", label=name, width=args.width, height=args.height)
        render_compare(
            model, {n: results[n].log for n in shown}, vdir / "compare.mp4", width=args.width, height=args.height
        )
        print(f"wrote videos to {vdir}")
    return 0


def _cmd_render(args: argparse.Namespace) -> int:
    from irp6_mj.model import load_model
    from irp6_mj.runner import run
    from irp6_mj.video import render_run

    if not str(args.out).endswith(".mp4"):
        raise ParameterError(f"--out must name an .mp4 file, got {args.out!r}")
    params, label = params_from_args(args)
    result = run(args.controller, args.scenario, params, params_name=label)
    info = render_run(load_model(), result.log, Path(args.out), label=args.controller, fps=args.fps,
                      width=args.width, height=args.height)  # fmt: skip
    print(f"wrote {info.path}: {info.n_frames} frames, {info.width}x{info.height}, {info.size_bytes / 1e6:.2f} MB")
    return 0


def _cmd_report(args: argparse.Namespace) -> int:
    from irp6_mj.report import write_reproduction

    path = write_reproduction(Path(args.out), Path(args.runs))
    print(f"wrote {path} and {args.runs}/<scenario>-<params>/compare.json")
    return 0


def _cmd_beyond(args: argparse.Namespace) -> int:
    from irp6_mj.beyond import beyond_markdown, plot_pressure, run_beyond
    from irp6_mj.io import write_json, write_text

    out = Path(args.out)
    data = run_beyond(quick=args.quick)
    plot_pressure(data, out / "beyond.png")
    write_text(out / "beyond.md", "\n".join(beyond_markdown(data, "beyond.png")) + "\n")
    write_json(out / "beyond.json", data)
    print(f"wrote {out / 'beyond.json'}, {out / 'beyond.md'} and {out / 'beyond.png'}")
    return 0


def _cmd_tune(args: argparse.Namespace) -> int:
    from irp6_mj.io import write_json
    from irp6_mj.tuning import tune_all

    record = tune_all(args.scenario, progress=True)
    write_json(Path(args.out), record)
    print(f"wrote {args.out}")
    return 0


# ---------------------------------------------------------------- parser
def build_parser() -> argparse.ArgumentParser:
    from irp6_mj.controllers import CONTROLLERS
    from irp6_mj.scenarios import SCENARIOS

    parser = _Parser(prog="irp6", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    p = sub.add_parser("check-dynamics", help="cross-check MuJoCo's M, N, G, F against analytic Newton-Euler")
    p.add_argument("--samples", type=int, default=200, help="random states (default 200)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--model", help="MJCF file (default models/scene.xml)")
    p.set_defaults(func=_cmd_check_dynamics)

    p = sub.add_parser("equilibria", help="list the model's zero-torque equilibria")
    p.set_defaults(func=_cmd_equilibria)

    p = sub.add_parser("run", help="run one controller on one scenario")
    p.add_argument("--controller", required=True, choices=CONTROLLERS)
    p.add_argument("--scenario", default="paper", choices=sorted(SCENARIOS))
    p.add_argument("--out", required=True, help="output folder for metrics.json and log.npz")
    p.add_argument("--plots", action="store_true", help="also write the paper's three panels as PNG")
    add_params_options(p)
    p.set_defaults(func=_cmd_run)

    p = sub.add_parser("compare", help="run every controller on one scenario and compare")
    p.add_argument("--scenario", default="paper", choices=sorted(SCENARIOS))
    p.add_argument("--out", default="runs/compare", help="output folder for compare.json (default runs/compare)")
    p.add_argument("--logs", action="store_true", help="also write each controller's metrics.json and log.npz")
    p.add_argument("--plots", action="store_true", help="write per-controller and comparison figures (PNG)")
    p.add_argument("--video", action="store_true", help="write ctc-pd, mpc, hybrid and side-by-side compare videos")
    p.add_argument("--video-dir", default="videos", help="folder for the videos (default videos/)")
    p.add_argument("--width", type=int, default=640, help="video width [px]")
    p.add_argument("--height", type=int, default=480, help="video height [px]")
    add_params_options(p)
    p.set_defaults(func=_cmd_compare)

    p = sub.add_parser("render", help="run one controller and render the run as an mp4 video")
    p.add_argument("--controller", required=True, choices=CONTROLLERS)
    p.add_argument("--scenario", default="paper", choices=sorted(SCENARIOS))
    p.add_argument("--out", required=True, help="output .mp4 file")
    p.add_argument("--fps", type=float, default=30.0, help="frames per second of simulated time (default 30)")
    p.add_argument("--width", type=int, default=640, help="frame width [px] (default 640)")
    p.add_argument("--height", type=int, default=480, help="frame height [px] (default 480)")
    add_params_options(p)
    p.set_defaults(func=_cmd_render)

    from irp6_mj.bench import add_bench_command
    from irp6_mj.leaderboard import add_leaderboard_command
    from irp6_mj.robustness import add_robustness_command
    from irp6_mj.viewer import add_view_command

    add_view_command(sub)
    add_robustness_command(sub)
    add_leaderboard_command(sub)
    add_bench_command(sub)

    p = sub.add_parser("beyond", help="the MPC's linearisations and soft limits against tracking pressure")
    p.add_argument("--out", default="runs/beyond", help="output folder (default runs/beyond)")
    p.add_argument("--quick", action="store_true", help="two T_ref values and no robustness study (a smoke test)")
    p.set_defaults(func=_cmd_beyond)

    p = sub.add_parser("report", help="regenerate REPRODUCTION.md from fresh runs of both scenarios")
    p.add_argument("--out", default="REPRODUCTION.md", help="report file (default REPRODUCTION.md)")
    p.add_argument("--runs", default="runs", help="folder for the compare.json of each run (default runs/)")
    p.set_defaults(func=_cmd_report)

    from irp6_mj.tuning import TUNED_JSON

    p = sub.add_parser("tune", help="systematic PD-gain search (the paper's criterion); writes the tuned set")
    p.add_argument("--scenario", default="paper", choices=sorted(SCENARIOS))
    p.add_argument("--out", default=str(TUNED_JSON), help=f"output JSON (default {TUNED_JSON.name} in the package)")
    p.set_defaults(func=_cmd_tune)

    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``irp6`` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except Irp6Error as exc:
        print(f"irp6 {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("irp6: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
