"""Every per-joint metric on a small hand-made log whose answers are known."""

from __future__ import annotations

import numpy as np
import pytest

from irp6_mj.closed_loop import RunLog
from irp6_mj.metrics import compute_metrics
from irp6_mj.params import PAPER
from irp6_mj.scenarios import Scenario

K = 4
TS = 0.5


def _scenario() -> Scenario:
    q_start = np.zeros(6)
    q_goal = np.array([1.0, -1.0, 0.0, 0.5, 0.0, 0.0])
    # t_f = 1 s: steps at t = 1.0 and 1.5 s are "after" the move.
    return Scenario(name="hand-made", q_start=q_start, q_goal=q_goal, t_f=1.0, duration=K * TS)


def _log() -> RunLog:
    t = TS * np.arange(K)
    q_d = np.zeros((K, 6))
    q = np.zeros((K, 6))
    # Joint 1: errors 0.1, -0.2, 0.2, 0.1 (q_d - q) and travel past the goal of 1.0 by 0.3.
    q_d[:, 0] = [0.5, 0.8, 1.0, 1.0]
    q[:, 0] = [0.4, 1.0, 0.8, 1.3 - 0.4]  # 0.9 at the end: no overshoot there, 1.0 at k=1 is not past
    q[1, 0] = 1.3  # past the goal by 0.3 at k = 1
    q_d[1, 0] = 1.1  # error -0.2
    # Joint 4 (index 3): outside Table 1 (|q| <= pi/2) at the start, inside, then out by 0.05.
    q[:, 3] = [-np.pi / 2 - 0.4, 0.0, np.pi / 2 + 0.05, 0.2]
    q_d[:, 3] = q[:, 3]
    # Joint 6 (index 5): never inside its range (|q| <= pi).
    q[:, 5] = [np.pi + 0.1] * K
    q_d[:, 5] = q[:, 5]
    tau_cmd = np.zeros((K, 6))
    tau_cmd[:, 1] = [100.0, 300.0, -260.0, 0.0]  # joint 2, limit 250: saturated at k = 1, 2
    tau = np.clip(tau_cmd, -PAPER.torque_limit, PAPER.torque_limit)
    return RunLog(t=t, q=q, qd=np.zeros((K, 6)), q_d=q_d, qd_d=np.zeros((K, 6)), tau_cmd=tau_cmd, tau=tau,
                  compute_time=np.array([1e-6, 2e-6, 3e-6, 4e-6]), qp_iterations=np.zeros(K, dtype=np.int64),
                  q_final=q[-1].copy(), qd_final=np.zeros(6))  # fmt: skip


@pytest.fixture(scope="module")
def metrics():
    return compute_metrics(_log(), _scenario(), "test", status="ok", wall_time_s=0.1)


def test_tracking_errors(metrics):
    e = np.array([0.1, -0.2, 0.2, 0.1])  # joint 1: q_d - q
    assert metrics["rms_error_rad"][0] == pytest.approx(np.sqrt(np.mean(e**2)))
    assert metrics["rms_error_rad"][0] != pytest.approx(np.mean(np.abs(e)))  # not the mean absolute error
    assert metrics["max_error_rad"][0] == pytest.approx(0.2)
    assert metrics["rms_error_rad"][1] == 0.0 and metrics["max_error_rad"][3] == 0.0
    # final error: q_d one step after the last sample (the goal, held) minus q_final
    assert metrics["final_error_rad"][0] == pytest.approx(1.0 - 0.9)
    assert metrics["final_error_rad"][1] == pytest.approx(1.0)  # joint 2 never moved toward -1


def test_overshoot(metrics):
    assert metrics["overshoot_rad"][0] == pytest.approx(0.3)  # 1.3 against the goal 1.0
    assert metrics["overshoot_rad"][1] == 0.0  # moved nowhere past -1
    # A joint that should stay put: the largest distance from its goal after t_f.
    assert metrics["overshoot_rad"][2] == 0.0


def test_torque_metrics(metrics):
    assert metrics["saturation_fraction"][1] == pytest.approx(0.5)  # 2 of 4 steps beyond 250 N m
    assert metrics["saturation_fraction"][0] == 0.0
    assert metrics["max_abs_torque_nm"][1] == pytest.approx(250.0)  # applied, saturated
    applied = np.array([100.0, 250.0, -250.0, 0.0])
    assert metrics["rms_torque_nm"][1] == pytest.approx(np.sqrt(np.mean(applied**2)))


def test_limit_violation(metrics):
    assert metrics["limit_violation_max_rad"][3] == pytest.approx(0.4)  # the start, outside
    assert metrics["limit_violation_time_s"][3] == pytest.approx(2 * TS)  # k = 0 and k = 2
    assert metrics["limit_violation_after_entry_rad"][3] == pytest.approx(0.05)  # k = 2, after entering at k = 1
    assert metrics["limit_violation_after_entry_rad"][0] == 0.0
    assert metrics["limit_violation_after_entry_rad"][5] is None  # never inside
    assert metrics["limit_violation_max_rad"][5] == pytest.approx(0.1)


def test_run_facts(metrics):
    assert metrics["duration_s"] == pytest.approx(K * TS)
    assert metrics["controller_time_total_s"] == pytest.approx(1e-5)
    assert metrics["status"] == "ok" and metrics["qp_solver"] is None and metrics["qp_solved_steps"] == 0
