"""``irp6 robustness``: the study from command-line options (validated before any run), its
outputs and table."""

from __future__ import annotations

import argparse
import os
from typing import Any

from irp6_mj.cli.params import add_params_options, params_from_args
from irp6_mj.errors import ParameterError
from irp6_mj.simulation.faults import MeasurementNoise, TorquePulse
from irp6_mj.studies.robustness.backends import BACKENDS, check_backend
from irp6_mj.studies.robustness.grid import load_grid
from irp6_mj.studies.robustness.output import table, write_outputs
from irp6_mj.studies.robustness.spec import (
    DEFAULT_FAULTS,
    DEFAULT_GRID,
    DEFAULT_SEEDS,
    QUICK_GRID,
    QUICK_SEEDS,
    StudySpec,
)
from irp6_mj.studies.robustness.study import run_study
from irp6_mj.studies.robustness.tasks import plan


def float_list(text: str, option: str) -> list[float]:
    """Comma-separated numbers of a command-line option."""
    out = []
    for item in text.split(","):
        item = item.strip()
        try:
            out.append(float(item))
        except ValueError:
            raise ParameterError(
                f"{option} expects comma-separated numbers such as 0,1,5; got {item!r} in {text!r}"
            ) from None
    return out


def spec_from_args(args: argparse.Namespace) -> StudySpec:
    """Build and validate the study from parsed options (no simulation runs here)."""
    from irp6_mj.control import CONTROLLERS

    grid = dict(QUICK_GRID if args.quick else DEFAULT_GRID)
    settings: dict[str, Any] = {**grid, "seeds": QUICK_SEEDS if args.quick else DEFAULT_SEEDS, "seed": 0,
                                "faults": dict(DEFAULT_FAULTS)}  # fmt: skip
    if args.grid:
        settings.update(load_grid(args.grid))
    for option, key in (("payload", "payload_kg"), ("friction", "friction_scale"), ("mass_spread", "mass_spread")):
        text = getattr(args, option)
        if text is not None:
            settings[key] = float_list(text, "--" + option.replace("_", "-"))
    if args.seeds is not None:
        settings["seeds"] = args.seeds
    if args.seed is not None:
        settings["seed"] = args.seed
    faults = dict(settings["faults"])
    if args.pulse is not None:
        v = float_list(args.pulse, "--pulse")
        if len(v) != 4 or v[0] != int(v[0]):
            raise ParameterError(f"--pulse expects JOINT,NM,T_START,DURATION such as 2,100,0.5,0.1; got {args.pulse!r}")
        faults["torque-pulse"] = (TorquePulse(int(v[0]), v[1], v[2], v[3]),)
    if args.noise is not None:
        v = float_list(args.noise, "--noise")
        if len(v) != 2:
            raise ParameterError(f"--noise expects Q_STD,QD_STD such as 0.001,0.01; got {args.noise!r}")
        faults["sensor-noise"] = (MeasurementNoise(v[0], v[1], 0),)
    if args.no_faults:
        faults = {}
    controllers = CONTROLLERS if args.controllers is None else tuple(c.strip() for c in args.controllers.split(","))
    params, params_name = params_from_args(args)
    spec = StudySpec(
        scenario=args.scenario,
        controllers=controllers,
        params=params,
        params_name=params_name,
        payload_kg=tuple(settings["payload_kg"]),
        friction_scale=tuple(settings["friction_scale"]),
        mass_spread=tuple(settings["mass_spread"]),
        seeds=settings["seeds"],
        seed=settings["seed"],
        faults=faults,
    )
    return spec.validated()


def main(args: argparse.Namespace) -> int:
    """Run ``irp6 robustness`` with parsed ``args``; the exit status."""
    spec = spec_from_args(args)
    backend, workers, address = check_backend(args.backend, args.workers, args.address)
    from irp6_mj.cli.outputs import output_folder

    with output_folder(args.out, command="irp6 robustness") as tmp:
        tasks, _, _ = plan(spec)
        where = (
            f"ray ({address or 'local instance'})" if backend == "ray" else f"{workers or os.cpu_count()} local workers"
        )
        print(f"robustness: {len(tasks)} runs of {', '.join(spec.controllers)} on {spec.scenario}, {where}", flush=True)
        result = run_study(spec, backend=backend, workers=workers, address=address)
        paths = write_outputs(result, tmp)
    print(table(result))
    names = ", ".join(paths[k].name for k in ("json", "table", "figure"))
    print(f"wrote {args.out}/: {names} ({result.wall_time_s:.1f} s)")
    return 0


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``irp6 robustness`` to an ``argparse`` sub-parser collection."""
    from irp6_mj.control import CONTROLLERS
    from irp6_mj.simulation.scenarios import SCENARIOS

    p = subparsers.add_parser(
        "robustness",
        help="run every controller on a plant that differs from its model, and under faults",
        description="Model-mismatch and fault study: payload, friction and link-mass mismatch, "
        "one factor at a time, plus a torque pulse, sensor noise and failing QP solves.",
    )
    p.add_argument(
        "--scenario", default="paper", help=f"scenario, one of {', '.join(sorted(SCENARIOS))} (default paper)"
    )
    p.add_argument("--out", default="runs/robustness", help="output folder (default runs/robustness)")
    p.add_argument("--quick", action="store_true", help="a small grid (payload 0, 5 kg; friction 0.5x, 2x; "
                   "mass +-20 %%, one seed) for tests")  # fmt: skip
    p.add_argument(
        "--seeds", type=int, help=f"link-mass draws per spread level (default {DEFAULT_SEEDS}, --quick {QUICK_SEEDS})"
    )
    p.add_argument("--seed", type=int, help="first link-mass seed (default 0)")
    p.add_argument("--payload", metavar="KG,...", help="payload levels, e.g. 0,1,2,5 (each in [0, 50] kg)")
    p.add_argument("--friction", metavar="X,...", help="friction scales, e.g. 0.5,1,2 (each > 0)")
    p.add_argument(
        "--mass-spread", metavar="F,...", help="link-mass spreads as fractions, e.g. 0.1,0.2 (each in [0, 0.9])"
    )
    p.add_argument("--grid", metavar="FILE", help="TOML grid file (payload_kg, friction_scale, mass_spread, seeds, "
                   "seed, [faults.*]); options given on the command line win")  # fmt: skip
    p.add_argument("--controllers", metavar="NAME,...", help=f"subset of {','.join(CONTROLLERS)} (default all)")
    p.add_argument("--pulse", metavar="J,NM,T0,DUR", help="torque-pulse fault: joint 1-6, torque [N m], start [s], "
                   "length [s] (default 2,100,0.5,0.1)")  # fmt: skip
    p.add_argument("--noise", metavar="QSTD,QDSTD", help="sensor-noise fault: std of q [rad] and qd [rad/s] "
                   "(default 0.001,0.01)")  # fmt: skip
    p.add_argument("--no-faults", action="store_true", help="skip the fault cases")
    p.add_argument("--workers", type=int, help="parallel processes / local Ray CPUs (default: all CPUs; 1: in-process)")
    p.add_argument("--backend", default="local", choices=BACKENDS, help="local process pool (default) or a Ray cluster")
    p.add_argument("--address", help="Ray cluster address (with --backend ray), e.g. auto or ray://host:10001")
    add_params_options(p, robot=False)
    p.set_defaults(func=main)
    return p
