"""The leaderboard's tasks and spec on any arm (``irp6 leaderboard --robot``).

An arm that is not the IRp-6 gets the same three kinds of task as the IRp-6
(:data:`~irp6_mj.studies.leaderboard.tasks.IRP6_TASKS`), built from its own ``reach``
scenario (:func:`irp6_mj.simulation.scenarios.scenarios_for`: from its start pose to a
goal well inside every range, the move time from its torque limits):

* ``reach``: that move, then the goal held for :data:`SETTLE_HOLD_S` (the IRp-6's reach
  holds its goal 3.5 s), so every controller has time to settle;
* ``fast_reach``: the same move in :data:`FAST_SHARE` of the time;
* ``limits`` (the limit-keeping task, scored on its own): every joint with a range moves
  the way the reach moves it, to a goal :func:`limit_margin` inside the limit on that
  side, so overshoot leaves the range; joints without one move as in the reach; the move
  time from the torque limits (:func:`irp6_mj.simulation.arm_scenarios.move_time`). An
  arm none of whose joints has a range has no such task.

Entries are every controller under the arm's ``default`` set
(:func:`~irp6_mj.studies.leaderboard.tasks.default_entries`), and the criteria those the
arm can be perturbed by (:func:`~irp6_mj.studies.leaderboard.arms.not_applicable` names
the others and why).
"""

from __future__ import annotations

import numpy as np

from irp6_mj.studies.leaderboard.arms import ArmRef, arm_robot, not_applicable
from irp6_mj.studies.leaderboard.criteria import CRITERION_NAMES
from irp6_mj.studies.leaderboard.tasks import IRP6_TASKS, Task, default_entries

SETTLE_HOLD_S = 3.5
"""Time the goal is held after the move [s]."""
FAST_SHARE = 0.4
"""The fast reach's move time over the reach's [-] (the IRp-6's: 0.6 s of 1.5 s)."""
LIMIT_MARGIN_RAD = 0.05
"""Distance [rad or m] inside a limit of the limit-keeping task's goal (at most a tenth of the range)."""


def limit_margin(lo: float, hi: float) -> float:
    """The limit-keeping goal's distance inside the limit [rad or m]: :data:`LIMIT_MARGIN_RAD`,
    at most a tenth of the range."""
    return min(LIMIT_MARGIN_RAD, 0.1 * (hi - lo))


def _pose(q: np.ndarray) -> tuple[float, ...]:
    return tuple(float(x) for x in q)


def arm_tasks(ref: ArmRef) -> tuple[Task, ...]:
    """The arm's tasks (the IRp-6's :data:`~irp6_mj.studies.leaderboard.tasks.IRP6_TASKS` for the IRp-6)."""
    if ref.is_irp6:
        return IRP6_TASKS
    from irp6_mj.simulation.arm_scenarios import move_time
    from irp6_mj.simulation.scenarios import scenarios_for

    robot = arm_robot(ref)
    reach = scenarios_for(robot)["reach"]
    start, goal = np.asarray(reach.q_start, float), np.asarray(reach.q_goal, float)
    t_f = float(reach.t_f)
    name = robot.name
    tasks = [
        Task("reach", name, _pose(start), _pose(goal), t_f, t_f + SETTLE_HOLD_S, False,
             f"the arm's reach scenario in {t_f:.3g} s, the goal held {SETTLE_HOLD_S:g} s", ref),
        Task("fast_reach", name, _pose(start), _pose(goal), round(FAST_SHARE * t_f, 4), t_f + SETTLE_HOLD_S, False,
             f"the same move in {FAST_SHARE * t_f:.3g} s", ref),
    ]  # fmt: skip
    lim = robot.limits
    ranged = np.flatnonzero(lim.limited)
    if ranged.size:
        edge = goal.copy()
        for j in ranged:
            lo, hi = float(lim.q_min[j]), float(lim.q_max[j])
            m = limit_margin(lo, hi)
            edge[j] = hi - m if goal[j] >= start[j] else lo + m
        names = ", ".join(lim.names[j] for j in ranged)
        t_lim = round(float(move_time(robot, start, edge)), 4)
        tasks.append(Task("limits", name, _pose(start), _pose(edge), t_lim, t_lim + SETTLE_HOLD_S, True,
                          f"{names} move in {t_lim:.3g} s to goals {LIMIT_MARGIN_RAD:g} (or a tenth of the range) "
                          "inside their limits: overshoot leaves the range", ref))  # fmt: skip
    return tuple(tasks)


def arm_spec_fields(ref: ArmRef) -> dict[str, object]:
    """The :class:`~irp6_mj.studies.leaderboard.study.LeaderboardSpec` fields of an arm:
    its tasks, entries and the criteria it can be perturbed by."""
    if ref.is_irp6:
        return {}
    skipped = not_applicable(arm_robot(ref))
    return {"tasks": arm_tasks(ref), "entries": default_entries(ref),
            "criteria": tuple(c for c in CRITERION_NAMES if c not in skipped)}  # fmt: skip
