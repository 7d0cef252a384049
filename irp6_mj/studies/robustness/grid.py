"""A study's grid from a TOML file (:func:`load_grid`), validated before anything runs."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from irp6_mj.errors import ParameterError
from irp6_mj.simulation.faults import MeasurementNoise, QpFailure, TorquePulse

_GRID_KEYS = ("payload_kg", "friction_scale", "mass_spread", "seeds", "seed", "faults")
_FAULT_TABLES = {"torque-pulse": TorquePulse, "sensor-noise": MeasurementNoise, "qp-failure": QpFailure}


def load_grid(path: str | Path) -> dict[str, Any]:
    """Read a TOML grid file: ``payload_kg``, ``friction_scale``, ``mass_spread`` (lists),
    ``seeds``, ``seed``, and ``[faults.torque-pulse]`` / ``[faults.sensor-noise]`` /
    ``[faults.qp-failure]`` tables of fault fields (an empty ``faults = {}`` disables them).
    """
    from irp6_mj.io import read_toml

    path = Path(path)
    data = read_toml(path, "grid file")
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
