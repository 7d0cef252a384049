"""A study from outside: TOML grid files (:func:`load_grid`) and command-line options
(:func:`spec_from_args`), validated before anything runs."""

from __future__ import annotations

import argparse
import tomllib
from pathlib import Path
from typing import Any

from irp6_mj.cli.params import params_from_args
from irp6_mj.errors import ParameterError
from irp6_mj.simulation.faults import MeasurementNoise, QpFailure, TorquePulse
from irp6_mj.studies.robustness.spec import (
    DEFAULT_FAULTS,
    DEFAULT_GRID,
    DEFAULT_SEEDS,
    QUICK_GRID,
    QUICK_SEEDS,
    StudySpec,
)


def _float_list(text: str, option: str) -> list[float]:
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


_GRID_KEYS = ("payload_kg", "friction_scale", "mass_spread", "seeds", "seed", "faults")
_FAULT_TABLES = {"torque-pulse": TorquePulse, "sensor-noise": MeasurementNoise, "qp-failure": QpFailure}


def load_grid(path: str | Path) -> dict[str, Any]:
    """Read a TOML grid file: ``payload_kg``, ``friction_scale``, ``mass_spread`` (lists),
    ``seeds``, ``seed``, and ``[faults.torque-pulse]`` / ``[faults.sensor-noise]`` /
    ``[faults.qp-failure]`` tables of fault fields (an empty ``faults = {}`` disables them).
    """
    path = Path(path)
    try:
        with path.open("rb") as fh:
            data = tomllib.load(fh)
    except FileNotFoundError:
        raise ParameterError(f"grid file {str(path)!r} not found; expected a TOML file") from None
    except tomllib.TOMLDecodeError as exc:
        raise ParameterError(f"grid file {str(path)!r} is not valid TOML: {exc}") from None
    out: dict[str, Any] = {}
    for key, value in data.items():
        if key not in _GRID_KEYS:
            raise ParameterError(f"grid file {str(path)!r}: unknown key {key!r}; allowed keys: {list(_GRID_KEYS)}")
        if key == "faults":
            if not isinstance(value, dict):
                raise ParameterError(f"grid file: faults must be a table of {list(_FAULT_TABLES)}, got {value!r}")
            faults = {}
            for name, fields_ in value.items():
                cls = _FAULT_TABLES.get(name)
                if cls is None:
                    raise ParameterError(f"grid file: unknown fault {name!r}; allowed: {list(_FAULT_TABLES)}")
                allowed = [f for f in cls.__dataclass_fields__]
                if not isinstance(fields_, dict) or any(k not in allowed for k in fields_):
                    raise ParameterError(f"grid file: faults.{name} = {fields_!r}; allowed keys: {allowed}")
                faults[name] = (cls(**fields_),)
            out["faults"] = faults
        elif key in ("payload_kg", "friction_scale", "mass_spread"):
            if not isinstance(value, list):
                raise ParameterError(f"grid file: {key} must be a list of numbers, got {value!r}")
            out[key] = value
        else:
            out[key] = value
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
            settings[key] = _float_list(text, "--" + option.replace("_", "-"))
    if args.seeds is not None:
        settings["seeds"] = args.seeds
    if args.seed is not None:
        settings["seed"] = args.seed
    faults = dict(settings["faults"])
    if args.pulse is not None:
        v = _float_list(args.pulse, "--pulse")
        if len(v) != 4 or v[0] != int(v[0]):
            raise ParameterError(f"--pulse expects JOINT,NM,T_START,DURATION such as 2,100,0.5,0.1; got {args.pulse!r}")
        faults["torque-pulse"] = (TorquePulse(int(v[0]), v[1], v[2], v[3]),)
    if args.noise is not None:
        v = _float_list(args.noise, "--noise")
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
