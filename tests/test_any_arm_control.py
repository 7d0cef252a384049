"""The controllers, scenarios and commands on arms that are not the IRp-6: the laws on a
planar two-link arm against M, C, G in closed form, every controller on a seven-joint servo
arm with a gripper, the defaults derived from the model, the torque-rate limit, scenario
files, and ``irp6 run --robot`` with the ``[robot]`` table of a parameter file."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from arms import TWO_LINK, seven_joint_xml, two_link_xml, write
from conftest import TIMING_KEYS, load_json_strict

from irp6_mj.cli import main
from irp6_mj.control.computed_torque import ComputedTorqueController
from irp6_mj.control.ctc_pd import CtcPdController
from irp6_mj.control.defaults import OMEGA_N, PSI, ZETA, default_parameters
from irp6_mj.control.mpc import MpcController
from irp6_mj.control.overrides import to_toml
from irp6_mj.control.params import ControllerSet, MpcParams, PdGains
from irp6_mj.control.reference import TrajectoryPoint
from irp6_mj.errors import ParameterError
from irp6_mj.model.arm_options import RobotOptions
from irp6_mj.model.dynamics import MujocoDynamics
from irp6_mj.model.params import PAPER
from irp6_mj.model.robots import irp6_robot, load_robot
from irp6_mj.simulation.closed_loop import ClosedLoop
from irp6_mj.simulation.runner import run
from irp6_mj.simulation.scenarios import get_scenario, load_scenario_file, scenarios_for


@pytest.fixture(scope="module")
def seven(tmp_path_factory):
    return load_robot(str(write(tmp_path_factory.mktemp("seven"), "seven.xml", seven_joint_xml())))


@pytest.fixture(scope="module")
def two_link(tmp_path_factory):
    return load_robot(str(write(tmp_path_factory.mktemp("two"), "two_link.xml", two_link_xml())))


def _closed_form(q, qd, p=TWO_LINK):
    """M, N (Coriolis and centrifugal), G of the planar two-link arm, in closed form."""
    m1, m2, l1, lc1, lc2, i1, i2, g = (p[k] for k in ("m1", "m2", "l1", "lc1", "lc2", "i1", "i2", "g"))
    c2, h = math.cos(q[1]), m2 * l1 * lc2 * math.sin(q[1])
    M = np.array([[i1 + i2 + m1 * lc1**2 + m2 * (l1**2 + lc2**2 + 2 * l1 * lc2 * c2), i2 + m2 * (lc2**2 + l1 * lc2 * c2)],
                  [i2 + m2 * (lc2**2 + l1 * lc2 * c2), i2 + m2 * lc2**2]])  # fmt: skip
    N = np.array([-h * (2 * qd[0] * qd[1] + qd[1] ** 2), h * qd[0] ** 2])
    G = np.array([(m1 * lc1 + m2 * l1) * g * math.cos(q[0]) + m2 * lc2 * g * math.cos(q[0] + q[1]),
                  m2 * lc2 * g * math.cos(q[0] + q[1])])  # fmt: skip
    return M, N, G


def _one_point(q_d, qd_d, qdd_d):
    return TrajectoryPoint(q=np.array([q_d]), qd=np.array([qd_d]), qdd=np.array([qdd_d]))


def test_the_slack_floor_lies_below_the_default_slack_cost(two_link, seven):
    """penalty_qp raises the slack's curvature 2 slack_quadratic to SLACK_CURVATURE times
    the tracking Hessian's mean diagonal (so 0 solves); with the default slack_quadratic it
    must change nothing: on the IRp-6 (psi x1 and x100, the acceptance grid's largest) and
    on the test arms, 2 x the default stays above the floor at the first step's QP."""
    from irp6_mj.control.mpc.slack_qps import SLACK_CURVATURE
    from irp6_mj.control.overrides import with_overrides
    from irp6_mj.control.sets import parameter_set

    paper = parameter_set("paper")
    cases = [(irp6_robot(), with_overrides(paper, {"mpc.psi": (s * np.asarray(paper.mpc.psi)).tolist()}))
             for s in (1.0, 100.0)]  # fmt: skip
    cases += [(arm, default_parameters(arm)) for arm in (two_link, seven)]
    for robot, params in cases:
        ctrl = MpcController(MujocoDynamics(robot.plant, limits=robot.limits), params.Ts, params.mpc)
        sc = next(iter(scenarios_for(robot).values()))
        loop = ClosedLoop(robot.plant, ctrl, sc.trajectory(), sc.duration)
        loop.step()
        floor = SLACK_CURVATURE * float(np.mean(np.diag(ctrl.mpc.step_qp().H)))
        assert 2.0 * MpcParams.slack_quadratic > 10.0 * floor, (robot.name, floor)


def test_two_link_laws_equal_the_closed_form(two_link):
    """CTC-PD (eq. 7: M, N, G at q = qd = 0) and computed torque (M, N, G at the state) on
    the two-link arm give the torques of the laws written with M, C, G in closed form."""
    dyn = MujocoDynamics(two_link.plant, limits=two_link.limits)
    gains = PdGains(kp=(90.0, 160.0), kv=(19.0, 25.0))
    kp, kv = np.array(gains.kp), np.array(gains.kv)
    q, qd = np.array([0.4, -0.9]), np.array([0.7, -1.3])
    q_d, qd_d, qdd_d = np.array([0.5, -0.6]), np.array([0.2, 0.1]), np.array([1.5, -2.0])
    e, ed = q_d - q, qd_d - qd
    ctc = CtcPdController(dyn, 0.01, gains)
    ctc.reset(_one_point(q_d, qd_d, qdd_d), q, qd)
    M0, N0, G0 = _closed_form(np.zeros(2), np.zeros(2))
    np.testing.assert_allclose(ctc.compute(0, q, qd), M0 @ (kp * e + kv * ed) + N0 + G0, rtol=1e-10, atol=1e-10)
    ct = ComputedTorqueController(dyn, 0.01, gains)
    ct.reset(_one_point(q_d, qd_d, qdd_d), q, qd)
    M, N, G = _closed_form(q, qd)
    np.testing.assert_allclose(ct.compute(0, q, qd), M @ (qdd_d + kp * e + kv * ed) + N + G, rtol=1e-10, atol=1e-10)


SEVEN_RUNS = [("ctc-pd", None), ("computed-torque", None), ("hybrid", None),
              ("mpc", "initial"), ("mpc", "current"), ("mpc", "predicted")]  # fmt: skip


@pytest.mark.parametrize(("controller", "linearisation"), SEVEN_RUNS)
def test_every_controller_reaches_on_the_seven_joint_arm(seven, controller, linearisation):
    """Every controller (the MPC with each linearisation) runs ``reach`` on the seven-joint
    servo arm with its gripper held: no divergence, no QP fallback, the clipped tracking
    score below 0.15 rad over the move (computed torque, with the exact model, below 5 mrad),
    per-joint metrics of length 7 named after the arm's joints."""
    params = default_parameters(seven)
    if linearisation is not None:
        params = replace(params, mpc=replace(params.mpc, linearisation=linearisation))
    sc = get_scenario("reach", seven).with_duration(1.2)
    m = run(controller, sc, params, robot=seven).metrics
    assert m["status"] == "ok" and m["qp_fallbacks"] == 0, m.get("qp_fallback_reasons")
    assert m["tracking_clipped_rad"] < (0.005 if controller == "computed-torque" else 0.15)
    assert m["robot"] == "seven" and m["joint_names"] == [f"j{i}" for i in range(1, 8)]
    assert len(m["rms_error_rad"]) == len(m["limit_violation_max_rad"]) == 7
    assert m["torque_limit_nm"] == [87.0, 87.0, 87.0, 87.0, 12.0, 10.0, 9.0]


def test_mpc_does_not_cross_the_limit_the_scenario_aims_past(seven):
    """``limits`` sends one joint (j2, the one whose start lies nearest a limit) 0.2 rad past
    its range; the MPC stops at the limit: its largest violation is at most 1e-5 rad (the
    default ``mpc.violation_tol``), while CTC-PD, which knows no limits, crosses."""
    sc = get_scenario("limits", seven)
    j = 1
    assert sc.q_goal[j] == pytest.approx(seven.limits.q_max[j] + 0.2)
    sc = sc.with_duration(2.5)
    m = run("mpc", sc, robot=seven).metrics
    assert m["status"] == "ok" and m["qp_fallbacks"] == 0
    assert max(m["limit_violation_max_rad"]) <= 1e-5
    assert m["limit_violation_max_rad"][j] < run("ctc-pd", sc, robot=seven).metrics["limit_violation_max_rad"][j]


def test_default_parameters_derive_from_the_model(seven):
    """The IRp-6's default set is the paper's; another arm's has kp = wn^2, kv = 2 zeta wn
    on every joint, uniform psi, lam_j tau_j^2 / psi the paper's geometric mean of the same
    ratio, and the hybrid's MPC on the last three joints; another split (by names or
    indices) gets the same derived values for its joints."""
    irp6 = irp6_robot()
    assert to_toml(default_parameters(irp6)) == to_toml(ControllerSet().validated())
    assert ControllerSet().joints == irp6.limits.names == MujocoDynamics(irp6.plant).limits.names
    p = default_parameters(seven)
    assert p.joints == seven.limits.names and p.Ts == 0.01
    np.testing.assert_array_equal(p.ctc_pd.kp, np.full(7, OMEGA_N**2))
    np.testing.assert_array_equal(p.computed_torque.kv, np.full(7, 2 * ZETA * OMEGA_N))
    paper = MpcParams()
    c = np.exp(np.mean(np.log(np.array(paper.lam) * PAPER.torque_limit**2 / np.array(paper.psi))))
    tau = seven.limits.torque_limit
    assert np.ptp(p.mpc.psi) == 0.0
    np.testing.assert_allclose(np.array(p.mpc.lam) * tau**2 / np.array(p.mpc.psi), c, rtol=1e-12)
    assert p.hybrid.pd_joints == (0, 1, 2, 3) and p.hybrid.mpc_joints(7) == (4, 5, 6)
    np.testing.assert_allclose(np.array(p.hybrid.mpc.lam) * tau[4:] ** 2 / np.array(p.hybrid.mpc.psi), c, rtol=1e-12)
    named = default_parameters(seven, ["j1", "j2"])  # another split, by names: its joints' derived values
    assert named.hybrid.pd_joints == (0, 1) and named.hybrid.mpc_joints(7) == (2, 3, 4, 5, 6)
    np.testing.assert_array_equal(named.hybrid.gains.kp, [OMEGA_N**2] * 2)
    np.testing.assert_allclose(np.array(named.hybrid.mpc.lam) * tau[2:] ** 2 / PSI, c, rtol=1e-12)
    assert default_parameters(seven, [5, 6]).hybrid.mpc_joints(7) == (0, 1, 2, 3, 4)
    with pytest.raises(ParameterError, match="hybrid.pd_joints must be distinct joint indices 0..6 or names"):
        replace(p, hybrid=replace(p.hybrid, pd_joints=("j1", "wrist"))).validated()


def test_torque_rate_limit_bounds_the_plant_and_the_mpc(two_link):
    """A ``[robot] torque_rate_limit`` r bounds every controller's applied torque: each step
    it moves toward the command by at most r Ts (from the gravity hold at the start); the
    MPC's increment bound is min(du_max, r Ts) and its commands keep it."""
    rate = 200.0  # N m/s: 2 N m per 10 ms step
    robot = load_robot(two_link.source, RobotOptions(torque_rate_limit=rate))
    np.testing.assert_array_equal(robot.limits.torque_rate_limit, [rate, rate])
    dyn = MujocoDynamics(robot.plant, limits=robot.limits)
    sc = scenarios_for(robot)["reach"].with_duration(0.3)
    ctc = CtcPdController(dyn, 0.01, PdGains(kp=(4000.0, 4000.0), kv=(100.0, 100.0)))
    log = ClosedLoop(robot.plant, ctc, replace(sc, q_goal=sc.q_start + 0.5).trajectory(), 0.3).run()
    prev = np.vstack([dyn.gravity(sc.q_start), log.tau[:-1]])
    expected = np.clip(np.clip(log.tau_cmd, prev - rate * 0.01, prev + rate * 0.01), -robot.limits.torque_limit,
                       robot.limits.torque_limit)  # fmt: skip
    np.testing.assert_allclose(log.tau, expected, rtol=0, atol=1e-9)
    assert np.max(np.abs(np.diff(log.tau, axis=0))) == pytest.approx(rate * 0.01)  # the limit is reached
    mpc = MpcController(dyn, 0.01, replace(default_parameters(robot).mpc, du_max=(5.0, 1.0)))
    np.testing.assert_array_equal(mpc.mpc.du_max, [2.0, 1.0])
    res = run("mpc", sc, robot=robot)
    assert res.metrics["status"] == "ok" and res.metrics["qp_fallbacks"] == 0
    assert np.max(np.abs(np.diff(res.log.tau_cmd, axis=0))) <= rate * 0.01 + 1e-9


def test_reach_and_limits_scenarios_of_an_arm(seven):
    """``reach`` moves every joint 0.5 rad (less where its range ends first), keeping 20 %
    of each span free at both ends; its move time is the shortest (to 0.1 s) in which the
    torque of the quintic's peak acceleration (M(q0) a) plus the viscous friction at its peak
    velocity stays within what half of every torque limit leaves beside gravity (at least a
    tenth of the limit)."""
    sc = scenarios_for(seven)
    assert sorted(sc) == ["limits", "reach"] and sorted(scenarios_for(irp6_robot())) == ["limits", "paper"]
    reach, lim = sc["reach"], seven.limits
    np.testing.assert_array_equal(reach.q_start, seven.start)
    ranged = lim.limited
    lo, hi, goal = lim.q_min[ranged], lim.q_max[ranged], reach.q_goal[ranged]
    assert not ranged[2] and reach.q_goal[2] == reach.q_start[2] + 0.5  # j3 has no range: the full step up
    assert np.all(goal >= lo + 0.2 * (hi - lo) - 1e-12) and np.all(goal <= hi - 0.2 * (hi - lo) + 1e-12)
    assert np.all(np.abs(reach.q_goal - reach.q_start) <= 0.5 + 1e-12)
    dyn = MujocoDynamics(seven.plant, limits=lim)
    delta = reach.q_goal - reach.q_start
    A = np.abs(dyn(reach.q_start, np.zeros(7)).M @ (10 / math.sqrt(3) * delta))  # quintic: s''_max = 10 / sqrt(3)
    B = np.abs(seven.plant.dof_damping * 1.875 * delta)  # s'_max = 15 / 8
    G = np.maximum(np.abs(dyn.gravity(reach.q_start)), np.abs(dyn.gravity(reach.q_goal)))
    budget = np.maximum(0.5 * lim.torque_limit - G, 0.1 * lim.torque_limit)
    assert np.all(A / reach.t_f**2 + B / reach.t_f <= budget + 1e-9)
    t = reach.t_f - 0.1
    assert reach.t_f == 0.5 or np.any(A / t**2 + B / t > budget)
    assert reach.duration == reach.t_f + 3.0
    with pytest.raises(ParameterError, match=r"unknown scenario 'paper' for 'seven'; expected one of \['reach'"):
        get_scenario("paper", seven)


def test_scenario_file(seven, tmp_path):
    """A scenario file gives start (a keyframe or a pose), goal, move time, duration and
    profile; a bad key or value is one line naming it."""
    f = write(tmp_path, "pick.toml", 'start = "home"\ngoal = [0.1, 0.2, 0.3, -1.0, 0.0, 1.0, 0.0]\nmove_time = 0.8\n'
                                     'duration = 1.5\nprofile = "septic"\n')  # fmt: skip
    sc = load_scenario_file(str(f), seven)
    assert (sc.name, sc.t_f, sc.duration, sc.kind) == ("pick", 0.8, 1.5, "septic")
    np.testing.assert_array_equal(sc.q_start, seven.start)
    np.testing.assert_array_equal(sc.q_goal, [0.1, 0.2, 0.3, -1.0, 0.0, 1.0, 0.0])
    for text, message in (
        ("goal = [0.1]\n", "scenario.goal must be a keyframe name or a list of 7 finite positions"),
        ('goal = "nowhere"\n', "scenario.goal = 'nowhere' is no keyframe of 'seven'"),
        ("goal = [0, 0, 0, -1, 0, 1, 0]\nmove_time = -1\n", "scenario.move_time must be a number of seconds"),
        ('goal = [0, 0, 0, -1, 0, 1, 0]\nprofile = "linear"\n', "scenario.profile must be one of"),
        ("goal = [0, 0, 0, -1, 0, 1, 0]\nspeed = 1\n", "scenario.speed is not a scenario key"),
        ("start = [0, 0, 0, -1, 0, 1, 0]\n", "has no goal"),
    ):
        with pytest.raises(ParameterError, match=message):
            load_scenario_file(str(write(tmp_path, "bad.toml", text)), seven)


def test_run_robot_without_torque_limit_then_the_robot_table(tmp_path, capsys):
    """``irp6 run --robot`` on a model without torque limits: one line naming the joints,
    exit 2, nothing written; a ``[robot] torque_limit`` in --params-file completes it, the
    run's params.toml keeps that table, and the run repeats from its folder exactly."""
    model = write(tmp_path, "bare.xml", seven_joint_xml(forcerange=False))
    out = tmp_path / "out"
    base = ["run", "--controller", "mpc", "--robot", str(model), "--duration", "0.3"]
    assert main([*base, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "torque limit" in err and "j1" in err and not out.exists()
    table = write(tmp_path, "limits.toml", "[robot]\ntorque_limit = [87, 87, 87, 87, 12, 12, 12]\n")
    assert main([*base, "--params-file", str(table), "--out", str(out)]) == 0
    params = (out / "params.toml").read_text()
    assert "[robot]\ntorque_limit = [87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0]" in params
    assert main([*base, "--params-file", str(out / "params.toml"), "--out", str(tmp_path / "again")]) == 0
    first, again = (load_json_strict(p / "metrics.json") for p in (out, tmp_path / "again"))
    same = TIMING_KEYS | {"params"}  # the label: "defaults", then "defaults+overrides" (the file's values)
    assert {k: v for k, v in first.items() if k not in same} == {k: v for k, v in again.items() if k not in same}
    assert first["params"] == "defaults" and first["torque_limit_nm"][4:] == [12.0, 12.0, 12.0]


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--params", "paper"], "--params paper is a parameter set of the IRp-6"),
        (["--scenario", "paper"], "unknown scenario 'paper' for 'seven'"),
        (["--set", "hybrid.pd_joints=['j9']"], "hybrid.pd_joints must be distinct joint indices 0..6 or names"),
        (["--set", "robot.torque_limit=5"], "the robot's options go in --params-file's [robot] table"),
        (["--scenario", "reach", "--scenario-file", "x.toml"], "--scenario and --scenario-file name two scenarios"),
    ],
)
def test_run_robot_bad_input_one_line(seven, tmp_path, capsys, extra, message):
    """Bad input with --robot: one line, exit 2, before any output is made."""
    out = tmp_path / "out"
    code = main(["run", "--controller", "mpc", "--robot", seven.source, *extra, "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and message in err and not out.exists()


def test_irp6_refuses_a_robot_table_and_help_lists_scenarios(tmp_path, capsys):
    """Without --robot a [robot] table is refused in one line (the IRp-6's limits are the
    paper's); ``irp6 run --help`` lists every scenario and the scenario file."""
    table = write(tmp_path, "t.toml", "[robot]\ntorque_limit = 5\n")
    assert main(["run", "--controller", "ctc-pd", "--params-file", str(table), "--out", str(tmp_path / "o")]) == 2
    assert "a [robot] table goes with --robot" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["run", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    for word in ("paper:", "limits:", "reach:", "--scenario-file", "--robot"):
        assert word in text


def test_simulation_steps_an_arm(seven):
    """A stepped :class:`Simulation` of another arm runs its ``reach`` with its defaults,
    its limits in the log, and takes a new hybrid split between steps."""
    from irp6_mj.simulation.stepping import Simulation

    sim = Simulation("hybrid", robot=seven, duration=0.2)
    assert sim.scenario.name == "reach" and sim.params.joints == seven.limits.names
    sim.step(5)
    sim.set_params({"hybrid.pd_joints": [0, 1, 2], "hybrid.gains.kp": 400.0, "hybrid.gains.kv": 40.0,
                    "hybrid.mpc.psi": 900.0, "hybrid.mpc.lam": 1e-6})  # fmt: skip
    assert sim.loop.controller.params.mpc_joints(7) == (3, 4, 5, 6)
    sim.run()
    m = sim.metrics()
    assert m["status"] == "ok" and m["robot"] == "seven" and len(m["final_error_rad"]) == 7
    assert sim.loop.log.limits.names == seven.limits.names


def test_faults_on_an_arm(seven):
    """A torque pulse on joint 7 of the seven-joint arm pushes that joint alone (the fault
    is validated against the arm's joints: joint 8 is refused)."""
    from irp6_mj.simulation.faults import TorquePulse, run_with_faults

    sc = get_scenario("reach", seven).with_duration(0.3)
    pulse = TorquePulse(joint=7, magnitude_nm=5.0, t_start_s=0.1, duration_s=0.05)
    np.testing.assert_array_equal(pulse(0.12, 7), [0, 0, 0, 0, 0, 0, 5.0])
    hit = run_with_faults("computed-torque", sc, None, [pulse], robot=seven)
    calm = run("computed-torque", sc, robot=seven)
    moved = np.max(np.abs(hit.log.q - calm.log.q), axis=0)
    assert moved[6] > 1e-3 and hit.metrics["faults"][0]["joint"] == 7
    with pytest.raises(ParameterError, match="pulse.joint"):
        run_with_faults("ctc-pd", sc, None, [replace(pulse, joint=8)], robot=seven)


def test_compare_robot_writes_every_controllers_run(seven, tmp_path, capsys):
    """``irp6 compare --robot`` runs the four controllers on the arm's ``reach``; with
    ``--logs`` each run's params.toml holds the derived set of the arm's seven joints."""
    out = tmp_path / "cmp"
    assert main(["compare", "--robot", seven.source, "--duration", "0.2", "--logs", "--out", str(out)]) == 0
    rows = load_json_strict(out / "compare.json")
    assert [r["controller"] for r in rows] == ["ctc-pd", "computed-torque", "mpc", "hybrid"]
    assert {(r["robot"], r["scenario"], r["params"], r["status"]) for r in rows} == {
        ("seven", "reach", "defaults", "ok")
    }
    text = (out / "mpc" / "params.toml").read_text()
    assert 'joints = ["j1", "j2", "j3", "j4", "j5", "j6", "j7"]' in text and "[robot]" not in text
    assert "RMS err j1-4" in capsys.readouterr().out
