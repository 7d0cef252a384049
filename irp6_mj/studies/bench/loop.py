"""The closed loop every timed run of the bench steps (:func:`bench_loop`)."""

from __future__ import annotations

from typing import Any

from irp6_mj.studies.bench.settings import SCENARIO


def bench_loop(name: str, plant: Any, params: Any, duration: float | None = None, scenario: str = SCENARIO) -> Any:
    """The closed loop of ``name`` on ``scenario`` (the bench's by default; its first
    ``duration`` seconds if given [s]), built as :func:`irp6_mj.simulation.runner.run` builds it."""
    from irp6_mj.control import make_controller
    from irp6_mj.model.dynamics import MujocoDynamics
    from irp6_mj.simulation.closed_loop import ClosedLoop
    from irp6_mj.simulation.scenarios import get_scenario

    sc = get_scenario(scenario)
    ctrl = make_controller(name, MujocoDynamics(plant, validate=False), params)
    return ClosedLoop(plant, ctrl, sc.trajectory(), sc.duration if duration is None else min(duration, sc.duration))
