"""The robustness leaderboard: perturbations, success rule, scoring, backends, resume, CLI."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from irp6_mj.errors import ParameterError
from irp6_mj.model.params import NJ, PAPER
from irp6_mj.simulation.faults import MeasurementNoise
from irp6_mj.studies.leaderboard import (
    CRITERIA,
    IRP6_TASKS,
    TOL_LIMIT_RAD,
    TOL_SETTLE_RAD,
    ActuatorLag,
    Entry,
    LeaderboardSpec,
    MeasurementDelay,
    RandomPerturbations,
    Setup,
    Task,
    TorqueNoise,
    VelocityFilter,
    judge,
    plan,
    setup_for,
    summarise_run,
)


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
def test_levels_leave_nominal_at_the_first_level_and_are_log_spaced_where_multiplicative():
    """Every criterion's levels start at its first level off nominal and end at its maximum;
    log-spaced ones have equal ratios, integer ones are distinct integers; none is nominal."""
    for c in CRITERIA:
        levels = np.array(c.levels(8))
        assert levels[0] == c.first and levels[-1] == c.max and c.nominal not in levels
        assert c.levels(1) == (c.max,)
        if c.spacing == "log":
            ratios = levels[1:] / levels[:-1]
            np.testing.assert_allclose(ratios, ratios[0], rtol=1e-3)
        if c.spacing == "integer":
            assert np.all(levels == np.round(levels)) and len(set(levels)) == len(levels)
    assert {c.name for c in CRITERIA if c.spacing == "log"} >= {"friction", "mass", "q_noise", "qd_noise",
                                                                 "torque_noise"}  # fmt: skip
    assert setup_for("delay", 3.0, 0).delay_steps == 3
    assert setup_for("payload", 2.0, 5) == setup_for("payload", 2.0, 0)  # a deterministic criterion ignores seeds
    assert setup_for("mass", 20.0, 1) != setup_for("mass", 20.0, 2)
    assert setup_for("qd_noise_filtered", 0.1, 0).qd_filter_s > 0 and setup_for("q_noise", 0.0, 3) == Setup()


def test_irp6_tasks_start_and_end_inside_table_1_with_one_limit_keeping_task():
    """The tasks' poses lie inside Table 1; two robustness tasks (a reach and a fast reach) and
    one limit-keeping task; a task outside the limits or too short to settle is refused."""
    assert [t.limit_keeping for t in IRP6_TASKS] == [False, False, True]
    for t in IRP6_TASKS:
        t.validated()
        assert t.arm == "irp6"
    reach, fast, _ = IRP6_TASKS
    assert fast.t_f < reach.t_f and fast.q_goal == reach.q_goal
    with pytest.raises(ParameterError, match="q_goal .* expected 6 joints inside Table 1"):
        replace(reach, q_goal=(0.0, 0.0, -1.5, 0.0, 0.0, 0.0)).validated()
    with pytest.raises(ParameterError, match="expected 0 < t_f < duration_s - 0.5 s"):
        replace(reach, duration_s=1.8).validated()
    with pytest.raises(ParameterError, match="arm = 'ur5'"):
        replace(reach, arm="ur5").validated()


def test_plan_shares_equal_runs_and_has_one_nominal_point_per_task_and_entry():
    spec = LeaderboardSpec(levels=3, seeds=2, entries=(Entry("ctc-pd/paper", "ctc-pd", "paper"),
                           Entry("mpc/paper", "mpc", "paper"), Entry("mpc/tuned", "mpc", "tuned")))  # fmt: skip
    runs, points, levels = plan(spec)
    per = 1 + sum(3 * (2 if c.random else 1) for c in CRITERIA)
    assert len(points) == len(IRP6_TASKS) * 3 * per
    nominal = [p for p in points if p["criterion"] == "nominal"]
    assert len(nominal) == len(IRP6_TASKS) * 3 and all(p["level"] is None for p in nominal)
    # mpc/tuned has the paper's MPC parameters: all its runs are shared; tasks never share a run.
    mpc = [p["run"] for p in points if p["entry"] == "mpc/paper"]
    assert mpc == [p["run"] for p in points if p["entry"] == "mpc/tuned"]
    assert len({r.key for r in runs}) == len(runs) == len(IRP6_TASKS) * 2 * per
    assert all(r.spec["arm"] == "irp6" and r.spec["task"]["name"] == r.task.name for r in runs)


# ---------------------------------------------------------------- success rule and summaries
def _summary(**kw):
    base = {"status": "ok", "qp_fallbacks": 0, "final_error_rad": 0.0, "settle_error_rad": 0.0,
            "limit_violation_rad": 0.0, "rms_error_rad": 0.1}  # fmt: skip
    return {**base, **kw}


def test_success_rule_on_both_sides_of_each_tolerance():
    """Each clause passes at its tolerance and fails just beyond it, naming itself."""
    eps = 1e-9
    assert judge(_summary()) == {"success": True, "failed": []}
    assert judge(_summary(settle_error_rad=TOL_SETTLE_RAD))["success"]
    assert judge(_summary(settle_error_rad=TOL_SETTLE_RAD + eps))["failed"] == ["settled"]
    assert judge(_summary(settle_error_rad=None))["failed"] == ["settled"]  # not finite
    assert judge(_summary(limit_violation_rad=TOL_LIMIT_RAD))["success"]
    assert judge(_summary(limit_violation_rad=TOL_LIMIT_RAD + eps))["failed"] == ["limits"]
    assert judge(_summary(qp_fallbacks=1))["failed"] == ["qp_fallback"]
    assert judge(_summary(status="diverged", settle_error_rad=None))["failed"] == ["status", "settled"]
    assert judge(_summary(final_error_rad=1.0))["success"]  # the settling window decides, not one sample


def test_summarise_run_on_a_hand_made_log():
    """Settle error: largest |q - goal| in the last 0.5 s; limit violation: largest Table 1
    violation at any sample; final error: the last sample."""
    t = np.arange(0.0, 2.01, 0.25)  # 0 .. 2 s; the window [1.5, 2] holds 3 samples
    goal = np.zeros(NJ)
    q = np.zeros((len(t), NJ))
    q[1, 2] = PAPER.q_max[2] + 0.3  # joint 3 leaves Table 1 by 0.3 rad at t = 0.25 s
    q[-3, 0] = 0.05  # t = 1.5 s, inside the window
    q[-4, 1] = 0.5  # t = 1.25 s, before the window
    q[-1, 4] = -0.01
    metrics = {"status": "ok", "qp_fallbacks": 0, "rms_error_rad": [0.1, 0.1, 0.1, 0.1, 0.1, 0.1]}
    s = summarise_run(metrics, t, q, goal, 2.0)
    assert s["settle_error_rad"] == pytest.approx(0.05)
    assert s["limit_violation_rad"] == pytest.approx(0.3)
    assert s["final_error_rad"] == pytest.approx(0.01)
    assert s["rms_error_rad"] == pytest.approx(0.1)
    q[-1, 0] = np.nan
    assert summarise_run(metrics, t, q, goal, 2.0)["final_error_rad"] is None


@pytest.mark.slow  # a second of runs; CI runs it, -m 'not slow' skips it
def test_every_entry_passes_the_reach_at_nominal_except_the_papers_hybrid():
    """The robustness tasks are ones the controllers can do: at nominal every entry but the
    hybrid with the paper's gains (which does not settle) passes the reach."""
    from irp6_mj.studies.leaderboard import default_entries, execute_task
    from irp6_mj.studies.leaderboard.tasks import make_run

    failed = {e.name: judge(execute_task(make_run(e.controller, e.params(), IRP6_TASKS[0], Setup()))["summary"])
              for e in default_entries()}  # fmt: skip
    assert {n for n, v in failed.items() if not v["success"]} == {"hybrid/paper"}
    assert failed["hybrid/paper"]["failed"] == ["settled"]


def test_a_run_end_to_end_gives_a_record_that_checks():
    """A task run end to end on a short move: its record checks and its summary is the rule's input."""
    from irp6_mj.studies.leaderboard import check_record, execute_task
    from irp6_mj.studies.leaderboard.tasks import make_run

    task = Task("short", "irp6", IRP6_TASKS[0].q_start, IRP6_TASKS[0].q_start, 0.1, 0.7)
    run = make_run("ctc-pd", Entry("c", "ctc-pd", "paper").params(), task, setup_for("delay", 1.0, 0))
    record = execute_task(run)
    assert check_record(record, run.key, run.spec) is None
    assert judge(record["summary"])["success"]


# ---------------------------------------------------------------- intervals, ties, merging
def test_interval_of_a_known_bernoulli_sample_matches_the_binomial():
    """200 seeds at one level, 100 successes: the bootstrap's 95 % interval is 50 +- 1.96
    sqrt(0.25 / 200) = 50 +- 6.9 points (to within a point); 160 of 200: 80 +- 5.5."""
    from irp6_mj.studies.leaderboard import interval

    for k, half in ((100, 1.96 * np.sqrt(0.25 / 200)), (160, 1.96 * np.sqrt(0.8 * 0.2 / 200))):
        sample = [True] * k + [False] * (200 - k)
        s = interval({"c": [sample]}, f"bernoulli-{k}")
        assert s["score"] == pytest.approx(100 * k / 200)
        assert s["lo"] == pytest.approx(100 * k / 200 - 100 * half, abs=1.0)
        assert s["hi"] == pytest.approx(100 * k / 200 + 100 * half, abs=1.0)
        assert interval({"c": [sample]}, f"bernoulli-{k}") == s  # seeded: the same every time


def test_interval_resamples_seeds_within_levels_and_averages_criteria():
    """Levels weigh the same; a level whose seeds agree adds no spread; one run per level
    gives the score itself; overall is the mean of the criteria's scores."""
    from irp6_mj.studies.leaderboard import interval

    det = interval({"c": [[True], [True], [False], [False]]}, "det")
    assert det == {"score": 50.0, "lo": 50.0, "hi": 50.0}
    agree = interval({"c": [[True, True, True], [False, False, False]]}, "agree")
    assert agree == {"score": 50.0, "lo": 50.0, "hi": 50.0}
    mixed = interval({"c": [[True] * 10, [True] * 5 + [False] * 5]}, "mixed")  # (100 + 50) / 2
    assert mixed["score"] == 75.0 and mixed["lo"] < 75.0 < mixed["hi"] and mixed["hi"] - mixed["lo"] < 35
    both = interval({"a": [[True], [True]], "b": [[False], [True]]}, "both")
    assert both["score"] == 75.0
    with pytest.raises(ValueError, match="at least one outcome"):
        interval({"c": [[]]}, "empty")


def test_rank_ties_entries_whose_intervals_overlap():
    """Rank = 1 + entries wholly above; overlapping intervals tie and name each other."""
    from irp6_mj.studies.leaderboard import rank

    scored = {"a": {"score": 80, "lo": 75, "hi": 85}, "b": {"score": 77, "lo": 70, "hi": 82},
              "c": {"score": 60, "lo": 55, "hi": 72}, "d": {"score": 30, "lo": 28, "hi": 32}}  # fmt: skip
    out = {r["name"]: r for r in rank(scored)}
    assert [r["name"] for r in rank(scored)] == ["a", "b", "c", "d"]
    assert out["a"]["rank"] == 1 and out["b"]["rank"] == 1  # a and b overlap
    assert out["c"]["rank"] == 2 and out["c"]["ties"] == ["b"]  # a lies wholly above c, b does not
    assert out["d"]["rank"] == 4 and out["d"]["ties"] == []
    assert out["a"]["ties"] == ["b"] and out["b"]["ties"] == ["a", "c"]


def test_identical_entries_merge_by_their_results_not_their_names():
    """Entries whose runs have equal summaries are one row (the first named, the rest aliases),
    whatever their names or parameters; one differing run keeps them apart."""
    from irp6_mj.studies.leaderboard import merge_entries

    summaries = [_summary(rms_error_rad=0.1), _summary(rms_error_rad=0.2), _summary(rms_error_rad=0.1)]
    points = [{"entry": "x", "run": 0}, {"entry": "x", "run": 1}, {"entry": "y", "run": 2},
              {"entry": "y", "run": 1}, {"entry": "z", "run": 1}, {"entry": "z", "run": 1}]  # fmt: skip
    assert merge_entries(points, summaries) == {"x": ["y"], "z": []}
