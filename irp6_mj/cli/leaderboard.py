"""``irp6 leaderboard``: the sub-command and its options."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from irp6_mj.cli.common import positive_int
from irp6_mj.errors import ParameterError
from irp6_mj.studies.leaderboard.study import (
    FULL_LEVELS,
    FULL_SEEDS,
    FULL_SEEDS_MIXED,
    QUICK_LEVELS,
    QUICK_SEEDS,
    QUICK_SEEDS_MIXED,
    LeaderboardSpec,
)


def main(args: argparse.Namespace) -> int:
    """Run ``irp6 leaderboard`` with parsed ``args``; the exit status."""
    import os
    from dataclasses import replace

    from irp6_mj.studies.leaderboard.output import ranked_table, write_outputs
    from irp6_mj.studies.leaderboard.pool import available_cores, check_workers
    from irp6_mj.studies.leaderboard.study import plan, run_leaderboard
    from irp6_mj.studies.robustness.backends import check_backend

    spec = LeaderboardSpec.quick() if args.quick else LeaderboardSpec()
    seeds = args.seeds or spec.seeds
    mixed = args.seeds_mixed or max(seeds, spec.seeds_mixed)
    spec = replace(spec, levels=args.levels or spec.levels, seeds=seeds, seeds_mixed=mixed).validated()
    backend, _, address = check_backend(args.backend, None, args.address)
    workers = check_workers(args.workers, backend, address)
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise ParameterError(f"--out {str(out)!r} is a file; expected a folder for the leaderboard's outputs")
    existing = next(p for p in (out.absolute(), *out.absolute().parents) if p.exists())
    if not existing.is_dir() or not os.access(existing, os.W_OK | os.X_OK):
        raise ParameterError(f"--out {str(out)!r} cannot be created: {str(existing)!r} is not a writable folder")
    runs, _, _ = plan(spec)
    where = (
        f"ray ({address or 'local instance'})" if backend == "ray" else f"{workers or available_cores()} local workers"
    )
    print(f"leaderboard: {len(spec.tasks or ())} tasks, {len(spec.entries or ())} entries, {len(runs)} distinct runs "
          f"planned (fewer where an entry fails a task at nominal, more where a level's seeds disagree), {where}",
          flush=True)  # fmt: skip
    from irp6_mj.cli.outputs import held_folder

    with held_folder(args.out) as out:  # checked and locked: a second leaderboard on it is refused
        doc, rows, execution = run_leaderboard(spec, out, backend=backend, workers=workers, address=address)
        paths = write_outputs(doc, rows, out)
    for task in doc["ranking"]:
        print(f"task {task}:\n{ranked_table(doc, task)}")
    print(f"ran {execution['ran']} of {execution['runs']} runs ({execution['runs'] - execution['ran']} resumed from "
          f"{out / 'runs'}) in {execution['wall_time_s']:.1f} s ({execution['run_time_s']:.1f} s of simulation)")  # fmt: skip
    print(f"wrote {paths['json']}, {paths['table']}, {paths['csv']} and the figures {paths['figure']}, "
          f"{out / 'leaderboard-<task>.png'}")  # fmt: skip
    return 0


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``irp6 leaderboard`` to an ``argparse`` sub-parser collection."""
    p = subparsers.add_parser(
        "leaderboard",
        help="robustness leaderboard: every controller on a reach, a fast reach and a limit-keeping task against "
        "ten perturbation criteria, scored by success share with 95 % intervals",
        description="Every controller (paper and tuned sets, the MPC's linearisations; identical ones merged) on "
        "each task, once at nominal and against payload, friction, link mass, position and velocity noise (with "
        "and without a filter), torque noise, torque lag, measurement delay and random perturbation torques, one "
        "at a time; score: the share of successful runs, with a 95 % bootstrap interval. Writes "
        "leaderboard.{json,md,csv,png}; finished runs are kept in OUT/runs and reused when they check.",
    )
    from irp6_mj.studies.robustness.backends import BACKENDS

    p.add_argument("--out", default="runs/leaderboard", help="output folder (default runs/leaderboard); good "
                   "records already saved in its runs/ are not run again")  # fmt: skip
    p.add_argument("--quick", action="store_true", help=f"{QUICK_LEVELS} levels per criterion, {QUICK_SEEDS} seeds, "
                   f"{QUICK_SEEDS_MIXED} where they disagree (default {FULL_LEVELS} levels, {FULL_SEEDS} seeds, "
                   f"{FULL_SEEDS_MIXED} where they disagree)")  # fmt: skip
    p.add_argument("--levels", type=positive_int, help="levels per criterion off nominal (overrides the default "
                   "or --quick's)")  # fmt: skip
    p.add_argument("--seeds", type=positive_int, help="seeds per level of a random criterion (overrides the default "
                   "or --quick's)")  # fmt: skip
    p.add_argument("--seeds-mixed", type=positive_int, help="seeds of a level whose first runs disagree, >= --seeds "
                   "(more narrow the intervals)")  # fmt: skip
    p.add_argument("--workers", type=int, help="parallel processes, at most this machine's cores (default: all; "
                   "1: in-process)")  # fmt: skip
    p.add_argument("--backend", default="local", choices=BACKENDS, help="local process pool (default) or a Ray cluster")
    p.add_argument("--address", help="Ray cluster address (with --backend ray), e.g. auto or ray://host:10001")
    p.set_defaults(func=main)
    return p
