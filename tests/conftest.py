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

FIRST_MODULES = (
    "test_mpc.py", "test_mpc_varying.py",  # in-process, both MPC engines: numba's cache is filled before the rest
    "test_leaderboard_records.py", "test_notebook.py", "test_robustness.py", "test_video_compose.py",
    "test_ensemble.py", "test_long_run.py", "test_outputs.py", "test_render.py", "test_stepping.py",
    "test_bench.py", "test_cli.py", "test_closed_loop.py", "test_plots.py",
)  # fmt: skip
"""Test modules run first, in this order, then the others in collection order (xdist hands
the modules out in the order collected, ``--no-loadscope-reorder``): the ones taking 3-13 s
each, so that no long module is left running alone on one core at the end. Only the
order depends on it; a module missing here runs later."""


def pytest_collection_modifyitems(session: pytest.Session, config: pytest.Config, items: list[pytest.Item]) -> None:
    rank = {name: i for i, name in enumerate(FIRST_MODULES)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))  # stable: in-module order kept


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
