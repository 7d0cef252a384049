"""Every per-joint metric on small hand-made logs whose answers are known."""

from __future__ import annotations

import numpy as np
import pytest

from irp6_mj.model.params import PAPER
from irp6_mj.simulation.metrics import clipped_tracking, compute_metrics
from irp6_mj.simulation.run_log import RunLog
from irp6_mj.simulation.scenarios import Scenario

TS = 0.4
T_F = 0.8  # the samples at t = 0.8 and 1.2 s are after the move
PER_JOINT = ("rms_error_rad", "rms_error_clipped_rad", "max_error_rad", "final_error_rad", "overshoot_rad", "max_abs_torque_nm",
             "saturation_fraction", "limit_violation_max_rad", "limit_violation_time_s", "rms_torque_nm")  # fmt: skip


def _scenario() -> Scenario:
    q_start = np.array([0.0, 0.0, 0.1, -0.8, 0.0, 0.0])
    q_goal = np.array([1.0, -1.0, 0.1, 0.5, 0.5, 0.0])  # joints 3 and 6 stay put
    return Scenario(name="hand-made", q_start=q_start, q_goal=q_goal, t_f=T_F, duration=4 * TS)


def _log(K: int = 4) -> RunLog:
    q = np.zeros((4, 6))
    q_d = np.zeros((4, 6))
    q_d[:, 0] = [0.5, 1.1, 1.0, 1.0]
    q[:, 0] = [0.4, 1.3, 0.8, 0.9]  # joint 1: errors 0.1, -0.2, 0.2, 0.1; 0.3 past its goal at k = 1
    q[:, 1] = [0.0, -0.5, -1.2, -1.0]  # joint 2 (moving down): 0.2 past its goal at k = 2
    q[:, 2] = [0.3, 0.1, 0.17, 0.1]  # joint 3 stays put at 0.1: 0.07 off at t = t_f, 0.2 before
    q[:, 3] = [-np.pi / 2 - 0.4, 0.0, np.pi / 2 + 0.05, 0.2]  # joint 4: out, in, out by 0.05, in
    q[:, 4] = [0.0, 0.3, 0.6, 0.5]  # joint 5 (moving up by 0.5): 0.1 past its goal at k = 2
    q[:, 5] = np.pi + 0.1  # joint 6: never inside +-pi
    for j in range(1, 6):
        q_d[:, j] = q[:, j]
    tau_cmd = np.zeros((4, 6))
    tau_cmd[:, 1] = [100.0, 300.0, -260.0, 0.0]  # joint 2, limit 250: saturated at k = 1, 2
    tau_cmd[:, 2] = [250.0, 250.0 * (1 + 5e-13), 250.0 * (1 + 1e-12), 0.0]  # joint 3: at the limit, round-off
    tau = np.clip(tau_cmd, -PAPER.torque_limit, PAPER.torque_limit)
    return RunLog(t=TS * np.arange(K), q=q[:K], qd=np.zeros((K, 6)), q_d=q_d[:K], qd_d=np.zeros((K, 6)),
                  tau_cmd=tau_cmd[:K], tau=tau[:K], compute_time=np.array([1e-6, 2e-6, 3e-6, 4e-6])[:K],
                  qp_iterations=np.zeros(K, dtype=np.int64), q_final=q[K - 1].copy(), qd_final=np.zeros(6))  # fmt: skip


def _metrics(log: RunLog | None = None, **kwargs):
    return compute_metrics(_log() if log is None else log, _scenario(), "test", status="ok", wall_time_s=0.1, **kwargs)


def test_tracking_errors():
    m = _metrics()
    e = np.array([0.1, -0.2, 0.2, 0.1])  # joint 1: q_d - q
    assert m["rms_error_rad"][0] == pytest.approx(np.sqrt(np.mean(e**2)))
    assert m["rms_error_rad"][0] != pytest.approx(np.mean(np.abs(e)))  # not the mean absolute error
    assert m["max_error_rad"][0] == pytest.approx(0.2)
    assert m["rms_error_rad"][1:] == [0.0] * 5 and m["max_error_rad"][3] == 0.0
    # Final error: q_d one step after the last sample (t = 1.6 s: the goal, held) minus q_final.
    assert m["final_error_rad"] == pytest.approx([0.1, 0.0, 0.0, 0.3, 0.0, np.pi + 0.1])


def test_tracking_against_the_clipped_reference():
    """The error against q_d clipped to Table 1: joint 1's reference lies inside (the same
    RMS); with joint 4's reference moved beyond its upper limit pi/2, its error is measured
    against the limit; the score is the RMS over joints, each at least 1 mrad."""
    log = _log()
    log.q_d[:, 3] = np.pi  # beyond q_max = pi/2: judged against pi/2
    m = _metrics(log)
    e1 = np.array([0.1, -0.2, 0.2, 0.1])
    e4 = np.pi / 2 - log.q[:, 3]
    assert m["rms_error_clipped_rad"][0] == pytest.approx(np.sqrt(np.mean(e1**2)))
    assert m["rms_error_clipped_rad"][3] == pytest.approx(np.sqrt(np.mean(e4**2)))
    assert m["rms_error_rad"][3] == pytest.approx(np.sqrt(np.mean((np.pi - log.q[:, 3]) ** 2)))
    # joint 6 sits at pi + 0.1 beyond its limit pi, with q_d = q: clipped, 0.1 off.
    assert m["rms_error_clipped_rad"][5] == pytest.approx(0.1)
    per = np.maximum(np.array(m["rms_error_clipped_rad"]), 1e-3)
    assert m["tracking_clipped_rad"] == pytest.approx(np.sqrt(np.mean(per**2)))
    assert clipped_tracking([0.0] * 6) == pytest.approx(1e-3)
    assert clipped_tracking([0.003, 0.004]) == pytest.approx(np.sqrt((9e-6 + 16e-6) / 2))


def test_final_error_of_a_run_stopped_mid_move():
    """Two samples (t = 0, 0.4 s): the final error is against q_d at t = 0.8 s."""
    m = _metrics(_log(K=2))
    q_d_next = _scenario().trajectory()(2 * TS).q
    assert m["final_error_rad"] == pytest.approx(np.abs(q_d_next - _log(K=4).q[1]).tolist())
    assert m["duration_s"] == pytest.approx(2 * TS)
    # No sample after t_f: a joint that stays put counts its travel in the direction of
    # "up" (delta = 0 reads as a non-negative move): joint 3 went 0.3 -> 0.1 around 0.1.
    assert m["overshoot_rad"][2] == pytest.approx(0.2)


def test_a_single_sample_has_no_period():
    m = _metrics(_log(K=1))
    assert m["duration_s"] == 0.0 and m["limit_violation_time_s"] == [0.0] * 6


def test_overshoot():
    m = _metrics()
    assert m["overshoot_rad"][0] == pytest.approx(0.3)  # 1.3 against the goal 1.0
    assert m["overshoot_rad"][1] == pytest.approx(0.2)  # -1.2 against the goal -1.0
    assert m["overshoot_rad"][2] == pytest.approx(0.07)  # held joint: its largest offset from t_f on
    assert m["overshoot_rad"][3] == pytest.approx(np.pi / 2 + 0.05 - 0.5)  # moving up from -0.8 to 0.5
    assert m["overshoot_rad"][4] == pytest.approx(0.1)  # moving up by 0.5 (less than 1)
    assert m["overshoot_rad"][5] == pytest.approx(np.pi + 0.1)


def test_torque_metrics():
    m = _metrics()
    assert m["saturation_fraction"] == pytest.approx([0.0, 0.5, 0.0, 0.0, 0.0, 0.0])  # beyond eq. 5 only
    assert m["max_abs_torque_nm"] == pytest.approx([0.0, 250.0, 250.0, 0.0, 0.0, 0.0])  # applied
    applied = np.array([100.0, 250.0, -250.0, 0.0])
    assert m["rms_torque_nm"][1] == pytest.approx(np.sqrt(np.mean(applied**2)))


def test_limit_violation():
    m = _metrics()
    assert m["limit_violation_max_rad"] == pytest.approx([0.0, 0.0, 0.0, 0.4, 0.0, 0.1])
    assert m["limit_violation_time_s"] == pytest.approx([0.0, 0.0, 0.0, 2 * TS, 0.0, 4 * TS])
    after = m["limit_violation_after_entry_rad"]
    assert after[3] == pytest.approx(0.05) and after[0] == 0.0  # joint 4 entered at k = 1
    assert after[5] is None  # never inside
    # What the start pose brings (t = 0), apart from what the controller does.
    assert m["limit_violation_at_start_rad"] == pytest.approx([0.0, 0.0, 0.0, 0.4, 0.0, 0.1])


def test_run_facts():
    m = _metrics()
    assert m["duration_s"] == pytest.approx(4 * TS)
    assert m["controller_time_total_s"] == pytest.approx(1e-5)
    assert m["status"] == "ok" and m["qp_solver"] is None and m["qp_solved_steps"] == 0
    assert m["qp_iterations"] is None and m["qp_fallbacks"] == 0 and m["params"] == "paper"
    assert m["controller"] == "test" and m["scenario"] == "hand-made" and m["wall_time_s"] == 0.1
    # controller time 1, 2, 3, 4 us: median 2.5, p99 by linear interpolation 3.97
    assert m["controller_time_us"]["median"] == pytest.approx(2.5, rel=1e-12)
    assert m["controller_time_us"]["p99"] == pytest.approx(3.97, rel=1e-12)


def test_qp_statistics_count_only_the_solved_steps():
    log = _log()
    log.qp_iterations[:] = [0, 1, 0, 8]
    m = _metrics(log, qp_fallbacks=2, qp_solver="daqp", params="tuned", extra={"note": 1})
    assert m["qp_iterations"] == {"median": 4.5, "max": 8.0}
    assert m["qp_solved_steps"] == 2 and m["qp_fallbacks"] == 2 and m["qp_solver"] == "daqp"
    assert m["params"] == "tuned" and m["note"] == 1
    log.qp_iterations[:] = [0, 0, 5, 0]
    assert _metrics(log, qp_solver="daqp")["qp_iterations"] == {"median": 5.0, "max": 5.0}
    log.qp_iterations[:] = 0
    assert _metrics(log, qp_solver="daqp")["qp_iterations"] == {"median": 0.0, "max": 0.0}
    log.qp_iterations[:] = [0, 3, 0, 0]
    assert _metrics(log)["qp_solved_steps"] == 0  # no solver: no QP statistics


def test_a_run_without_steps():
    empty = _log(K=0)
    m = _metrics(empty)
    assert m["duration_s"] == 0.0
    for key in PER_JOINT:
        assert m[key] == [0.0] * 6, key
    assert m["limit_violation_after_entry_rad"] == [None] * 6
    assert m["limit_violation_at_start_rad"] == [0.0] * 6
    assert m["controller_time_us"] == {"median": 0.0, "p99": 0.0}
    assert set(m) == set(_metrics()), "an empty run has the keys of any other"


def test_a_reference_below_the_lower_limit_is_judged_against_that_limit():
    """rms_error_clipped_rad clips q_d to Table 1 on both sides: with joint 4's reference
    moved below its lower limit -pi/2, its error is measured against -pi/2 (the plain RMS
    error still against the reference)."""
    log = _log()
    log.q_d[:, 3] = -np.pi  # below q_min = -pi/2
    m = _metrics(log)
    e4 = -np.pi / 2 - log.q[:, 3]
    assert m["rms_error_clipped_rad"][3] == pytest.approx(np.sqrt(np.mean(e4**2)))
    assert m["rms_error_rad"][3] == pytest.approx(np.sqrt(np.mean((-np.pi - log.q[:, 3]) ** 2)))


def test_metrics_read_the_sampling_period_not_the_start_time():
    """A log whose clock starts later (times shifted by 10 s) has the same durations (they
    come from the period between samples, not from the first sample's time) and the same
    errors against its own desired samples (overshoot, judged from the scenario's t_f on,
    does depend on the time)."""
    from dataclasses import replace

    log = _log()
    shifted = replace(log, t=log.t + 10.0)
    a, b = _metrics(log), _metrics(shifted)
    assert b["duration_s"] == pytest.approx(4 * TS)
    assert b["limit_violation_time_s"] == pytest.approx(a["limit_violation_time_s"])
    for key in ("rms_error_rad", "max_error_rad", "saturation_fraction", "limit_violation_max_rad"):
        assert b[key] == a[key], key


def test_a_log_for_other_joints_than_the_limits_is_refused_in_one_line():
    """Samples of 5 joints against the IRp-6's 6 limits: one line naming both and what is expected."""
    from dataclasses import replace

    from irp6_mj.errors import ParameterError

    log = _log()
    five = replace(log, q=log.q[:, :5])
    with pytest.raises(ParameterError, match=r"^the log has samples of shape \(4, 5\) but limits of 6 joints "
                                             r"\['j1', 'j2', 'j3', 'j4', 'j5', 'j6'\]; expected \(K, 6\)$"):  # fmt: skip
        _metrics(five)
