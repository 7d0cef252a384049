"""``irp6 bench``: execution-time measurements on the ``paper`` scenario, in one run.

What is measured (all on the same machine, in one process, after a warm-up):

* per control step, the controller's compute time (median and 99th percentile over the
  run's steps, from :attr:`RunLog.compute_time <irp6_mj.simulation.run_log.RunLog>`) of CTC-PD,
  computed torque, MPC and the hybrid;
* the MPC's QP solve alone: every call of the QP backend's ``solve`` (the classes of
  :mod:`irp6_mj.control.mpc.backends`), timed by a shim installed around the method for one
  extra run of the MPC (and one of the hybrid) and removed afterwards. The step-time runs
  carry no shim;
* one call of the MuJoCo dynamics terms (:class:`~irp6_mj.model.dynamics.MujocoDynamics`,
  ``validate=False``, the controllers' hot path) and one of the analytic Newton-Euler
  (:class:`~irp6_mj.model.rne.AnalyticDynamics`), each call timed on its own at random states;
* the whole ``paper`` run of each controller as a real-time factor, simulated seconds
  per wall-clock second of :meth:`ClosedLoop.run <irp6_mj.simulation.closed_loop.ClosedLoop.run>`
  (physics, controller, logging: what :func:`irp6_mj.simulation.runner.run` reports as
  ``wall_time_s``, the run built as it builds it); beside it the factor by this thread's
  CPU time (free of time slices lost to other processes: on a shared machine a 4 ms
  slice is a large part of a 10 ms run) and the end-to-end factor including the
  construction of controller and loop;
* rendering throughput at 640 x 480 (:func:`irp6_mj.studies.bench.render_speed.render_fps`, the video
  pipeline with ghost and overlay, encoder excluded);
* the hybrid's total controller time over the MPC's (and the other ratios the paper's
  execution times allow, Reading 22);
* yardsticks of the machine and peers on the fixed-model MPC's own QPs, in the same run
  (:mod:`~irp6_mj.studies.bench.yardsticks`, :mod:`~irp6_mj.studies.bench.peers`), so that
  the targets are ratios that hold on a faster or slower machine; every step's p50, p99,
  p99.9, max and its misses of a 1 ms deadline (count, longest run in a row). The four
  step targets (the fixed-model step over DAQP warm and over one dynamics-terms call, the
  successive step over the fixed one and over that call) are taken in lockstep
  (:func:`~irp6_mj.studies.bench.timing.lockstep_rounds`): each round runs one closed loop
  per linearisation, in turn a few dozen control steps each, DAQP warm on the fixed-model
  loop's QPs after each of its chunks and the dynamics-terms calls after each of the
  successive loop's; a target's value is the median over rounds of the round's ratio, so
  that a machine whose speed drifts from second to second moves both sides of a ratio alike.

The controllers run round-robin, one run of each per repeat, so load from other
processes falls on all of them alike; medians over repeats are reported with their
spread (minimum and maximum over repeats). :func:`run_bench` returns the JSON object,
:func:`bench_table` the markdown table, :func:`performance_markdown` the README
"Performance" section. Targets (:data:`TARGETS`) are recorded as pass / fail, never
asserted: timings depend on the machine and its load.

The package, one concept per module:

* :mod:`~irp6_mj.studies.bench.settings`: the controllers, scenario and sizes of a bench;
* :mod:`~irp6_mj.studies.bench.machine`: the machine, its BLAS and its thread count;
* :mod:`~irp6_mj.studies.bench.loop`: the closed loop every timed run steps;
* :mod:`~irp6_mj.studies.bench.timing`: the timed pieces (a whole run, the QP shim, single calls, the lockstep rounds);
* :mod:`~irp6_mj.studies.bench.measure`: :func:`run_bench`, the bench JSON object;
* :mod:`~irp6_mj.studies.bench.stats`: medians, percentiles and spreads over repeats;
* :mod:`~irp6_mj.studies.bench.yardsticks`: ``mj_step``, a Cholesky solve and the step's
  matrix-vector products, timed in the same run;
* :mod:`~irp6_mj.studies.bench.peers`: the fixed-model MPC's QPs, and DAQP (cold, warm),
  quadprog, OSQP, Clarabel, ProxQP and PIQP timed on them (those installed);
* :mod:`~irp6_mj.studies.bench.targets`: :data:`TARGETS` (ratios to those, and the 1 ms
  deadline), :func:`target_ratios` and :func:`evaluate_targets`;
* :mod:`~irp6_mj.studies.bench.report`: the markdown tables;
* :mod:`~irp6_mj.studies.bench.performance`: the README section.
"""

from __future__ import annotations

from irp6_mj.studies.bench.machine import blas_info, limit_blas_threads, machine_info
from irp6_mj.studies.bench.measure import run_bench
from irp6_mj.studies.bench.performance import (
    PAPER_CLAIMED_SAVING,
    PAPER_EXECUTION_TIME_S,
    machine_line,
    performance_markdown,
)
from irp6_mj.studies.bench.report import bench_table
from irp6_mj.studies.bench.settings import BENCH_CONTROLLERS, FULL, QUICK, RENDER_SIZE, SCENARIO
from irp6_mj.studies.bench.targets import TARGETS, evaluate_targets, target_ratios
from irp6_mj.studies.bench.timing import time_qp_solves

__all__ = [
    "BENCH_CONTROLLERS",
    "FULL",
    "PAPER_CLAIMED_SAVING",
    "PAPER_EXECUTION_TIME_S",
    "QUICK",
    "RENDER_SIZE",
    "SCENARIO",
    "TARGETS",
    "bench_table",
    "blas_info",
    "evaluate_targets",
    "limit_blas_threads",
    "machine_info",
    "machine_line",
    "performance_markdown",
    "run_bench",
    "target_ratios",
    "time_qp_solves",
]
