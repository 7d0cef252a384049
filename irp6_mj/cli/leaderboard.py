"""``irp6 leaderboard``: the sub-command and its options."""

from __future__ import annotations

import argparse
import os
from pathlib import Path
from typing import Any

from irp6_mj.errors import ParameterError
from irp6_mj.studies.leaderboard.output import ranked_table, write_outputs
from irp6_mj.studies.leaderboard.study import FULL_LEVELS, FULL_SEEDS, QUICK_LEVELS, QUICK_SEEDS, LeaderboardSpec, plan
from irp6_mj.studies.robustness.backends import BACKENDS, check_backend


def main(args: argparse.Namespace) -> int:
    """Run ``irp6 leaderboard`` with parsed ``args``; the exit status."""
    from irp6_mj.studies.leaderboard.study import run_leaderboard

    spec = (LeaderboardSpec.quick(args.scenario) if args.quick else LeaderboardSpec(scenario=args.scenario)).validated()
    backend, workers, address = check_backend(args.backend, args.workers, args.address)
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise ParameterError(f"--out {str(out)!r} is a file; expected a folder for the leaderboard's outputs")
    existing = next(p for p in (out.absolute(), *out.absolute().parents) if p.exists())
    if not existing.is_dir() or not os.access(existing, os.W_OK | os.X_OK):
        raise ParameterError(f"--out {str(out)!r} cannot be created: {str(existing)!r} is not a writable folder")
    tasks, points, _ = plan(spec)
    where = f"ray ({address or 'local instance'})" if backend == "ray" else f"{workers or os.cpu_count()} local workers"
    print(f"leaderboard: {len(points)} points, {len(tasks)} distinct runs on {spec.scenario}, {where}", flush=True)
    doc, execution = run_leaderboard(spec, out, backend=backend, workers=workers, address=address)
    paths = write_outputs(doc, out)
    print(ranked_table(doc))
    print(f"ran {execution['ran']} of {execution['runs']} runs ({execution['runs'] - execution['ran']} resumed from "
          f"{out / 'runs'}) in {execution['wall_time_s']:.1f} s")  # fmt: skip
    print(f"wrote {paths['json']}, {paths['table']} and {paths['figure']}")
    return 0


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``irp6 leaderboard`` to an ``argparse`` sub-parser collection."""
    p = subparsers.add_parser(
        "leaderboard",
        help="robustness leaderboard: every controller against ten perturbation criteria, scored by success share",
        description="Every controller (paper and tuned sets, the MPC's linearisations) against payload, friction, "
        "link mass, position and velocity noise (with and without a filter), torque noise, torque lag, measurement "
        "delay and random perturbation torques, one at a time; score: the share of successful runs.",
    )
    from irp6_mj.simulation.scenarios import SCENARIOS

    p.add_argument("--scenario", default="paper", choices=sorted(SCENARIOS), help="scenario (default paper)")
    p.add_argument("--out", default="runs/leaderboard", help="output folder (default runs/leaderboard); runs "
                   "already saved in its runs/ are not run again")  # fmt: skip
    p.add_argument("--quick", action="store_true", help=f"{QUICK_LEVELS} levels per criterion and {QUICK_SEEDS} "
                   f"seeds (default {FULL_LEVELS} levels, {FULL_SEEDS} seeds)")  # fmt: skip
    p.add_argument("--workers", type=int, help="parallel processes / local Ray CPUs (default: all CPUs; 1: in-process)")
    p.add_argument("--backend", default="local", choices=BACKENDS, help="local process pool (default) or a Ray cluster")
    p.add_argument("--address", help="Ray cluster address (with --backend ray), e.g. auto or ray://host:10001")
    p.set_defaults(func=main)
    return p
