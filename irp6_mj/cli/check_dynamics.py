"""``irp6 check-dynamics``: MuJoCo's M, N, G, F against the analytic Newton-Euler; with
``--robot``, any arm's M, N, G against the Newton-Euler from its own frames and inertias."""

from __future__ import annotations

import argparse
from typing import Any


def _robot(args: argparse.Namespace) -> int:
    from irp6_mj.cli.common import check_out_file
    from irp6_mj.model.arm import torque_arm, write_model
    from irp6_mj.model.arm_check import cross_check_arm
    from irp6_mj.model.arm_options import load_robot_options, robot_options
    from irp6_mj.model.robot import resolve_robot

    path = resolve_robot(args.robot)  # samples and seed were checked by main, before any model is read
    options = load_robot_options(args.params_file) if args.params_file else robot_options(None)
    out = check_out_file(args.write_model, "--write-model", suffix=".xml") if args.write_model else None
    arm = torque_arm(path, options)
    print(f"{args.robot}: {arm.n} joints, torque-driven; held at the start pose: {', '.join(arm.held) or 'none'}")
    w = max(len("joint"), *map(len, arm.joint_names)) + 2
    print(f"{'joint':<{w}}{'kind':<7}{'limit':>9}  {'range':<22}limit from")
    for i, name in enumerate(arm.joint_names):
        rng = f"[{arm.lower[i]:.4g}, {arm.upper[i]:.4g}]" if arm.lower[i] > -float("inf") else "none"
        print(f"{name:<{w}}{arm.kinds[i]:<7}{arm.torque_limit[i]:>9.4g}  {rng:<22}{arm.torque_limit_source[i]}")
    rows = cross_check_arm(arm, samples=args.samples, seed=args.seed)
    if out is not None:
        write_model(arm, out)
        print(f"wrote the torque-driven model to {out}")
    return _report(rows, "MuJoCo (mj_fullM, qfrc_bias) vs Newton-Euler from the model's frames and inertias", args)


def _report(rows: list[Any], title: str, args: argparse.Namespace) -> int:
    from irp6_mj.model.check import ABS_TOL, REL_TOL

    print(f"{title}, {args.samples} states, seed {args.seed}")
    print(f"{'term':<6}{'max abs diff':>16}{'max rel diff':>16}  verdict")
    for r in rows:
        print(f"{r.term:<6}{r.max_abs:>16.3e}{r.max_rel:>16.3e}  {'ok' if r.ok else 'DISAGREE'}")
    ok = all(r.ok for r in rows)
    print(f"{'agree' if ok else 'DISAGREE'} to {REL_TOL:g} relative ({ABS_TOL:g} absolute near zero)")
    return 0 if ok else 1


def main(args: argparse.Namespace) -> int:
    """Run ``irp6 check-dynamics`` with parsed ``args``; the exit status."""
    from irp6_mj.errors import ParameterError
    from irp6_mj.model.check import check_sampling

    check_sampling(args.samples, args.seed)  # before any model is read
    if args.robot is not None:
        if args.model is not None:
            raise ParameterError("--model and --robot name two models; expected one of them")
        return _robot(args)
    if args.write_model or args.params_file:
        raise ParameterError("--write-model and --params-file go with --robot; expected --robot FILE|menagerie:NAME")
    from irp6_mj.io import check_input_file
    from irp6_mj.model.check import cross_check

    if args.model is not None:  # a FIFO or a device would hang MuJoCo's reader
        check_input_file(args.model, "--model", 64 * 1024 * 1024, "an MJCF file")
    rows = cross_check(samples=args.samples, seed=args.seed, model_path=args.model)
    return _report(rows, "MuJoCo (mj_fullM, qfrc_bias, qfrc_passive) vs analytic Newton-Euler", args)


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``irp6 check-dynamics`` to the sub-parsers of :func:`irp6_mj.cli.build_parser`."""
    p = subparsers.add_parser("check-dynamics", help="cross-check MuJoCo's M, N, G, F against analytic Newton-Euler",
                              description="Evaluate M, N, G, F at random states from MuJoCo (mj_fullM, qfrc_bias, "
                              "qfrc_passive) and from the analytic Newton-Euler model; exit 0 only when every "
                              "term agrees to 1e-9. With --robot, convert that arm to torque motors and compare "
                              "M, N, G with a Newton-Euler built from its own body frames and inertias.")  # fmt: skip
    p.add_argument("--samples", type=int, default=200, help="random states (default 200)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--model", help="MJCF file of the IRp-6 (default models/scene.xml)")
    p.add_argument(
        "--robot",
        metavar="FILE|menagerie:NAME",
        help="any arm: an MJCF file or menagerie:NAME[/ENTRY] (docs/your-own-arm.md)",
    )
    p.add_argument("--params-file", help="TOML file whose [robot] table completes the model (torque_limit, "
                   "torque_rate_limit, joints, start); with --robot")  # fmt: skip
    p.add_argument("--write-model", metavar="PATH", help="write the torque-driven model (MJCF, .xml); with --robot")
    p.set_defaults(func=main)
    return p
