"""Faults a run survives (torque pulse, sensor noise, failing QP solves) and divergence."""

from __future__ import annotations

import json

import numpy as np
import pytest

from irp6_mj.cli import main
from irp6_mj.control.sets import parameter_set
from irp6_mj.errors import ParameterError
from irp6_mj.simulation.faults import MeasurementNoise, QpFailure, TorquePulse, run_with_faults
from irp6_mj.simulation.runner import run

QP_PARAMS = parameter_set("paper")


def _strict_load(path):
    def bad(token):
        raise AssertionError(f"non-finite JSON constant {token}")

    return json.loads(path.read_text(), parse_constant=bad)


def _finite_log(log):
    for name in ("t", "q", "qd", "q_d", "qd_d", "tau_cmd", "tau", "q_final", "qd_final"):
        assert np.all(np.isfinite(getattr(log, name))), name


def test_torque_pulse_is_survived_and_named():
    pulse = TorquePulse(joint=2, magnitude_nm=150.0, t_start_s=1.5, duration_s=0.1)
    base = run("ctc-pd", "paper")
    hit = run_with_faults("ctc-pd", "paper", faults=[pulse])
    m = hit.metrics
    assert m["status"] == "ok"
    assert m["faults"] == [{"kind": "torque_pulse", "joint": 2, "magnitude_nm": 150.0, "t_start_s": 1.5,
                            "duration_s": 0.1}]  # fmt: skip
    k = int(round(1.5 / 0.01))
    np.testing.assert_array_equal(hit.log.q[: k + 1], base.log.q[: k + 1])  # nothing before the pulse
    e_base = np.abs(base.log.q_d - base.log.q)[k : k + 30, 1].max()
    e_hit = np.abs(hit.log.q_d - hit.log.q)[k : k + 30, 1].max()
    assert e_hit > e_base + 1e-3, "the pulse must push joint 2 off its reference"
    assert m["final_error_rad"][1] < 0.02, "and the controller must bring it back"
    json.dumps(m, allow_nan=False)


def test_measurement_noise_is_seeded_and_survived():
    noise = MeasurementNoise(q_std_rad=2e-3, qd_std_rad_s=2e-2, seed=7)
    a = run_with_faults("computed-torque", "paper", faults=[noise])
    b = run_with_faults("computed-torque", "paper", faults=[MeasurementNoise(2e-3, 2e-2, 7)])
    c = run_with_faults("computed-torque", "paper", faults=[MeasurementNoise(2e-3, 2e-2, 8)])
    clean = run("computed-torque", "paper")
    assert a.metrics["status"] == "ok"
    assert a.metrics["faults"][0] == {"kind": "measurement_noise", "q_std_rad": 2e-3, "qd_std_rad_s": 2e-2, "seed": 7}
    np.testing.assert_array_equal(a.log.q, b.log.q)
    assert not np.array_equal(a.log.q, c.log.q)
    assert not np.array_equal(a.log.tau_cmd, clean.log.tau_cmd)
    # The noise reaches the controller, the log holds the true state: its second differences
    # during the hold are well below the ~3.3 mrad median that 2 mrad of white noise would give.
    hold = a.log.t > 2.0
    assert np.median(np.abs(np.diff(a.log.q[hold], 2, axis=0))) < 1e-3
    assert max(a.metrics["rms_error_rad"]) < 2 * max(clean.metrics["rms_error_rad"])
    q0, qd0 = np.zeros(6), np.zeros(6)
    draws = np.array([noise(k, q0, qd0)[0] for k in range(2000)])
    assert draws.std() == pytest.approx(2e-3, rel=0.05) and abs(draws.mean()) < 2e-4


def _qp_failure_case(controller):
    fault = QpFailure(t_start_s=0.3, steps=5)
    base = run(controller, "paper", QP_PARAMS)
    hit = run_with_faults(controller, "paper", QP_PARAMS, faults=[fault])
    m = hit.metrics
    assert m["status"] == "ok", m.get("diverged_reason")
    assert m["qp_fallbacks"] == base.metrics["qp_fallbacks"] + 5
    assert "injected failure" in m["qp_fallback_reasons"]
    assert m["faults"] == [{"kind": "qp_failure", "t_start_s": 0.3, "steps": 5, "failed_solves": 5}]
    k = 30
    np.testing.assert_array_equal(hit.log.tau_cmd[:k], base.log.tau_cmd[:k])
    assert not np.array_equal(hit.log.tau_cmd[k : k + 5], base.log.tau_cmd[k : k + 5])
    _finite_log(hit.log)
    # The fallback replays the previous plan: the run stays close to the unfaulted one.
    assert max(m["rms_error_rad"]) < 2 * max(base.metrics["rms_error_rad"]) + 0.01
    json.dumps(m, allow_nan=False)


def test_qp_failure_mpc_falls_back_and_is_counted():
    _qp_failure_case("mpc")


def test_qp_failure_hybrid_falls_back_and_is_counted():
    _qp_failure_case("hybrid")


def test_qp_failure_needs_a_qp_controller():
    with pytest.raises(ParameterError, match="needs a controller that solves a QP"):
        run_with_faults("ctc-pd", "paper", faults=[QpFailure()])


@pytest.mark.parametrize(
    ("fault", "match"),
    [
        (TorquePulse(joint=0), r"pulse.joint = 0 .*\[1, 6\]"),
        (TorquePulse(magnitude_nm=float("nan")), r"pulse.magnitude_nm = nan is outside"),
        (TorquePulse(t_start_s=-1), r"pulse.t_start_s = -1 .*\[0, inf\)"),
        (MeasurementNoise(qd_std_rad_s=20), r"noise.qd_std_rad_s = 20 .*\[0, 10\] rad/s"),
        (MeasurementNoise(seed=-1), r"noise.seed = -1 .*integer >= 0"),
        (QpFailure(steps=0), r"qp_failure.steps = 0 .*integer >= 1"),
    ],
)
def test_fault_validation(fault, match):
    with pytest.raises(ParameterError, match=match):
        run_with_faults("ctc-pd", "paper", faults=[fault])


def test_huge_pulse_diverges_without_nan():
    """50 kN m on joint 6 for 50 ms spins the wrist past |qd| = 100 rad/s: the loop stops."""
    res = run_with_faults("ctc-pd", "paper", faults=[TorquePulse(6, 5e4, 0.5, 0.05)])
    m = res.metrics
    assert m["status"] == "diverged" and "left |q|" in m["diverged_reason"]
    assert 50 <= res.log.t.size < 300
    _finite_log(res.log)
    json.dumps(m, allow_nan=False)
    assert m["faults"][0]["kind"] == "torque_pulse"


def test_divergence_end_to_end_in_the_study(tmp_path, capsys):
    out = tmp_path / "study"
    rc = main(["robustness", "--quick", "--controllers", "ctc-pd", "--payload", "0", "--friction", "1",
               "--mass-spread", "0", "--pulse", "6,50000,0.5,0.05", "--out", str(out), "--workers", "1"])  # fmt: skip
    assert rc == 0
    printed = capsys.readouterr().out
    data = _strict_load(out / "robustness.json")  # written with allow_nan=False, parsed strictly
    faulted = {r["fault_case"]: r for r in data["runs"] if r["fault_case"]}
    pulse = faulted["torque-pulse"]["metrics"]
    assert pulse["status"] == "diverged" and pulse["diverged_reason"]
    assert pulse["faults"][0] == {"kind": "torque_pulse", "joint": 6, "magnitude_nm": 50000.0, "t_start_s": 0.5,
                                  "duration_s": 0.05}  # fmt: skip
    assert 0 < pulse["duration_s"] < 3.0
    assert faulted["sensor-noise"]["metrics"]["status"] == "ok"
    row = next(r for r in data["summary"] if r["level"] == "torque-pulse")
    assert row["status"] == "diverged 1/1" and row["diverged_reasons"]
    assert "| torque-pulse | ctc-pd | diverged 1/1 |" in printed
    assert (out / "robustness.png").stat().st_size > 0


def test_non_finite_plant_state_diverges_without_nan(tmp_path, monkeypatch):
    """A disturbance that turns NaN makes MuJoCo's accelerations non-finite: the run stops there."""
    monkeypatch.chdir(tmp_path)  # MuJoCo writes its warning to MUJOCO_LOG.TXT in the working folder

    def broken(t):
        return np.full(6, np.nan) if t >= 0.5 else np.zeros(6)

    res = run("ctc-pd", "paper", disturbance=broken)
    m = res.metrics
    assert m["status"] == "diverged" and "non-finite" in m["diverged_reason"], m.get("diverged_reason")
    assert 0 < res.log.t.size <= 52
    _finite_log(res.log)
    json.dumps(m, allow_nan=False)
