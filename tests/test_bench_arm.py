"""``irp6 bench --robot``: every controller timed on another arm, its fixed-model MPC step
against the IRp-6's in the same rounds, the targets judged from the section, and bad input
refused before anything is timed. Speed is never asserted (timings depend on the load)."""

from __future__ import annotations

import pytest
from arms import seven_joint_xml, write

from irp6_mj.cli import main
from irp6_mj.model.robots import load_robot
from irp6_mj.studies.bench.arm import ARM_STEP_RATIO_MAX, add_arm, arm_lines, arm_targets, measure_arm
from irp6_mj.studies.bench.settings import BENCH_CONTROLLERS, STEP_KEY


@pytest.fixture(scope="module")
def section(tmp_path_factory):
    robot = load_robot(str(write(tmp_path_factory.mktemp("arm"), "seven.xml", seven_joint_xml())))
    return measure_arm(robot, 1, duration=0.15)


def test_arm_section_times_every_controller_and_both_fixed_steps(section):
    """The section names the arm, times each controller's step on it, and the fixed-model
    MPC's steps with a QP on it and on the IRp-6; the ratio is theirs, medians."""
    assert (section["robot"], section["joints"], section["scenario"], section["irp6_scenario"]) == (
        "seven",
        7,
        "reach",
        "paper",
    )
    assert section["joint_names"] == ["j1", "j2", "j3", "j4", "j5", "j6", "j7"]
    for c in BENCH_CONTROLLERS:
        assert section["steps_us"][STEP_KEY[c]]["median"] > 0 and section["status"][c] == "ok"
    a, b = section["fixed_mpc_qp_step_us"]["median"], section["irp6_fixed_mpc_qp_step_us"]["median"]
    assert section["fixed_mpc_step_over_irp6"] == pytest.approx(a / b)
    assert section["fallbacks"] == 0 and section["judged"] is True
    assert 0 < section["qp_steps_share"]["irp6_fixed"] <= 1


def test_arm_targets_pass_fail_and_unjudged():
    """The ratio passes at or below 1.6 and fails above; an arm of more than seven joints is
    recorded, not judged; a fallback fails; a quick bench judges nothing."""

    def verdict(ratio, fb=0, joints=7, judged=True):
        arm = {"robot": "x", "joints": joints, "fixed_mpc_step_over_irp6": ratio, "fallbacks": fb,
               "judged": joints <= 7}  # fmt: skip
        t = arm_targets({"arm": arm}, judged=judged)
        return t["arm_fixed_over_irp6"]["pass"], t["arm_mpc_fallbacks"]["pass"]

    assert verdict(ARM_STEP_RATIO_MAX) == (True, True)
    assert verdict(1.7) == (False, True)
    assert verdict(3.0, joints=9) == (None, True)
    assert verdict(1.0, fb=2) == (True, False)
    assert verdict(1.0, judged=False) == (None, None)


def test_add_arm_joins_the_benchs_targets(section, monkeypatch):
    """``add_arm`` puts the section and its targets into a bench and recomputes ``all_pass``."""
    import irp6_mj.studies.bench.arm as arm_mod

    monkeypatch.setattr(arm_mod, "measure_arm", lambda robot, repeats, say=None: dict(section, fallbacks=1))
    bench = {"settings": {"repeats": 1, "quick": False}, "targets": {"t": {"pass": True}, "all_pass": True}}
    add_arm(bench, None, say=None)
    assert bench["arm"]["robot"] == "seven" and bench["targets"]["arm_mpc_fallbacks"]["pass"] is False
    assert bench["targets"]["all_pass"] is False
    text = arm_lines(bench)
    assert "seven (7 joints, scenario reach)" in text and "1 QP fallbacks" in text and "IRp-6 on paper" in text


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--robot", "{t}/missing.xml"], "missing.xml"),
        (["--params-file", "{t}/p.toml"], "--params-file goes with --robot"),
        (["--robot", "{t}/seven.xml", "--params-file", "{t}/p.toml"], "robot.nope is not a robot option"),
    ],
)
def test_bad_robot_one_line_exit_2_before_timing(argv, message, tmp_path, capsys):
    """A bad arm is one line and exit 2, before anything is timed or written."""
    write(tmp_path, "seven.xml", seven_joint_xml())
    (tmp_path / "p.toml").write_text("[robot]\nnope = 1\n")
    argv = [a.format(t=tmp_path) for a in argv]
    rc = main(["bench", "--quick", "--no-render", "--json", str(tmp_path / "o" / "b.json"), "--table",
               str(tmp_path / "o" / "b.md"), *argv])  # fmt: skip
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and message in err and "Traceback" not in err
    assert not (tmp_path / "o").exists()
