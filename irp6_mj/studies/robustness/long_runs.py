"""Long runs: a controller driven back and forth between a scenario's poses
(:class:`PeriodicTrajectory`) for a minute of simulated time, recording the tracking error
and the process memory cycle by cycle (:func:`long_run`)."""

from __future__ import annotations

import math
import os
import time
import tracemalloc
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from irp6_mj.control.params import ControllerSet
from irp6_mj.control.reference import TrajectoryPoint
from irp6_mj.control.sets import resolve_parameter_set
from irp6_mj.errors import ParameterError
from irp6_mj.simulation.trajectory import JointTrajectory
from irp6_mj.studies.robustness.tasks import nominal_model


@dataclass(frozen=True)
class PeriodicTrajectory:
    """Back and forth between two poses: move, dwell, move back, dwell, repeated.

    Same interface as :class:`~irp6_mj.simulation.trajectory.JointTrajectory`; before t = 0 it holds
    ``q_start``.

    Args:
        q_start, q_goal: the two poses [rad], (6,).
        t_move: duration of each move [s], > 0.
        t_dwell: hold at each end [s], >= 0.
        kind: polynomial of each move.
    """

    q_start: np.ndarray
    q_goal: np.ndarray
    t_move: float = 1.0
    t_dwell: float = 1.0
    kind: str = "quintic"

    def __post_init__(self) -> None:
        fwd = JointTrajectory(self.q_start, self.q_goal, self.t_move, self.kind)  # validates
        object.__setattr__(self, "q_start", fwd.q_start)
        object.__setattr__(self, "q_goal", fwd.q_goal)
        if not (math.isfinite(self.t_dwell) and self.t_dwell >= 0):
            raise ParameterError(f"t_dwell must be a duration >= 0 s, got {self.t_dwell!r}")
        object.__setattr__(self, "_fwd", fwd)
        object.__setattr__(self, "_back", JointTrajectory(self.q_goal, self.q_start, self.t_move, self.kind))

    @property
    def half(self) -> float:
        return self.t_move + self.t_dwell

    @property
    def period(self) -> float:
        """Duration of one cycle [s] (there and back)."""
        return 2.0 * self.half

    def __call__(self, t: float | np.ndarray) -> TrajectoryPoint:
        t_arr = np.asarray(t, dtype=float)
        phase = np.where(t_arr < 0.0, t_arr, np.mod(t_arr, self.period))
        back = phase >= self.half
        a = self._fwd(np.where(back, 0.0, phase))
        b = self._back(np.where(back, phase - self.half, 0.0))
        sel = back[..., None] if back.ndim else back
        return TrajectoryPoint(*(np.where(sel, y, x) for x, y in zip(a, b, strict=True)))


def _rss_bytes() -> int:
    try:
        with open("/proc/self/statm") as fh:
            return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, IndexError):
        import resource

        return int(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss) * 1024


@dataclass
class LongRunResult:
    """A long run, cycle by cycle.

    Attributes:
        controller, scenario: what ran.
        status: ``ok`` or ``diverged``; diverged_reason: why.
        period_s: cycle length [s]; cycles: completed cycles.
        cycle_rms_error_rad: per-cycle RMS tracking error per joint, (cycles, 6).
        rss_bytes: resident set size after each cycle.
        traced_bytes: Python memory traced by tracemalloc after each cycle (if traced).
        qp_fallbacks: fallbacks over the whole run.
        wall_time_s: wall time of the run.
    """

    controller: str
    scenario: str
    status: str
    diverged_reason: str
    period_s: float
    cycles: int
    cycle_rms_error_rad: np.ndarray
    rss_bytes: list[int]
    traced_bytes: list[int]
    qp_fallbacks: int
    wall_time_s: float

    @property
    def cycle_rms(self) -> np.ndarray:
        """Overall RMS error of each cycle [rad], (cycles,)."""
        return np.sqrt(np.mean(self.cycle_rms_error_rad**2, axis=1))

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["cycle_rms_error_rad"] = self.cycle_rms_error_rad.tolist()
        return d


def long_run(
    controller: str,
    scenario: str = "paper",
    duration: float = 60.0,
    *,
    t_dwell: float | None = None,
    params: ControllerSet | str = "paper",
    trace_memory: bool = False,
) -> LongRunResult:
    """Run ``controller`` back and forth between the scenario's poses for ``duration`` s.

    Args:
        controller: controller name.
        scenario: scenario name (its poses and move time t_f).
        duration: simulated time [s]; whole cycles of 2 (t_f + t_dwell) are run.
        t_dwell: hold at each pose [s]; default the scenario's own hold (duration - t_f).
        params: parameter set or its name.
        trace_memory: also record tracemalloc's traced memory after each cycle (slower).
    """
    from irp6_mj.control import make_controller
    from irp6_mj.model.dynamics import MujocoDynamics
    from irp6_mj.simulation.closed_loop import ClosedLoop
    from irp6_mj.simulation.scenarios import get_scenario

    sc = get_scenario(scenario)
    params = resolve_parameter_set(params)
    t_dwell = sc.duration - sc.t_f if t_dwell is None else t_dwell
    traj = PeriodicTrajectory(sc.q_start, sc.q_goal, sc.t_f, t_dwell, sc.kind)
    steps_per_cycle = int(round(traj.period / params.Ts))
    cycles = int(duration // (steps_per_cycle * params.Ts) + 1e-9)
    if cycles < 1:
        raise ParameterError(f"duration must cover at least one cycle of {traj.period:g} s, got {duration!r}")
    model = nominal_model()
    ctrl = make_controller(controller, MujocoDynamics(model, validate=False), params)
    loop = ClosedLoop(model, ctrl, traj, cycles * steps_per_cycle * params.Ts)  # type: ignore[arg-type]
    rss, traced = [], []
    started_tracing = trace_memory and not tracemalloc.is_tracing()
    if started_tracing:
        tracemalloc.start()
    t0 = time.perf_counter()
    try:
        for _ in range(cycles):
            loop.step(steps_per_cycle)
            rss.append(_rss_bytes())
            if trace_memory:
                traced.append(tracemalloc.get_traced_memory()[0])
            if loop.status != "ok":
                break
    finally:
        if started_tracing:
            tracemalloc.stop()
    wall = time.perf_counter() - t0
    log = loop.log
    done = log.t.size // steps_per_cycle
    e = (log.q_d - log.q)[: done * steps_per_cycle].reshape(done, steps_per_cycle, -1)
    return LongRunResult(
        controller=controller,
        scenario=sc.name,
        status=loop.status,
        diverged_reason=loop.diverged_reason,
        period_s=traj.period,
        cycles=done,
        cycle_rms_error_rad=np.sqrt(np.mean(e**2, axis=1)),
        rss_bytes=rss,
        traced_bytes=traced,
        qp_fallbacks=ctrl.stats.qp_fallbacks,
        wall_time_s=wall,
    )
