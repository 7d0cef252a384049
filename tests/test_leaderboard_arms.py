"""The leaderboard on any arm: the arm's own tasks inside its ranges, perturbed plants that
apply what the arm can take (and name what it cannot), run keys that never mix two arms,
and ``irp6 leaderboard --robot / --robots`` (one table across arms, the IRp-6 included)."""

from __future__ import annotations

import json

import mujoco
import numpy as np
import pytest
from arms import seven_joint_xml, two_link_xml, write
from test_leaderboard_records import fake_execute_task  # the deterministic stand-in

from irp6_mj.cli import main
from irp6_mj.model.arm_options import robot_options
from irp6_mj.model.plant import PlantPerturbation
from irp6_mj.studies.leaderboard import Setup, judge
from irp6_mj.studies.leaderboard import tasks as lb_tasks
from irp6_mj.studies.leaderboard.across import across_document, across_markdown
from irp6_mj.studies.leaderboard.arm_tasks import SETTLE_HOLD_S, arm_tasks, limit_margin
from irp6_mj.studies.leaderboard.arms import ArmRef, arm_robot, link_bodies, not_applicable, perturbed_arm
from irp6_mj.studies.leaderboard.records import check_record
from irp6_mj.studies.leaderboard.study import LeaderboardSpec
from irp6_mj.studies.leaderboard.tasks import default_entries, execute_task, make_run


@pytest.fixture(scope="module")
def seven(tmp_path_factory):
    return ArmRef(str(write(tmp_path_factory.mktemp("arms"), "seven.xml", seven_joint_xml())))


@pytest.fixture(scope="module")
def two(tmp_path_factory):
    return ArmRef(str(write(tmp_path_factory.mktemp("arms"), "two.xml", two_link_xml())))


def test_arm_tasks_lie_inside_the_arms_ranges_with_a_limit_keeping_task(seven, two):
    """An arm's reach and fast reach are its reach scenario (the fast one quicker) held long
    enough to settle; the limit-keeping task takes every ranged joint to a margin inside
    the limit on the side it moves toward; an arm without ranges has no such task."""
    reach, fast, lim = arm_tasks(seven)
    robot = arm_robot(seven)
    assert (reach.arm, reach.limit_keeping, lim.limit_keeping) == ("seven", False, True)
    assert fast.q_goal == reach.q_goal and fast.t_f < reach.t_f
    assert reach.duration_s == pytest.approx(reach.t_f + SETTLE_HOLD_S)
    for t in (reach, fast, lim):
        t.validated()
    lo, hi = robot.limits.q_min, robot.limits.q_max
    start, goal, edge = (np.array(x) for x in (reach.q_start, reach.q_goal, lim.q_goal))
    for j in range(robot.n):
        if not robot.limits.limited[j]:
            assert edge[j] == goal[j]  # j3 has no range: it moves as in the reach
            continue
        m = limit_margin(lo[j], hi[j])
        assert edge[j] == pytest.approx(hi[j] - m if goal[j] >= start[j] else lo[j] + m)
    assert [t.name for t in arm_tasks(two)] == ["reach", "fast_reach"]


def test_entries_and_criteria_of_an_arm(two, seven):
    """An arm's rows are every controller under its default set; a criterion the arm cannot
    be perturbed by (friction on an arm without damping) is left out and named."""
    spec = LeaderboardSpec(levels=1, seeds=1, seeds_mixed=1, arm=two).validated()
    assert [e.name for e in spec.entries] == [e.name for e in default_entries(two)]
    assert {e.params_name for e in spec.entries} == {"default"}
    assert "friction" not in spec.criteria and "payload" in spec.criteria
    assert "friction" in not_applicable(arm_robot(two)) and not_applicable(arm_robot(seven)) == {}
    assert spec.describe()["arm"] == "two"


def test_perturbed_arm_scales_damping_and_link_masses_and_adds_the_payload(seven):
    """Friction scales every arm joint's damping; mass scales each link's mass and inertia
    by its factor; a payload m adds m to the last link, and the gravity torque it adds is
    J_p^T m g at its point (computed independently from the nominal model's Jacobian)."""
    robot = arm_robot(seven)
    nominal = robot.plant
    fr = perturbed_arm(robot, PlantPerturbation(friction_scale=3.0))
    assert np.allclose(fr.dof_damping, 3.0 * nominal.dof_damping)
    p = PlantPerturbation(mass_spread=0.3, mass_seed=4)
    ms = perturbed_arm(robot, p)
    links = link_bodies(nominal)
    f = p.mass_factors(len(links))
    assert np.allclose(ms.body_mass[links], f * nominal.body_mass[links])
    assert np.allclose(ms.body_inertia[links], f[:, None] * nominal.body_inertia[links])
    m = 2.0
    pay = perturbed_arm(robot, PlantPerturbation(payload_kg=m))
    assert pay.body_mass.sum() == pytest.approx(nominal.body_mass.sum() + m)
    q = robot.start
    d0, d1 = mujoco.MjData(nominal), mujoco.MjData(pay)
    for model, d in ((nominal, d0), (pay, d1)):
        d.qpos[:] = q
        mujoco.mj_forward(model, d)
    last = links[-1]
    carried = [b for b in range(nominal.nbody) if nominal.body_weldid[b] == last]
    point = (nominal.body_mass[carried] @ d0.xipos[carried]) / nominal.body_mass[carried].sum()
    jac = np.zeros((3, nominal.nv))
    mujoco.mj_jac(nominal, d0, jac, None, point, last)
    expected = d0.qfrc_bias - jac.T @ (m * nominal.opt.gravity)
    assert np.allclose(d1.qfrc_bias, expected, rtol=1e-9, atol=1e-9)


def test_run_keys_never_mix_arms(seven, tmp_path):
    """The same controller, set and task shape on two arms (a changed torque limit, an
    edited model file) have different keys: a record of one is never read as the other's."""
    task = arm_tasks(seven)[0]
    entry = default_entries(seven)[0]
    key = make_run(entry.controller, entry.params(), task, Setup()).key
    other = ArmRef(seven.source, robot_options({"torque_limit": 50}))
    task_o = arm_tasks(other)[0]
    assert make_run(entry.controller, default_entries(other)[0].params(), task_o, Setup()).key != key
    edited = write(tmp_path, "seven.xml", seven_joint_xml().replace('mass="0.74"', 'mass="0.75"'))
    ref_e = ArmRef(str(edited))
    assert make_run(entry.controller, default_entries(ref_e)[0].params(), arm_tasks(ref_e)[0], Setup()).key != key


def test_a_perturbed_run_on_a_two_link_arm_gives_a_record_that_checks(two):
    """A real run on the two-link arm, with torque noise and pulses sized by its own torque
    limits: a record whose key and values check, judged by the one rule."""
    task = arm_tasks(two)[0]
    entry = next(e for e in default_entries(two) if e.controller == "computed-torque")
    setup = Setup(torque_noise=0.01, torque_seed=1, perturbation=0.05, perturbation_seed=2, payload_kg=0.1)
    run = make_run(entry.controller, entry.params(), task, setup)
    rec = execute_task(run)
    assert check_record(rec, run.key, run.spec) is None
    assert rec["summary"]["status"] == "ok" and isinstance(judge(rec["summary"])["success"], bool)


def _lb(argv, capsys):
    try:
        rc = main(["leaderboard", "--levels", "1", "--seeds", "1", "--seeds-mixed", "1", "--workers", "1", *argv])
    except SystemExit as exc:
        rc = exc.code
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


def test_robots_gives_one_leaderboard_per_arm_and_a_table_across(two, tmp_path, monkeypatch, capsys):
    """``--robots irp6,FILE``: each arm's leaderboard in its own folder, the table across arms
    (a column per arm, a row per controller family, the unapplied criteria named); a rerun
    resumes every run from the records in the folder the first run marked as its output."""
    from irp6_mj.studies.leaderboard import figure

    monkeypatch.setattr(lb_tasks, "execute_task", fake_execute_task)
    for name in ("curves_figure", "summary_figure"):  # matplotlib's seconds; the figures have their own test
        monkeypatch.setattr(figure, name, lambda doc, *args: args[-1].write_bytes(b"png"))
    out = tmp_path / "lb"
    rc, text, err = _lb(["--robots", f"irp6,{two.source}", "--out", str(out)], capsys)
    assert rc == 0, err
    assert (out / "irp6" / "leaderboard.json").exists() and (out / "two" / "leaderboard.json").exists()
    across = json.loads((out / "arms.json").read_text())
    assert list(across["arms"]) == ["irp6", "two"]
    assert "friction" in across["arms"]["two"]["not_applicable"]
    two_doc = json.loads((out / "two" / "leaderboard.json").read_text())
    assert two_doc["arm_identity"]["name"] == "two" and len(two_doc["arm_identity"]["model_sha256"]) == 64
    md = (out / "arms.md").read_text()
    assert "| family | irp6 | two |" in md and "| hybrid | fails at nominal (settled)" in md
    assert "two: friction:" in md and md in text
    assert (out / ".irp6-output").read_text() == "irp6 leaderboard\n"  # marked: the rerun may resume in it
    rc, text, _ = _lb(["--robots", f"irp6,{two.source}", "--out", str(out)], capsys)
    assert rc == 0 and "irp6: ran 0 of" in text and "two: ran 0 of" in text


def test_across_table_on_a_hand_made_document():
    """A family's cell is its best passing row's overall score, or the clauses all its rows
    failed at nominal; a limit-keeping task says whether it keeps them."""
    nominal = {"reach": {"a/x": {"success": True, "failed": []}, "a/y": {"success": True, "failed": []},
                         "b/x": {"success": False, "failed": ["settled"]}},
               "limits": {"a/x": {"success": True, "failed": []}, "a/y": {"success": True, "failed": []},
                          "b/x": {"success": False, "failed": ["limits"]}}}  # fmt: skip
    doc = {"rows": {"a/x": {"controller": "mpc"}, "a/y": {"controller": "mpc"}, "b/x": {"controller": "hybrid"}},
           "nominal": nominal, "criteria": {}, "fingerprint": {},
           "leaderboard": {"tasks": {"reach": {"limit_keeping": False}, "limits": {"limit_keeping": True}}},
           "scores": {"reach": {"a/x": {"overall": {"score": 40.0, "lo": 30.0, "hi": 50.0}},
                                "a/y": {"overall": {"score": 70.0, "lo": 60.0, "hi": 80.0}}}}}  # fmt: skip
    table = across_document({"arm": doc})
    cells = table["arms"]["arm"]["cells"]
    assert cells["mpc"]["reach"] == {"row": "a/y", "score": 70.0, "lo": 60.0, "hi": 80.0}
    assert cells["hybrid"]["reach"] == {"fails": ["settled"]} and cells["mpc"]["limits"]["passes"]
    assert cells["ctc-pd"]["reach"] == {"absent": True}
    md = across_markdown(table)
    assert "| mpc | 70 (60-80) |" in md and "| hybrid | fails at nominal (limits) |" in md
    flat = json.loads(json.dumps(doc))  # a second arm: no limit-keeping task, a score without spread
    flat["leaderboard"]["tasks"].pop("limits")
    flat["scores"]["reach"]["a/y"]["overall"] = {"score": 55.0, "lo": 55.0, "hi": 55.0}
    md = across_markdown(across_document({"arm": doc, "flat": flat}))
    assert "| mpc | 70 (60-80) | 55 |" in md and "| mpc | keeps them | no such task |" in md


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--robot", "{t}/missing.xml"], "missing.xml"),
        (["--robot", "{two}", "--robots", "irp6"], "--robot and --robots both name arms"),
        (["--robots", "irp6,irp6"], "expected distinct arms"),
        (["--robots", "irp6,{t}/missing.xml"], "--robots item '"),
        (["--params-file", "{t}/p.toml"], "goes with --robot"),
    ],
)
def test_bad_arms_one_line_exit_2_before_any_run(argv, message, two, tmp_path, monkeypatch, capsys):
    """A bad arm option is one line and exit 2, before any run and with nothing written."""

    def must_not_run(run):
        raise AssertionError("a simulation started")

    monkeypatch.setattr(lb_tasks, "execute_task", must_not_run)
    (tmp_path / "p.toml").write_text("[robot]\ntorque_limit = 5\n")
    argv = [a.format(t=tmp_path, two=two.source) for a in argv]
    rc, _, err = _lb([*argv, "--out", str(tmp_path / "o")], capsys)
    assert rc == 2 and err.count("\n") == 1 and message in err and "Traceback" not in err
    assert not (tmp_path / "o").exists()


def test_torque_noise_and_pulses_are_sized_by_the_arms_own_limits():
    """On a seven-joint arm, torque noise and the perturbation pulses are n-vectors, each
    pulse its joint's share of that joint's own torque limit; with the IRp-6's limits the
    draws are the IRp-6's."""
    from irp6_mj.model.params import PAPER
    from irp6_mj.studies.leaderboard import RandomPerturbations, TorqueNoise

    limit = (87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 9.0)
    noise = TorqueNoise(0.1, 3, limit).validated().build()
    assert noise(5, np.zeros(7)).shape == (7,)
    rp = RandomPerturbations(0.5, 11, 40, 0.1, 6.0, limit).validated()
    pulses = rp.pulses()
    assert {p.joint for p in pulses} == set(range(1, 8))  # 40 draws reach every joint, the 7th included
    for p in pulses:
        assert abs(p.magnitude_nm) == pytest.approx(0.5 * limit[p.joint - 1])
        mid = p.t_start_s + 0.5 * p.duration_s
        alone = [o for o in pulses if o.t_start_s <= mid < o.t_start_s + o.duration_s]
        if len(alone) == 1:
            tau = rp.build()(mid)
            assert tau.shape == (7,) and tau[p.joint - 1] == p.magnitude_nm and np.count_nonzero(tau) == 1
    same = RandomPerturbations(0.5, 11, 3, 0.1, 6.0, tuple(PAPER.torque_limit)).validated().pulses()
    assert same == RandomPerturbations(0.5, 11, 3, 0.1, 6.0).validated().pulses()


def test_robot_gives_that_arms_leaderboard_in_out(two, tmp_path, monkeypatch, capsys):
    """``--robot FILE``: the arm's leaderboard in OUT itself (its tasks and rows, the arm named
    in the document and the CSV), no table across arms."""
    from irp6_mj.studies.leaderboard import figure

    monkeypatch.setattr(lb_tasks, "execute_task", fake_execute_task)
    for name in ("curves_figure", "summary_figure"):
        monkeypatch.setattr(figure, name, lambda doc, *args: args[-1].write_bytes(b"png"))
    rc, text, err = _lb(["--robot", two.source, "--out", str(tmp_path / "lb")], capsys)
    assert rc == 0, err
    doc = json.loads((tmp_path / "lb" / "leaderboard.json").read_text())
    assert doc["leaderboard"]["arm"] == "two" and list(doc["leaderboard"]["tasks"]) == ["reach", "fast_reach"]
    assert "Not applied on two: friction" in (tmp_path / "lb" / "leaderboard.md").read_text()
    rows = (tmp_path / "lb" / "leaderboard.csv").read_text().splitlines()
    assert all(",two," in r for r in rows[1:]) and not (tmp_path / "lb" / "arms.md").exists()
