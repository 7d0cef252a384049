"""A robustness leaderboard: every controller against perturbation criteria, one at a time.

``irp6 leaderboard`` runs every entry (ctc-pd, computed-torque, mpc and hybrid under the
``paper`` and ``tuned`` sets, and the MPC linearised ``current`` and ``predicted``)
against each criterion of :data:`~irp6_mj.studies.leaderboard.criteria.CRITERIA` swept from
nominal to its maximum, judges every run by one success rule
(:mod:`~irp6_mj.studies.leaderboard.success`) and scores each entry by the share of successful
runs per criterion and overall (their mean). It writes ``leaderboard.json``,
``leaderboard.md`` and ``leaderboard.png``; each finished run is saved in ``runs/`` of
the output folder, so an interrupted leaderboard resumes.

The package, one concept per module:

* :mod:`~irp6_mj.studies.leaderboard.perturbations`: delay, velocity filter, torque lag and noise;
* :mod:`~irp6_mj.studies.leaderboard.pulses`: random perturbation torque pulses;
* :mod:`~irp6_mj.studies.leaderboard.criteria`: the criteria, their levels, :class:`Setup` (one run's perturbations);
* :mod:`~irp6_mj.studies.leaderboard.success`: the success rule and the scores;
* :mod:`~irp6_mj.studies.leaderboard.tasks`: entries, tasks and one run executed;
* :mod:`~irp6_mj.studies.leaderboard.study`: the spec, the plan, running and resuming;
* :mod:`~irp6_mj.studies.leaderboard.output`: JSON, markdown table, figure;
"""

from __future__ import annotations

from irp6_mj.studies.leaderboard.criteria import CRITERIA, CRITERION_NAMES, Criterion, Setup, setup_for
from irp6_mj.studies.leaderboard.output import figure, markdown, ranked_table, write_outputs
from irp6_mj.studies.leaderboard.perturbations import (
    ActuatorLag,
    MeasurementDelay,
    TorqueNoise,
    VelocityFilter,
)
from irp6_mj.studies.leaderboard.pulses import RandomPerturbations
from irp6_mj.studies.leaderboard.study import LeaderboardSpec, document, plan, run_leaderboard
from irp6_mj.studies.leaderboard.success import SUCCESS_RULE, TOL_FINAL_RAD, TOL_LIMIT_RAD, TRACKING_RULE, judge, scores
from irp6_mj.studies.leaderboard.tasks import Entry, Task, default_entries, execute_task, summarise_run

__all__ = [
    "CRITERIA",
    "CRITERION_NAMES",
    "SUCCESS_RULE",
    "TOL_FINAL_RAD",
    "TOL_LIMIT_RAD",
    "TRACKING_RULE",
    "ActuatorLag",
    "Criterion",
    "Entry",
    "LeaderboardSpec",
    "MeasurementDelay",
    "RandomPerturbations",
    "Setup",
    "Task",
    "TorqueNoise",
    "VelocityFilter",
    "default_entries",
    "document",
    "execute_task",
    "figure",
    "judge",
    "markdown",
    "plan",
    "ranked_table",
    "run_leaderboard",
    "scores",
    "setup_for",
    "summarise_run",
    "write_outputs",
]
