"""Metrics of one run (the keys of ``metrics.json``)."""

from __future__ import annotations

from typing import Any

import numpy as np

from irp6_mj.errors import ParameterError
from irp6_mj.model.params import limit_violation
from irp6_mj.model.robots import IRP6
from irp6_mj.simulation.run_log import RunLog
from irp6_mj.simulation.scenarios import Scenario


def _median_p99(x: np.ndarray) -> dict[str, float]:
    if x.size == 0:
        return {"median": 0.0, "p99": 0.0}
    return {"median": float(np.median(x)), "p99": float(np.percentile(x, 99.0))}


def _median_max(x: np.ndarray) -> dict[str, float]:
    if x.size == 0:
        return {"median": 0.0, "max": 0.0}
    return {"median": float(np.median(x)), "max": float(np.max(x))}


def _joint_list(x: np.ndarray) -> list[float]:
    return [float(v) for v in x]


TRACKING_FLOOR_RAD = 1e-3
"""A joint's clipped-reference RMS error below this counts as this in
:func:`clipped_tracking` [rad] (a joint tracked to the solver's noise does not dominate)."""


def clipped_tracking(rms_clipped: list[float] | np.ndarray) -> float:
    """The tracking score of a run [rad]: the root mean square over joints of each joint's
    RMS error against the reference clipped to Table 1 (``rms_error_clipped_rad``), each at
    least :data:`TRACKING_FLOOR_RAD`.

    .. math:: \\sqrt{\\tfrac1n \\sum_j \\max(e_j, e_{floor})^2}
    """
    e = np.maximum(np.asarray(rms_clipped, float), TRACKING_FLOOR_RAD)
    return float(np.sqrt(np.mean(e**2)))


def compute_metrics(
    log: RunLog,
    scenario: Scenario,
    controller: str,
    *,
    status: str,
    wall_time_s: float,
    qp_fallbacks: int = 0,
    qp_solver: str | None = None,
    params: str = "paper",
    robot: str = IRP6,
    extra: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Summarise a run. Errors are measured against q_d, limits against the arm's
    (``log.limits``: eq. 5 and Table 1 on the IRp-6; a joint without a range is never in
    violation).

    The run's arm: ``robot`` (its name), ``joint_names`` and ``torque_limit_nm`` (its
    joints' torque limits, eq. 5 on the IRp-6).

    Per-joint lists (one entry per joint of ``log.limits``, named in ``joint_names``):
    ``rms_error_rad``, ``rms_error_clipped_rad`` (against
    q_d clipped to Table 1: a joint whose goal lies beyond its range is judged against its
    limit), ``max_error_rad``, ``final_error_rad``
    (|q_d - q| after the last step), ``overshoot_rad`` (furthest travel past the goal in
    the direction of the move), ``max_abs_torque_nm`` and ``rms_torque_nm`` (applied),
    ``saturation_fraction`` (share of steps whose command exceeded eq. 5),
    ``limit_violation_max_rad`` and ``limit_violation_time_s`` (outside Table 1),
    ``limit_violation_after_entry_rad`` (largest violation after the joint first lay inside
    its Table 1 range; ``None`` if it never did: what the controller does) and
    ``limit_violation_at_start_rad`` (the start pose's own violation at t = 0: what the
    scenario brings); and ``tracking_clipped_rad``, :func:`clipped_tracking` of
    ``rms_error_clipped_rad``.

    Args:
        log: the run's samples.
        scenario: the scenario that was run.
        controller: controller name.
        status: ``"ok"`` or ``"diverged"``.
        wall_time_s: wall-clock time of the whole run [s].
        qp_fallbacks: QP solves that fell back to a safe input.
        qp_solver: QP backend used (``None`` for controllers without a QP).
        params: parameter-set name.
        robot: the arm's name (:attr:`~irp6_mj.model.robots.Robot.name`).
        extra: further keys to merge in.

    Raises:
        ParameterError: if the log's samples and its limits name different numbers of joints.
    """
    lim = log.limits
    limit, q_min, q_max, n = lim.torque_limit, lim.q_min, lim.q_max, lim.n
    if np.shape(log.q)[1:] != (n,):
        raise ParameterError(f"the log has samples of shape {np.shape(log.q)} but limits of {n} joints "
                             f"{list(lim.names)}; expected (K, {n})")  # fmt: skip
    K = log.t.size
    Ts = float(log.t[1] - log.t[0]) if K > 1 else 0.0
    if K == 0:
        zeros = [0.0] * n
        per_joint = dict.fromkeys(
            ("rms_error_rad", "rms_error_clipped_rad", "max_error_rad", "final_error_rad", "overshoot_rad", "max_abs_torque_nm",
             "saturation_fraction", "limit_violation_max_rad", "limit_violation_time_s", "rms_torque_nm",
             "limit_violation_at_start_rad"),
            zeros)  # fmt: skip
        per_joint["limit_violation_after_entry_rad"] = [None] * n
    else:
        e = log.q_d - log.q  # (K, n)
        e_clipped = np.clip(log.q_d, q_min, q_max) - log.q
        delta = scenario.q_goal - scenario.q_start
        direction = np.where(delta >= 0, 1.0, -1.0)
        past_goal = direction * (log.q - scenario.q_goal)  # > 0: beyond the goal
        after = log.t >= scenario.t_f
        overshoot = np.max(np.maximum(past_goal, 0.0), axis=0)
        still = delta == 0
        if np.any(still) and np.any(after):
            overshoot[still] = np.max(np.abs(log.q[after][:, still] - scenario.q_goal[still]), axis=0)
        violation = limit_violation(log.q, q_min, q_max)
        saturated = np.abs(log.tau_cmd) > limit * (1 + 1e-12)
        final_e = scenario.trajectory()(log.t[-1] + Ts).q - log.q_final
        inside = violation == 0.0
        after_entry: list[float | None] = []
        for j in range(n):
            first = int(np.argmax(inside[:, j])) if np.any(inside[:, j]) else None
            after_entry.append(None if first is None else float(np.max(violation[first:, j])))
        per_joint = {
            "rms_error_rad": _joint_list(np.sqrt(np.mean(e**2, axis=0))),
            "rms_error_clipped_rad": _joint_list(np.sqrt(np.mean(e_clipped**2, axis=0))),
            "max_error_rad": _joint_list(np.max(np.abs(e), axis=0)),
            "final_error_rad": _joint_list(np.abs(final_e)),
            "overshoot_rad": _joint_list(overshoot),
            "max_abs_torque_nm": _joint_list(np.max(np.abs(log.tau), axis=0)),
            "saturation_fraction": _joint_list(np.mean(saturated, axis=0)),
            "limit_violation_max_rad": _joint_list(np.max(violation, axis=0)),
            "limit_violation_time_s": _joint_list(Ts * np.sum(violation > 0, axis=0)),
            "limit_violation_after_entry_rad": after_entry,
            "limit_violation_at_start_rad": _joint_list(violation[0]),
            "rms_torque_nm": _joint_list(np.sqrt(np.mean(log.tau**2, axis=0))),
        }
    ct_us = log.compute_time * 1e6
    solved = log.qp_iterations[log.qp_iterations > 0]
    out: dict[str, Any] = {
        "controller": controller,
        "scenario": scenario.name,
        "robot": robot,
        "joint_names": list(lim.names),
        "torque_limit_nm": _joint_list(limit),
        "params": params,
        "status": status,
        "duration_s": float(K * Ts),
        **per_joint,
        "tracking_clipped_rad": clipped_tracking(per_joint["rms_error_clipped_rad"]),
        "controller_time_us": _median_p99(ct_us),
        "controller_time_total_s": float(np.sum(log.compute_time)),
        "wall_time_s": float(wall_time_s),
        "qp_solver": qp_solver,
        "qp_fallbacks": int(qp_fallbacks),
        "qp_iterations": _median_max(solved.astype(float)) if qp_solver else None,
        "qp_solved_steps": int(solved.size) if qp_solver else 0,
    }
    if extra:
        out.update(extra)
    return out
