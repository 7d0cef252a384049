"""``irp6 leaderboard``: the sub-command and its options."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from irp6_mj.cli.common import positive_int
from irp6_mj.cli.targets import kind_of
from irp6_mj.errors import Irp6Error, ParameterError
from irp6_mj.studies.leaderboard.study import (
    FULL_LEVELS,
    FULL_SEEDS,
    FULL_SEEDS_MIXED,
    QUICK_LEVELS,
    QUICK_SEEDS,
    QUICK_SEEDS_MIXED,
    LeaderboardSpec,
)


def _arms(args: argparse.Namespace) -> list[Any]:
    """The arms the options name (``--robot`` or ``--robots``; the IRp-6 by default), each an
    :class:`~irp6_mj.studies.leaderboard.arms.ArmRef`, loaded and converted here: a bad one
    is one line before any run."""
    from irp6_mj.model.arm_options import load_robot_options
    from irp6_mj.model.robots import IRP6
    from irp6_mj.studies.leaderboard.arms import ArmRef, arm_robot

    if args.robot is not None and args.robots is not None:
        raise ParameterError("--robot and --robots both name arms; expected one of them")
    if args.params_file and args.robot is None:
        raise ParameterError("--params-file (its [robot] table) goes with --robot FILE|menagerie:NAME")
    if args.robots is not None:
        sources = [x.strip() for x in args.robots.split(",")]
        if not all(sources) or len(set(sources)) != len(sources):
            raise ParameterError(f"--robots {args.robots!r}; expected distinct arms separated by commas, e.g. "
                                 "irp6,path/to/arm.xml,menagerie:NAME")  # fmt: skip
    else:
        sources = [args.robot or IRP6]
    options = load_robot_options(args.params_file) if args.params_file else None
    refs = [ArmRef(src, options if src != IRP6 else None) for src in sources]
    for ref in refs:
        try:
            arm_robot(ref)  # raises ModelError / ParameterError in one line
        except Irp6Error as exc:
            text = str(exc)
            if args.robots is not None and text.startswith("--robot "):  # the item of --robots, not an option
                raise type(exc)("--robots item " + text[len("--robot ") :]) from None
            raise
    names = [ref.name for ref in refs]
    if len(set(names)) != len(names):
        raise ParameterError(f"--robots names two arms with one label ({names}); expected distinct arms")
    return refs


def main(args: argparse.Namespace) -> int:
    """Run ``irp6 leaderboard`` with parsed ``args``; the exit status."""
    import os
    from dataclasses import replace

    from irp6_mj.studies.leaderboard.output import ranked_table, write_outputs
    from irp6_mj.studies.leaderboard.pool import available_cores, check_workers
    from irp6_mj.studies.leaderboard.study import plan, run_leaderboard
    from irp6_mj.studies.robustness.backends import check_backend

    base = LeaderboardSpec.quick() if args.quick else LeaderboardSpec()
    seeds = args.seeds or base.seeds
    mixed = args.seeds_mixed or max(seeds, base.seeds_mixed)
    base = replace(base, levels=args.levels or base.levels, seeds=seeds, seeds_mixed=mixed).validated()
    refs = _arms(args)
    across = args.robots is not None
    specs = {ref.name: replace(base, tasks=None, entries=None, criteria=None, arm=ref).validated() for ref in refs}
    backend, _, address = check_backend(args.backend, None, args.address)
    workers = check_workers(args.workers, backend, address)
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise ParameterError(f"--out {str(out)!r} is {kind_of(out)}; expected a folder for the leaderboard's outputs")
    existing = next(p for p in (out.absolute(), *out.absolute().parents) if p.exists())
    if not existing.is_dir() or not os.access(existing, os.W_OK | os.X_OK):
        raise ParameterError(f"--out {str(out)!r} cannot be created: {str(existing)!r} is not a writable folder")
    where = (
        f"ray ({address or 'local instance'})" if backend == "ray" else f"{workers or available_cores()} local workers"
    )
    for name, spec in specs.items():
        runs, _, _ = plan(spec)
        print(f"leaderboard{f' {name}' if across or name != 'irp6' else ''}: {len(spec.tasks or ())} tasks, "
              f"{len(spec.entries or ())} entries, {len(spec.criteria or ())} criteria, {len(runs)} distinct runs "
              f"planned (fewer where an entry fails a task at nominal, more where a level's seeds disagree), {where}",
              flush=True)  # fmt: skip
    from irp6_mj.cli.outputs import held_folder

    docs = {}
    # checked (a folder of files irp6 did not write is refused) and locked: a second leaderboard on it is refused
    with held_folder(args.out, command="irp6 leaderboard") as out:
        for name, spec in specs.items():
            folder = out / name if across else out  # each arm its own records and outputs
            doc, rows, execution = run_leaderboard(spec, folder, backend=backend, workers=workers, address=address)
            paths = write_outputs(doc, rows, folder)
            docs[name] = doc
            for c, why in doc.get("not_applicable", {}).items():
                print(f"{name}: criterion {c} not applied: {why}")
            for task in doc["ranking"]:
                print(f"{name}, task {task}:\n{ranked_table(doc, task)}")
            print(f"{name}: ran {execution['ran']} of {execution['runs']} runs ({execution['runs'] - execution['ran']} "
                  f"resumed from {folder / 'runs'}) in {execution['wall_time_s']:.1f} s "
                  f"({execution['run_time_s']:.1f} s of simulation)")  # fmt: skip
            print(f"wrote {paths['json']}, {paths['table']}, {paths['csv']} and the figures {paths['figure']}, "
                  f"{folder / 'leaderboard-<task>.png'}")  # fmt: skip
        if across:
            from irp6_mj.io import write_text
            from irp6_mj.studies.leaderboard.across import across_document, across_markdown
            from irp6_mj.studies.robustness.output import write_json_strict

            table = across_document(docs)
            write_json_strict(out / "arms.json", table)
            write_text(out / "arms.md", across_markdown(table))
    if across:
        print(across_markdown(table), end="")
        print(f"wrote {out / 'arms.json'} and {out / 'arms.md'}")
    return 0


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``irp6 leaderboard`` to an ``argparse`` sub-parser collection."""
    p = subparsers.add_parser(
        "leaderboard",
        help="robustness leaderboard: every controller on a reach, a fast reach and a limit-keeping task against "
        "ten perturbation criteria, scored by success share with 95 %% intervals",
        description="Every controller (paper and tuned sets, the MPC's linearisations; identical ones merged) on "
        "each task, once at nominal and against payload, friction, link mass, position and velocity noise (with "
        "and without a filter), torque noise, torque lag, measurement delay and random perturbation torques, one "
        "at a time; score: the share of successful runs, with a 95 % bootstrap interval. Writes "
        "leaderboard.{json,md,csv,png}; finished runs are kept in OUT/runs and reused when they check. With --robot, "
        "the leaderboard of that arm (its own tasks and default parameters); with --robots A,B,..., one per arm in "
        "OUT/<arm>/ and the table across arms in OUT/arms.md.",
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
    p.add_argument("--robot", metavar="FILE|menagerie:NAME", help="the leaderboard of this arm (its reach, fast "
                   "reach and limit-keeping tasks, its default parameters; docs/your-own-arm.md); default the IRp-6")  # fmt: skip
    p.add_argument("--robots", metavar="A,B,...", help="one leaderboard per arm (irp6 names the IRp-6), each in "
                   "OUT/<arm>/, and the table across them in OUT/arms.md and arms.json")  # fmt: skip
    p.add_argument("--params-file", help="TOML file whose [robot] table completes --robot's model")
    p.add_argument("--backend", default="local", choices=BACKENDS, help="local process pool (default) or a Ray cluster")
    p.add_argument("--address", help="Ray cluster address (with --backend ray), e.g. auto or ray://host:10001")
    p.set_defaults(func=main)
    return p
