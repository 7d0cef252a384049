"""``irp6 check-dynamics``: MuJoCo's M, N, G, F against the analytic Newton-Euler."""

from __future__ import annotations

import argparse
from typing import Any


def main(args: argparse.Namespace) -> int:
    """Run ``irp6 check-dynamics`` with parsed ``args``; the exit status."""
    from irp6_mj.io import check_input_file
    from irp6_mj.model.check import ABS_TOL, REL_TOL, cross_check

    if args.model is not None:  # a FIFO or a device would hang MuJoCo's reader
        check_input_file(args.model, "--model", 64 * 1024 * 1024, "an MJCF file")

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


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``irp6 check-dynamics`` to the sub-parsers of :func:`irp6_mj.cli.build_parser`."""
    p = subparsers.add_parser("check-dynamics", help="cross-check MuJoCo's M, N, G, F against analytic Newton-Euler",
                              description="Evaluate M, N, G, F at random states from MuJoCo (mj_fullM, qfrc_bias, "
                              "qfrc_passive) and from the analytic Newton-Euler model; exit 0 only when every "
                              "term agrees to 1e-9.")  # fmt: skip
    p.add_argument("--samples", type=int, default=200, help="random states (default 200)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--model", help="MJCF file (default models/scene.xml)")
    p.set_defaults(func=main)
    return p
