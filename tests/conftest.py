"""Shared fixtures and helpers of the suite: the compiled model, short scenarios, a strict
JSON loader, metrics without their timings."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from irp6_mj.cli.setup import process_settings

process_settings()  # what the irp6 command sets (MUJOCO_GL=egl, one BLAS thread), before mujoco loads

from irp6_mj.model.mjcf import load_model  # noqa: E402  (after process_settings)
from irp6_mj.simulation.scenarios import Scenario, get_scenario  # noqa: E402

TIMING_KEYS = frozenset({"controller_time_us", "controller_time_total_s", "wall_time_s"})
"""Metrics that measure the machine, not the run (they differ between identical runs)."""


@pytest.fixture(scope="session")
def model():
    return load_model()


def short_scenario(name: str = "paper", duration: float = 0.5) -> Scenario:
    """A named scenario simulated for ``duration`` [s] only (a fast closed-loop test)."""
    return get_scenario(name).with_duration(duration)


def load_json_strict(path: str | Path) -> Any:
    """JSON as the project writes it: no NaN or infinity anywhere (they fail the load)."""

    def refuse(token: str) -> Any:
        raise AssertionError(f"{path}: non-standard JSON constant {token}")

    return json.loads(Path(path).read_text(), parse_constant=refuse)


def without_timing(metrics: dict[str, Any]) -> dict[str, Any]:
    """``metrics`` without the keys of :data:`TIMING_KEYS`."""
    return {k: v for k, v in metrics.items() if k not in TIMING_KEYS}
