"""Robustness: model mismatch, faults, long runs, and running a study's runs in parallel.

``irp6 robustness`` runs every controller while the simulated plant differs from the
model the controllers were built on (their nominal model, ``controller_model``):

* a payload at the flange (default 0-5 kg),
* the joints' viscous friction scaled (default 0.5x-2x),
* every link's mass perturbed by up to +-20 % (seeded, ``--seeds`` draws per level),

one factor at a time, plus a few faults on the nominal plant (a torque pulse, noise on
the measured q and qd, failing QP solves for the QP controllers). It writes
``robustness.json`` (every run's metrics, per-level summaries, what each controller
tolerates), ``robustness.md`` (the table, also printed) and ``robustness.png``
(tracking error, torque and limit violation against the size of the mismatch, one line
per controller).

The runs are independent: they run on a local process pool (``--workers``) or, with
``--backend ray``, on a Ray cluster. Results are ordered by the study's grid, never by
completion, so both backends give the same numbers for the same seeds.

Every input (grid values, seeds, parameter files, ``--set`` values, the scenario) is
validated before the first simulation starts.

:func:`long_run` drives a controller back and forth between a scenario's poses for a
minute of simulated time (:class:`PeriodicTrajectory`), recording the tracking error
and the process memory cycle by cycle.

The package, one concept per module:

* :mod:`~irp6_mj.studies.robustness.spec`: the grid, the fault cases, the tolerance rule, :class:`StudySpec`;
* :mod:`~irp6_mj.studies.robustness.grid`: a study's grid from a TOML file;
* :mod:`~irp6_mj.studies.robustness.tasks`: the study as independent simulations, and one of them run;
* :mod:`~irp6_mj.studies.robustness.backends`: the local process pool and Ray;
* :mod:`~irp6_mj.studies.robustness.summary`: per-level summaries and tolerated mismatch;
* :mod:`~irp6_mj.studies.robustness.study`: :func:`run_study` and its :class:`StudyResult`;
* :mod:`~irp6_mj.studies.robustness.output`: table, figure, JSON;
* :mod:`~irp6_mj.studies.robustness.long_runs`: :class:`PeriodicTrajectory` and :func:`long_run`;
"""

from __future__ import annotations

from irp6_mj.studies.robustness.backends import BACKENDS, RAY_HINT, BackendError, check_backend, execute
from irp6_mj.studies.robustness.grid import load_grid
from irp6_mj.studies.robustness.long_runs import LongRunResult, PeriodicTrajectory, long_run
from irp6_mj.studies.robustness.output import (
    faults_table,
    figure,
    format_tolerance,
    mismatch_table,
    table,
    tolerance_table,
    write_json_strict,
    write_outputs,
)
from irp6_mj.studies.robustness.spec import (
    AXES,
    AXIS_KEYS,
    AXIS_LABELS,
    AXIS_NOMINAL,
    DEFAULT_FAULTS,
    DEFAULT_GRID,
    DEFAULT_SEEDS,
    QUICK_GRID,
    QUICK_SEEDS,
    TOL_EXCESS_RAD,
    TOL_RMS_ABS,
    TOL_RMS_FACTOR,
    StudySpec,
)
from irp6_mj.studies.robustness.study import TIMING_KEYS, StudyResult, run_study, strip_timing
from irp6_mj.studies.robustness.summary import summarise, tolerance
from irp6_mj.studies.robustness.tasks import Task, execute_task, limit_excess, plan

__all__ = [
    "AXES",
    "AXIS_KEYS",
    "AXIS_LABELS",
    "AXIS_NOMINAL",
    "BACKENDS",
    "DEFAULT_FAULTS",
    "DEFAULT_GRID",
    "DEFAULT_SEEDS",
    "QUICK_GRID",
    "QUICK_SEEDS",
    "RAY_HINT",
    "TIMING_KEYS",
    "TOL_EXCESS_RAD",
    "TOL_RMS_ABS",
    "TOL_RMS_FACTOR",
    "BackendError",
    "LongRunResult",
    "PeriodicTrajectory",
    "StudyResult",
    "StudySpec",
    "Task",
    "check_backend",
    "execute",
    "execute_task",
    "faults_table",
    "figure",
    "format_tolerance",
    "limit_excess",
    "load_grid",
    "long_run",
    "plan",
    "run_study",
    "strip_timing",
    "summarise",
    "mismatch_table",
    "table",
    "tolerance_table",
    "tolerance",
    "write_json_strict",
    "write_outputs",
]
