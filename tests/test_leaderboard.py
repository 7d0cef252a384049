"""The robustness leaderboard: perturbations, success rule, scoring, backends, resume, CLI."""

from __future__ import annotations

import hashlib
import json
from dataclasses import replace

import numpy as np
import pytest

from irp6_mj.cli import main
from irp6_mj.errors import ParameterError
from irp6_mj.model.params import NJ, PAPER
from irp6_mj.simulation.faults import MeasurementNoise
from irp6_mj.studies.leaderboard import (
    CRITERIA,
    TOL_FINAL_RAD,
    TOL_LIMIT_RAD,
    ActuatorLag,
    Entry,
    LeaderboardSpec,
    MeasurementDelay,
    RandomPerturbations,
    Setup,
    TorqueNoise,
    VelocityFilter,
    judge,
    plan,
    run_leaderboard,
    scores,
    setup_for,
    write_outputs,
)
from irp6_mj.studies.leaderboard import tasks as lb_tasks


# ---------------------------------------------------------------- perturbations
@pytest.mark.parametrize("d", [0, 1, 3, 7])
def test_delay_shifts_the_measurement_by_exactly_d_steps(d):
    sensor = MeasurementDelay(d).validated().build()
    for k in range(20):
        q, qd = sensor(k, np.full(NJ, float(k)), np.full(NJ, -float(k)))
        expected = max(k - d, 0)  # before step d the first sample (rest at t = 0) is repeated
        assert np.all(q == expected) and np.all(qd == -expected)


@pytest.mark.parametrize("k_lag", [1.0, 0.5, 0.2])
def test_lag_step_response_is_one_minus_one_minus_k_to_the_n(k_lag):
    actuator = ActuatorLag(k_lag).validated().build()
    assert np.all(actuator(0, np.zeros(NJ)) == 0.0)  # settled at the first command
    for n in range(1, 30):
        tau = actuator(n, np.ones(NJ))
        np.testing.assert_allclose(tau, 1.0 - (1.0 - k_lag) ** n, rtol=0, atol=1e-12)


def test_velocity_filter_step_response_and_positions_untouched():
    f = VelocityFilter(time_constant_s=0.02, Ts=0.01).validated()
    a = 0.01 / (0.02 + 0.01)
    assert f.alpha == pytest.approx(a)
    sensor = f.build()
    q0 = np.arange(NJ, dtype=float)
    q, qd = sensor(0, q0, np.zeros(NJ))
    assert np.all(qd == 0.0) and np.all(q == q0)
    for n in range(1, 30):
        q, qd = sensor(n, q0 + n, np.ones(NJ))
        np.testing.assert_allclose(qd, 1.0 - (1.0 - a) ** n, rtol=0, atol=1e-12)
        assert np.all(q == q0 + n)


def test_noise_statistics_at_a_seed():
    """Sample mean within 4 standard errors of 0, sample std within 5 % of the stated one."""
    n = 4000
    # Measurement noise as the leaderboard builds it (q_noise at 10 mrad, qd_noise at 0.5 rad/s).
    plant, sensor, actuator, dist = setup_for("q_noise", 10.0, 3).hooks(0.01, 3.0)
    assert plant.is_nominal and actuator is None and dist is None
    qs = np.array([sensor(k, np.zeros(NJ), np.zeros(NJ))[0] for k in range(n)])
    _, sensor_v, _, _ = setup_for("qd_noise", 0.5, 3).hooks(0.01, 3.0)
    qds = np.array([sensor_v(k, np.zeros(NJ), np.zeros(NJ))[1] for k in range(n)])
    for x, std in ((qs, 0.01), (qds, 0.5)):
        assert np.all(np.abs(x.mean(axis=0)) < 4 * std / np.sqrt(n))
        np.testing.assert_allclose(x.std(axis=0), std, rtol=0.05)
    tn = TorqueNoise(0.1, seed=5).validated().build()
    taus = np.array([tn(k, np.ones(NJ)) for k in range(n)]) - 1.0
    std = 0.1 * PAPER.torque_limit
    assert np.all(np.abs(taus.mean(axis=0)) < 4 * std / np.sqrt(n))
    np.testing.assert_allclose(taus.std(axis=0), std, rtol=0.05)
    # Reproducible at a seed, different across seeds.
    again = TorqueNoise(0.1, seed=5).build()
    assert np.array_equal(again(7, np.ones(NJ)), tn(7, np.ones(NJ)))
    assert not np.array_equal(TorqueNoise(0.1, seed=6).build()(7, np.ones(NJ)), tn(7, np.ones(NJ)))
    m = MeasurementNoise(0.0, 0.5, 3)
    assert np.array_equal(m(11, np.zeros(NJ), np.zeros(NJ))[1], sensor_v(11, np.zeros(NJ), np.zeros(NJ))[1])


def test_random_perturbations_are_seeded_pulses_of_the_stated_size():
    rp = RandomPerturbations(fraction=0.5, seed=2, count=4, width_s=0.1, horizon_s=3.0).validated()
    pulses = rp.pulses()
    assert pulses == RandomPerturbations(fraction=0.5, seed=2, count=4, width_s=0.1, horizon_s=3.0).pulses()
    assert len(pulses) == 4
    for p in pulses:
        assert abs(p.magnitude_nm) == pytest.approx(0.5 * PAPER.torque_limit[p.joint - 1])
        assert 0.0 <= p.t_start_s <= 3.0 - 0.1 and p.duration_s == 0.1
    dist = rp.build()
    p = pulses[0]
    inside = dist(p.t_start_s + 0.05)
    assert inside[p.joint - 1] == pytest.approx(sum(q.magnitude_nm for q in pulses if q.joint == p.joint
                                                    and q.t_start_s <= p.t_start_s + 0.05 < q.t_start_s + 0.1))  # fmt: skip
    assert np.all(dist(3.5) == 0.0)


@pytest.mark.parametrize(
    "record, match",
    [
        (MeasurementDelay(-1), "delay.steps = -1 is outside"),
        (MeasurementDelay(1.5), "delay.steps must be an integer"),
        (ActuatorLag(0.0), r"lag.k = 0.0 is outside the allowed range \(0, 1\]"),
        (ActuatorLag(1.5), "lag.k = 1.5"),
        (VelocityFilter(0.0), "filter.time_constant_s = 0.0"),
        (TorqueNoise(-0.1), r"torque_noise.std_fraction = -0.1 is outside the allowed range \[0, 1\]"),
        (RandomPerturbations(fraction=float("nan")), "perturbations.fraction = nan"),
        (RandomPerturbations(width_s=2.0, horizon_s=1.0), "perturbations.horizon_s = 1.0"),
    ],
)
def test_perturbation_validation_names_key_value_and_range(record, match):
    with pytest.raises(ParameterError, match=match):
        record.validated()


def test_actuator_hook_of_the_closed_loop():
    """The hook sees each step's command in order; the plant gets its output; the log keeps the command."""
    from irp6_mj.simulation.runner import run
    from irp6_mj.simulation.scenarios import get_scenario

    sc = replace(get_scenario("paper"), duration=0.05)
    seen = []

    def halve(k, tau):
        seen.append(k)
        return 0.5 * tau

    plain = run("ctc-pd", sc, "paper")
    hooked = run("ctc-pd", sc, "paper", actuator=halve)
    assert seen == list(range(5))
    np.testing.assert_allclose(hooked.log.tau[0], 0.5 * hooked.log.tau_cmd[0])
    np.testing.assert_array_equal(hooked.log.tau_cmd[0], plain.log.tau_cmd[0])


# ---------------------------------------------------------------- criteria and plan
def test_criteria_levels_and_nominal_setups():
    assert len(CRITERIA) >= 9
    for c in CRITERIA:
        full, quick = c.levels(11), c.levels(3)
        assert len(full) == 11 and len(quick) == 3
        assert full[0] == c.nominal and full[-1] == c.max and quick[1] in full
        if c.name != "qd_noise_filtered":
            assert setup_for(c.name, c.nominal, 4) == Setup()
    assert setup_for("delay", 3.0, 0).delay_steps == 3
    assert setup_for("qd_noise_filtered", 0.0, 1) == setup_for("qd_noise_filtered", 0.0, 0) != Setup()
    assert setup_for("mass", 20.0, 1) != setup_for("mass", 20.0, 2)


def test_plan_shares_equal_runs():
    spec = LeaderboardSpec(levels=3, seeds=2, entries=(Entry("ctc-pd/paper", "ctc-pd", "paper"),
                           Entry("mpc/paper", "mpc", "paper"), Entry("mpc/tuned", "mpc", "tuned")))  # fmt: skip
    tasks, points, levels = plan(spec)
    assert len(points) == 3 * sum(3 * (2 if c.random else 1) for c in CRITERIA)
    # One nominal run per controller; mpc/tuned has the paper's MPC parameters: all its runs are shared.
    nominal = {p["task"] for p in points if p["entry"] == "ctc-pd/paper" and p["level"] == levels[p["criterion"]][0]
               and p["criterion"] != "qd_noise_filtered"}  # fmt: skip
    assert len(nominal) == 1
    mpc = [p["task"] for p in points if p["entry"] == "mpc/paper"]
    assert mpc == [p["task"] for p in points if p["entry"] == "mpc/tuned"]
    assert len({t.key for t in tasks}) == len(tasks)


# ---------------------------------------------------------------- success rule and scores
def _summary(**kw):
    base = {"status": "ok", "qp_fallbacks": 0, "final_error_rad": 0.0, "final_error_unclipped_rad": 0.0,
            "violation_after_entry_rad": 0.0, "limit_excess_rad": 0.0, "rms_error_rad": 0.1}  # fmt: skip
    return {**base, **kw}


def test_success_rule_on_both_sides_of_each_tolerance():
    eps = 1e-9
    assert judge(_summary())["success"]
    assert judge(_summary(final_error_rad=TOL_FINAL_RAD))["success"]
    both = {"final_error_rad": TOL_FINAL_RAD + eps, "final_error_unclipped_rad": TOL_FINAL_RAD + eps}
    assert judge(_summary(**both))["failed"] == ["final_error"]
    # The goal itself or its Table 1 clip: either end is a success.
    assert judge(_summary(final_error_rad=1.0, final_error_unclipped_rad=TOL_FINAL_RAD))["success"]
    assert judge(_summary(final_error_rad=TOL_FINAL_RAD, final_error_unclipped_rad=1.0))["success"]
    assert judge(_summary(limit_excess_rad=TOL_LIMIT_RAD))["success"]
    assert judge(_summary(limit_excess_rad=TOL_LIMIT_RAD + eps))["failed"] == ["limits"]
    assert judge(_summary(limit_excess_rad=None))["failed"] == ["limits"]  # not finite
    assert judge(_summary(violation_after_entry_rad=1.0))["success"]  # following a reference outside Table 1
    assert judge(_summary(qp_fallbacks=1))["failed"] == ["qp_fallback"]
    assert judge(_summary(status="diverged"))["failed"] == ["status"]
    # Tracking: the goal itself or its Table-1 clip, no limit clause.
    beyond = _summary(final_error_rad=1.0, final_error_unclipped_rad=TOL_FINAL_RAD, limit_excess_rad=1.0)
    assert not judge(beyond)["success"] and judge(beyond)["tracking_success"]
    assert not judge(_summary(final_error_rad=1.0, final_error_unclipped_rad=TOL_FINAL_RAD + eps))["tracking_success"]
    assert not judge(_summary(qp_fallbacks=1))["tracking_success"]


def test_summarise_run_clips_the_goal_to_table_1():
    goal = np.array([0.0, 0.0, -1.5, 0.0, 0.0, 0.0])  # joint 3 below its Table 1 minimum
    q = goal.copy()
    q[2] = PAPER.q_min[2]
    metrics = {"status": "ok", "qp_fallbacks": 0, "limit_violation_after_entry_rad": [0.0, None, 0.003, 0, 0, 0],
               "rms_error_rad": [0.1] * 6}  # fmt: skip
    ref = np.zeros((3, 6))
    ref[:, 2] = [-1.0, -1.5, -1.5]  # the reference leaves Table 1 (q_min(3) = -25 deg)
    path = ref.copy()
    path[:, 2] = [-1.0, -1.6, PAPER.q_min[2]]  # 0.1 rad beyond the reference at the second sample
    s = lb_tasks.summarise_run(metrics, q, goal, path, ref)
    assert s["final_error_rad"] == 0.0
    assert s["final_error_unclipped_rad"] == pytest.approx(1.5 - abs(PAPER.q_min[2]))
    assert s["violation_after_entry_rad"] == 0.003
    assert s["limit_excess_rad"] == pytest.approx(0.1)


def test_scores_are_shares_and_overall_is_their_mean():
    pts = [{"entry": "a", "criterion": "x", "success": s} for s in (True, True, False, False)]
    pts += [{"entry": "a", "criterion": "y", "success": True}]
    assert scores(pts, ("x", "y")) == {"a": {"x": 50.0, "y": 100.0, "overall": 75.0}}


# ---------------------------------------------------------------- execution, resume, outputs, CLI
def fake_execute_task(task):
    """A deterministic stand-in for a simulation (final error from a digest of the key)."""
    h = int(hashlib.sha256(task.key.encode()).hexdigest()[:8], 16) / 0xFFFFFFFF
    summary = {"status": "ok", "qp_fallbacks": 0, "final_error_rad": 0.04 * h, "final_error_unclipped_rad": 0.04 * h,
               "violation_after_entry_rad": 0.0, "rms_error_rad": h}  # fmt: skip
    return {"key": task.key, "identity": task.identity, "summary": summary, "wall_time_s": 0.0}


TINY = LeaderboardSpec(levels=2, seeds=2, entries=(Entry("ctc-pd/paper", "ctc-pd", "paper"),),
                       criteria=("payload", "q_noise", "delay"))  # fmt: skip


@pytest.mark.slow  # seconds of runs; CI runs it, -m 'not slow' skips it
def test_pool_and_serial_give_the_same_leaderboard(tmp_path):
    spec = replace(TINY, entries=(*TINY.entries, Entry("mpc/paper", "mpc", "paper")), criteria=("payload", "delay",
                   "torque_noise"))  # fmt: skip
    serial, ex1 = run_leaderboard(spec, tmp_path / "serial", workers=1, progress=False)
    pooled, ex2 = run_leaderboard(spec, tmp_path / "pool", workers=2, progress=False)
    assert ex1["ran"] == ex2["ran"] == 2 * 5  # per controller: nominal, 20 kg, 10 steps, two torque-noise seeds
    assert serial == pooled
    assert set(serial["scores"]["mpc/paper"]) == {"payload", "delay", "torque_noise", "overall"}
    assert len({json.dumps(r["summary"]) for r in serial["runs"]}) > 2  # the runs differ


@pytest.mark.slow  # seconds of runs; CI runs it, -m 'not slow' skips it
def test_resume_gives_the_same_json_as_an_uninterrupted_run(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(lb_tasks, "execute_task", fake_execute_task)
    full = tmp_path / "full"
    assert main(["leaderboard", "--quick", "--workers", "1", "--out", str(full)]) == 0
    calls = []

    def interrupted(task):
        if len(calls) == 40:
            raise KeyboardInterrupt
        calls.append(task.key)
        return fake_execute_task(task)

    part = tmp_path / "part"
    monkeypatch.setattr(lb_tasks, "execute_task", interrupted)
    assert main(["leaderboard", "--quick", "--workers", "1", "--out", str(part)]) == 130
    assert not (part / "leaderboard.json").exists() and len(list((part / "runs").glob("*.json"))) == 40
    assert not list(part.rglob("*.tmp*"))
    rerun = []
    monkeypatch.setattr(lb_tasks, "execute_task", lambda t: rerun.append(t.key) or fake_execute_task(t))
    assert main(["leaderboard", "--quick", "--workers", "1", "--out", str(part)]) == 0
    assert not set(rerun) & set(calls)  # the saved runs were not run again
    assert (part / "leaderboard.json").read_text() == (full / "leaderboard.json").read_text()
    assert (part / "leaderboard.md").read_text() == (full / "leaderboard.md").read_text()
    capsys.readouterr()


def test_outputs_json_markdown_and_figure(tmp_path, monkeypatch):
    monkeypatch.setattr(lb_tasks, "execute_task", fake_execute_task)
    doc, _ = run_leaderboard(LeaderboardSpec.quick(), tmp_path, workers=1, progress=False)
    paths = write_outputs(doc, tmp_path)
    data = json.loads(paths["json"].read_text())
    assert {"criteria", "levels", "success_rule", "scores", "runs"} <= set(data)
    for c, info in data["criteria"].items():
        assert {"unit", "max", "description"} <= set(info) and len(data["levels"][c]) == 3
    for row in data["scores"].values():
        assert set(row) == set(data["criteria"]) | {"overall"}
    assert len(data["runs"]) == sum(len(data["levels"][c]) * (2 if i["random"] else 1)
                                    for c, i in data["criteria"].items()) * len(data["scores"])  # fmt: skip
    md = paths["table"].read_text()
    assert "payload [%] (to 20 kg)" in md and "| 1 |" in md
    assert paths["figure"].read_bytes()[:4] == b"\x89PNG"


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--workers", "-1"], "workers = -1 is outside"),
        (["--workers", "0"], "workers = 0 is outside"),
        (["--workers", "two"], "invalid int value"),
        (["--scenario", "nope"], "invalid choice: 'nope'"),
        (["--backend", "mpi"], "invalid choice"),
        (["--address", "auto"], "only used with backend 'ray'"),
        (["--out", "FILE"], "is a file; expected a folder"),
        (["--out", "FILE/sub"], "is not a writable folder"),
    ],
)
def test_bad_input_one_line_exit_2_nothing_written(argv, message, tmp_path, capsys, monkeypatch):
    def must_not_run(task):
        raise AssertionError("a simulation started")

    monkeypatch.setattr(lb_tasks, "execute_task", must_not_run)
    (tmp_path / "FILE").write_text("x")
    argv = [str(tmp_path / a) if a.startswith("FILE") else a for a in argv]
    out = [] if "--out" in argv else ["--out", str(tmp_path / "o")]
    try:
        rc = main(["leaderboard", "--quick", *argv, *out])
    except SystemExit as exc:  # argparse's own errors (a non-integer, an unknown choice)
        rc = exc.code
    assert rc == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err and "Traceback" not in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["FILE"] and (tmp_path / "FILE").read_text() == "x"


@pytest.mark.slow
def test_ray_gives_the_same_leaderboard_as_the_pool(tmp_path):
    ray = pytest.importorskip("ray", reason="ray is not installed (optional extra: pip install -e '.[ray]')")
    on_ray, _ = run_leaderboard(TINY, tmp_path / "ray", backend="ray", workers=2, progress=False)
    pooled, _ = run_leaderboard(TINY, tmp_path / "pool", workers=2, progress=False)
    assert not ray.is_initialized()
    assert on_ray == pooled


def test_readme_section_is_rendered_from_the_json(tmp_path, monkeypatch):
    from irp6_mj.studies.docs import SECTIONS, leaderboard_section, replace_section

    monkeypatch.setattr(lb_tasks, "execute_task", fake_execute_task)
    doc, _ = run_leaderboard(TINY, tmp_path, workers=1, progress=False)
    (tmp_path / "leaderboard").mkdir()
    (tmp_path / "leaderboard" / "leaderboard.json").write_text(json.dumps(doc))
    text = leaderboard_section(tmp_path)
    row = next(ln for ln in text.splitlines() if "| ctc-pd/paper |" in ln)
    assert f"| {doc['scores']['ctc-pd/paper']['overall']:.1f} |" in row
    assert "(videos/figures/leaderboard.png)" in text and doc["success_rule"] in text
    assert SECTIONS["leaderboard"] is leaderboard_section
    readme = "a\n<!-- BEGIN leaderboard -->\nold\n<!-- END leaderboard -->\nb\n"
    assert "old" not in replace_section(readme, "leaderboard", text)
