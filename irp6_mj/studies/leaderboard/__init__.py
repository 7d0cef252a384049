"""A robustness leaderboard: every controller against perturbation criteria, one at a time,
on tasks every controller can do at nominal.

``irp6 leaderboard`` runs every entry (ctc-pd, computed-torque, mpc and hybrid under the
``paper`` and ``tuned`` sets, and the MPC linearised ``current`` and ``predicted``) on each
task of :data:`~irp6_mj.studies.leaderboard.tasks.IRP6_TASKS` (a reach, a fast reach, and
the limit-keeping task, scored on its own): once at nominal, then against each criterion
of :data:`~irp6_mj.studies.leaderboard.criteria.CRITERIA` from its first level off nominal
to its maximum. Every run is judged by the one success rule
(:data:`~irp6_mj.studies.leaderboard.success.SUCCESS_RULE`); identical entries are merged;
each row that passes a task at nominal is scored there by its share of successful runs
per criterion and overall, with 95 % bootstrap intervals, its tolerance per criterion,
and ranked with its ties. It writes ``leaderboard.json``, ``.md``, ``.csv`` (one row per
run) and the figures; each finished run is saved in ``runs/`` of the output folder as a
record that checks its own key, fingerprint and values, so an interrupted leaderboard
resumes and a stale or damaged record is run again.

The package, one concept per module:

* :mod:`~irp6_mj.studies.leaderboard.perturbations`: delay, velocity filter, torque lag and noise;
* :mod:`~irp6_mj.studies.leaderboard.pulses`: random perturbation torque pulses;
* :mod:`~irp6_mj.studies.leaderboard.criteria`: the criteria, their levels, :class:`Setup` (one run's perturbations);
* :mod:`~irp6_mj.studies.leaderboard.success`: the success rule;
* :mod:`~irp6_mj.studies.leaderboard.tasks`: entries, tasks (a move on an arm) and one run executed;
* :mod:`~irp6_mj.studies.leaderboard.arms`: the arm a leaderboard runs on (:class:`ArmRef`, its
  identity in the run keys) and its perturbed plants;
* :mod:`~irp6_mj.studies.leaderboard.arm_tasks`: the tasks, rows and criteria of any arm (``--robot``);
* :mod:`~irp6_mj.studies.leaderboard.across`: the table across arms (``--robots``);
* :mod:`~irp6_mj.studies.leaderboard.records`: content keys, the fingerprint, records checked on resume;
* :mod:`~irp6_mj.studies.leaderboard.stats`: bootstrap intervals and the ranking with ties;
* :mod:`~irp6_mj.studies.leaderboard.scoring`: merging, nominal table, scores, the per-run rows;
* :mod:`~irp6_mj.studies.leaderboard.pool`: the worker pool that stops when asked;
* :mod:`~irp6_mj.studies.leaderboard.study`: the spec, the plan, running and resuming;
* :mod:`~irp6_mj.studies.leaderboard.output`: JSON, markdown (and the README's section), CSV;
* :mod:`~irp6_mj.studies.leaderboard.figure`: the figures.
"""

from __future__ import annotations

from irp6_mj.studies.leaderboard.across import across_document, across_markdown
from irp6_mj.studies.leaderboard.arm_tasks import arm_tasks
from irp6_mj.studies.leaderboard.arms import ArmRef, arm_robot, not_applicable, perturbed_arm
from irp6_mj.studies.leaderboard.criteria import CRITERIA, CRITERION_NAMES, Criterion, Setup, setup_for
from irp6_mj.studies.leaderboard.output import csv_text, markdown, ranked_table, readme_section, write_outputs
from irp6_mj.studies.leaderboard.perturbations import (
    ActuatorLag,
    MeasurementDelay,
    TorqueNoise,
    VelocityFilter,
)
from irp6_mj.studies.leaderboard.pool import available_cores, check_workers
from irp6_mj.studies.leaderboard.pulses import RandomPerturbations
from irp6_mj.studies.leaderboard.records import check_record, content_key, fingerprint, load_records
from irp6_mj.studies.leaderboard.scoring import CSV_COLUMNS, document, merge_entries
from irp6_mj.studies.leaderboard.stats import interval, rank
from irp6_mj.studies.leaderboard.study import LeaderboardSpec, plan, run_leaderboard
from irp6_mj.studies.leaderboard.success import CLAUSES, SUCCESS_RULE, TOL_LIMIT_RAD, TOL_SETTLE_RAD, judge
from irp6_mj.studies.leaderboard.tasks import IRP6_TASKS, Entry, Run, Task, default_entries, execute_task, summarise_run

__all__ = [
    "CLAUSES",
    "CRITERIA",
    "CRITERION_NAMES",
    "CSV_COLUMNS",
    "IRP6_TASKS",
    "SUCCESS_RULE",
    "TOL_LIMIT_RAD",
    "TOL_SETTLE_RAD",
    "ActuatorLag",
    "ArmRef",
    "Criterion",
    "Entry",
    "LeaderboardSpec",
    "MeasurementDelay",
    "RandomPerturbations",
    "Run",
    "Setup",
    "Task",
    "TorqueNoise",
    "VelocityFilter",
    "across_document",
    "across_markdown",
    "arm_robot",
    "arm_tasks",
    "available_cores",
    "check_record",
    "check_workers",
    "content_key",
    "csv_text",
    "default_entries",
    "document",
    "execute_task",
    "fingerprint",
    "interval",
    "judge",
    "load_records",
    "markdown",
    "merge_entries",
    "not_applicable",
    "perturbed_arm",
    "plan",
    "rank",
    "ranked_table",
    "readme_section",
    "run_leaderboard",
    "setup_for",
    "summarise_run",
    "write_outputs",
]
