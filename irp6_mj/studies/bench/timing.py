"""The timed pieces of the bench: one whole run, one run with the QP backends timed
(:func:`time_qp_solves`), and single calls of a function at random states."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

import numpy as np

from irp6_mj.studies.bench.heap import settle_heap
from irp6_mj.studies.bench.loop import bench_loop
from irp6_mj.studies.bench.settings import (
    LINEARISATION_MODES,
    LOCKSTEP_CHUNK,
    LOCKSTEP_DYNAMICS_CALLS,
    LOCKSTEP_DYNAMICS_WARM_UP,
    SCENARIO,
)
from irp6_mj.studies.bench.stats import step_summary


@contextmanager
def time_qp_solves(record: list[tuple[int, float]], step: list[int]) -> Iterator[int]:
    """Time every QP backend ``solve`` call while the block runs.

    Wraps ``solve`` on each class of :mod:`irp6_mj.control.mpc.backends` that defines it (the
    backends the MPC builds), appending ``(step[0], seconds)`` to ``record`` per call;
    the original methods are restored on exit. Yields the number of classes wrapped (0:
    nothing to time, e.g. the module has no backend classes).
    """
    from irp6_mj.control.mpc.backends import QpBackend

    classes: list[type] = []
    todo: list[type] = [QpBackend]
    while todo:
        cls = todo.pop()
        classes.append(cls)
        todo.extend(cls.__subclasses__())
    saved: list[tuple[type, Any]] = []
    clock = time.perf_counter
    for cls in classes:
        orig = cls.__dict__.get("solve")
        if orig is None or getattr(orig, "__isabstractmethod__", False):
            continue

        def timed(self: Any, *args: Any, _orig: Any = orig, **kwargs: Any) -> Any:
            t0 = clock()
            out = _orig(self, *args, **kwargs)
            record.append((step[0], clock() - t0))
            return out

        saved.append((cls, orig))
        cls.solve = timed  # type: ignore[attr-defined]
    try:
        yield len(saved)
    finally:
        for cls, orig in saved:
            cls.solve = orig  # type: ignore[attr-defined]


# --------------------------------------------------------------------------- measurements
def qp_run(name: str, plant: Any, params: Any) -> dict[str, Any]:
    """One run of ``name`` with the QP backends timed; per-call and per-step QP times."""
    from irp6_mj.control import QpController

    loop = bench_loop(name, plant, params)
    ctrl = loop.controller
    record: list[tuple[int, float]] = []
    step = [0]
    compute = ctrl.compute

    def tagged(k: int, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        step[0] = k
        return compute(k, q, qd)

    ctrl.compute = tagged  # type: ignore[method-assign]  # instance attribute: this run only
    settle_heap()
    with time_qp_solves(record, step) as wrapped:
        log = loop.run()
    calls = np.array([dt for _, dt in record])
    per_step: dict[int, float] = {}
    for k, dt in record:
        per_step[k] = per_step.get(k, 0.0) + dt
    stats = ctrl.stats
    return {
        "wrapped": wrapped,
        "row_sets": ctrl.diagnostics.row_sets if isinstance(ctrl, QpController) else None,
        "calls": calls,
        "per_step": np.array(list(per_step.values())),
        "qp_total_s": float(calls.sum()),
        "controller_total_s": float(np.sum(log.compute_time)),
        "solves": stats.qp_solves,
        "skipped": stats.qp_skipped,
        "fallbacks": stats.qp_fallbacks,
        "steps": int(log.t.size),
    }


def timed_run(name: str, plant: Any, params: Any, duration: float | None = None) -> dict[str, Any]:
    """One whole run of ``name`` (:func:`bench_loop`).

    Times :meth:`ClosedLoop.run` by the wall clock (the runner's ``wall_time_s``) and by
    this thread's CPU time (which time slices lost to other processes do not inflate),
    and the construction of controller and loop by the wall clock.
    """
    from irp6_mj.control import QpController
    from irp6_mj.simulation.metrics import compute_metrics
    from irp6_mj.simulation.scenarios import get_scenario

    settle_heap()
    t_setup = time.perf_counter()
    loop = bench_loop(name, plant, params, duration)
    ctrl = loop.controller
    t0, c0 = time.perf_counter(), time.thread_time()
    log = loop.run()
    c1, t1 = time.thread_time(), time.perf_counter()
    metrics = compute_metrics(log, get_scenario(SCENARIO), name, status=loop.status, wall_time_s=t1 - t0,
                              qp_fallbacks=ctrl.stats.qp_fallbacks, qp_solver=ctrl.solver_name if isinstance(ctrl, QpController) else None,
                              params="paper")  # fmt: skip
    return {"metrics": metrics, "log": log, "wall": t1 - t0, "cpu": c1 - c0, "setup": t0 - t_setup}


def dynamics_states() -> np.ndarray:
    """The 64 states (64, 2, 6) the dynamics-terms calls are timed at: q uniform in
    [-pi, pi] [rad], qd in [-2, 2] [rad/s], seed 0."""
    rng = np.random.default_rng(0)
    return np.stack([rng.uniform(-np.pi, np.pi, (64, 6)), rng.uniform(-2.0, 2.0, (64, 6))], axis=1)


def time_calls(
    f: Callable[[np.ndarray, np.ndarray], Any], states: np.ndarray, n: int, *, settle: bool = True
) -> np.ndarray:
    """Seconds of each of ``n`` calls ``f(q, qd)``, cycling through ``states`` (S, 2, 6),
    the heap settled first (:func:`settle_heap`) unless ``settle`` is False."""
    clock = time.perf_counter
    out = np.empty(n)
    S = len(states)
    if settle:
        settle_heap()
    for i in range(n):
        q, qd = states[i % S]
        t0 = clock()
        f(q, qd)
        out[i] = clock() - t0
    return out


def by_linearisation(controller: str, plant: Any, params: Any, repeats: int, duration: float | None) -> dict[str, Any]:
    """Step times [us] of ``controller`` on the bench scenario under each linearisation:
    ``{"initial": {"median", "p99", ...}, "current": ..., "predicted": ..., "fallbacks": n}``.

    The linearisations run round-robin, one run of each per repeat after a warm-up round,
    so that load from other processes falls on them alike."""
    from irp6_mj.control.overrides import with_overrides

    section = "mpc" if controller == "mpc" else "hybrid.mpc"
    ps = {mode: with_overrides(params, {f"{section}.linearisation": mode}) for mode in LINEARISATION_MODES}
    runs: dict[str, list[dict[str, Any]]] = {mode: [] for mode in LINEARISATION_MODES}
    for r in range(repeats + 1):  # round 0: the warm-up
        for mode in LINEARISATION_MODES:
            res = timed_run(controller, plant, ps[mode], duration)
            if r:
                runs[mode].append(res)
    out: dict[str, Any] = {
        mode: step_summary([np.asarray(x["log"].compute_time, float) for x in rs]) for mode, rs in runs.items()
    }
    out["fallbacks"] = max(int(x["metrics"].get("qp_fallbacks") or 0) for rs in runs.values() for x in rs)
    return out


def take_turns(loops: list[tuple[str, Any]], after: Callable[[str, int, int], None] | None = None) -> None:
    """Step the ``(name, loop)`` closed loops in turn, :data:`LOCKSTEP_CHUNK` control steps
    each, until every one is done; ``after(name, k0, k1)`` runs after each chunk (steps k0
    to k1 of that loop). The heap is settled once before (:func:`settle_heap`)."""
    settle_heap()
    while not all(loop.done for _, loop in loops):
        for name, loop in loops:
            k0 = loop.k
            loop.step(LOCKSTEP_CHUNK)
            if after is not None:
                after(name, k0, loop.k)


def lockstep_rounds(plant: Any, params: Any, repeats: int, duration: float | None,
                    qps: list[Any]) -> dict[str, list[float]]:  # fmt: skip
    """Each round's median step time [us] of the MPC under each linearisation and of DAQP
    alone on the fixed-model MPC's QPs, the four taken in lockstep: one closed loop per
    linearisation on the bench scenario, each in turn for :data:`LOCKSTEP_CHUNK` control
    steps, and after each chunk of the fixed-model loop DAQP warm-started on the QPs of the
    same steps (``qps``, the hard QP of every step of the fixed-model run, captured by an
    earlier run: the runs are deterministic, so they are this loop's). The samples of a
    ratio are then taken milliseconds apart, so a machine whose speed drifts from one
    second to the next (a shared or throttled core) moves both sides alike, while each loop
    keeps its own warm caches but for a chunk's first steps. Round 0 is a warm-up; returns
    ``{mode: [median per round], ..., "daqp-warm": [...], "dynamics-call": [...]}``, the
    last the median of :data:`LOCKSTEP_DYNAMICS_CALLS` MuJoCo dynamics-terms calls (M, N,
    G, F at each of :func:`dynamics_states`, as the bench's ``dynamics_terms_us``, after
    :data:`LOCKSTEP_DYNAMICS_WARM_UP` untimed ones: the yardstick of
    :data:`~irp6_mj.studies.bench.targets.TARGETS`' step targets) after each chunk of the
    successive-linearisation loop, the heap left as :func:`take_turns` settled it."""
    from irp6_mj.control.overrides import with_overrides
    from irp6_mj.model.dynamics import MujocoDynamics
    from irp6_mj.studies.bench.peers import make_solver

    clock = time.perf_counter
    dyn, states = MujocoDynamics(plant, validate=False), dynamics_states()
    out: dict[str, list[float]] = {mode: [] for mode in (*LINEARISATION_MODES, "daqp-warm", "dynamics-call")}
    for r in range(repeats + 1):
        loops = [(mode, bench_loop("mpc", plant, with_overrides(params, {"mpc.linearisation": mode}), duration))
                 for mode in LINEARISATION_MODES]  # fmt: skip
        solve, daqp_t, dyn_t = make_solver("daqp-warm", qps[0]), [], []

        def after(mode: str, k0: int, k1: int, solve: Any = solve, daqp_t: list = daqp_t, dyn_t: list = dyn_t) -> None:
            if mode == "initial":  # DAQP on the QPs of the steps just run
                for qp in qps[k0:k1]:
                    t0 = clock()
                    solve(qp)
                    daqp_t.append(clock() - t0)
            elif mode == "predicted":  # the yardstick at the states dynamics_terms_us cycles through, warmed up
                n = LOCKSTEP_DYNAMICS_WARM_UP + LOCKSTEP_DYNAMICS_CALLS
                dyn_t.extend(time_calls(dyn, states, n, settle=False)[LOCKSTEP_DYNAMICS_WARM_UP:])

        take_turns(loops, after)
        if r:
            for mode, loop in loops:
                out[mode].append(1e6 * float(np.median(loop.log.compute_time)))
            for key, ts in (("daqp-warm", daqp_t), ("dynamics-call", dyn_t)):
                out[key].append(1e6 * float(np.median(ts)) if ts else float("nan"))
    return out


def lockstep_totals(names: tuple[str, ...], plant: Any, params: Any, repeats: int,
                    duration: float | None) -> dict[str, list[float]]:  # fmt: skip
    """Each round's controller time [ms] (the sum over a whole run of the controller's
    step) of each controller of ``names`` on the bench scenario, the runs taken in lockstep
    as in :func:`lockstep_rounds`: one closed loop per controller, each in turn for
    :data:`LOCKSTEP_CHUNK` control steps, so that a drift of the machine's speed moves
    every controller's total alike. Round 0 is a warm-up; returns ``{name: [total per round]}``."""
    out: dict[str, list[float]] = {name: [] for name in names}
    for r in range(repeats + 1):
        loops = [(name, bench_loop(name, plant, params, duration)) for name in names]
        take_turns(loops)
        if r:
            for name, loop in loops:
                out[name].append(1e3 * float(np.sum(loop.log.compute_time)))
    return out
