"""Any arm as a torque-driven arm (model.arm): the actuators become torque motors with the
model's limits, the gripper is held at the start pose, and every model the converter cannot
take is refused in one line naming the element."""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import pytest
from arms import seven_joint_xml, write

from irp6_mj.cli import main
from irp6_mj.errors import ModelError, ParameterError
from irp6_mj.model.arm import torque_arm, write_model
from irp6_mj.model.arm_check import chain_inertia
from irp6_mj.model.arm_options import RobotOptions, load_robot_options, robot_options
from irp6_mj.model.mjcf import SCENE_XML
from irp6_mj.model.params import PAPER

HOME = np.array([0, 0.3, 0, -1.57, 0, 1.57, -0.78])
"""The seven-joint arm's ``home`` keyframe (arm joints); its fingers are at 0.03 and 0.01 m."""
COUPLED = ('<tendon><fixed name="couple"><joint joint="j2" coef="1"/><joint joint="j3" coef="1"/></fixed></tendon>'
           '<actuator><motor name="tm" tendon="couple" ctrlrange="-1 1"/></actuator>')  # fmt: skip
GRIPPER_TENDON = ('<tendon><fixed name="split"><joint joint="finger_left" coef="0.5"/><joint joint="finger_right" '
                  'coef="0.5"/></fixed></tendon><equality><joint joint1="finger_left" joint2="finger_right"/></equality>'
                  '<actuator><general name="grip" tendon="split" ctrlrange="0 255" forcerange="-100 100" '
                  'gainprm="0.0156" biasprm="0 -100 -10"/></actuator>')  # fmt: skip


def _arm(tmp_path, options=None, **kw):
    return torque_arm(write(tmp_path, "arm.xml", seven_joint_xml(**kw)), options)


@pytest.fixture(scope="module")
def seven(tmp_path_factory):
    return _arm(tmp_path_factory.mktemp("seven"))


def test_servos_become_torque_motors_with_the_models_limits(seven):
    """Each arm joint gets a motor (gain 1, no bias, gear 1, ctrlrange = +-limit): the
    limit from the actuator's forcerange (general with affine bias, position with kp/kv), or
    the joint's actuatorfrcrange where that is tighter or the actuator has none; ranges from
    jnt_range."""
    m = seven.model
    assert seven.joint_names == tuple(f"j{i}" for i in range(1, 8)) and seven.n == 7
    assert (m.nq, m.nv, m.nu) == (7, 7, 7)
    np.testing.assert_array_equal(seven.torque_limit, [87, 87, 87, 87, 12, 10, 9])
    assert seven.torque_limit_source[0] == "actuator 'a1' forcerange"
    assert seven.torque_limit_source[5:] == ("joint 'j6' actuatorfrcrange", "joint 'j7' actuatorfrcrange")
    assert [m.actuator(i).name for i in seven.actuator_ids] == [f"a{i}" for i in range(1, 8)]
    np.testing.assert_array_equal(m.actuator_ctrlrange, np.c_[-seven.torque_limit, seven.torque_limit])
    np.testing.assert_array_equal(m.actuator_gainprm[:, 0], 1.0)
    np.testing.assert_array_equal(m.actuator_biasprm, 0.0)
    assert set(m.actuator_biastype.tolist()) == {int(mujoco.mjtBias.mjBIAS_NONE)} and not m.actuator_forcelimited.any()
    assert set(m.actuator_dyntype.tolist()) == {int(mujoco.mjtDyn.mjDYN_NONE)}
    np.testing.assert_array_equal(m.actuator_gear[:, 0], 1.0)
    np.testing.assert_array_equal(m.actuator_armature, [0, 0, 0.2, 0, 0, 0, 0])  # a3's drive inertia kept
    assert not m.body_gravcomp.any()  # the controllers compensate gravity, not the plant
    np.testing.assert_array_equal(seven.lower, [-2.8, -1.7, -np.inf, -3.0, -2.8, -0.0175, -2.8])
    np.testing.assert_array_equal(seven.upper, [2.8, 1.7, np.inf, -0.07, 2.8, 3.75, 2.8])
    np.testing.assert_array_equal(seven.torque_rate_limit, np.inf)
    np.testing.assert_array_equal(seven.start, HOME)


def test_ctrl_is_the_joint_torque(seven):
    """With the converted model, ctrl [N m] reaches the joints unchanged, clamped at the limit."""
    d = mujoco.MjData(seven.model)
    d.ctrl[:] = [10, -20, 30, -40, 5, -100, 3]
    mujoco.mj_forward(seven.model, d)
    np.testing.assert_allclose(d.qfrc_actuator, [10, -20, 30, -40, 5, -10, 3], atol=1e-12)


def _in_a_frame(xml: str) -> str:
    """The left finger moved into a rotated ``<frame>``, the right one oriented by euler angles."""
    a, b = xml.index('<body name="left_finger"'), xml.index('<body name="right_finger"')
    xml = xml[:a] + '<frame pos="0.01 0 0" euler="0 0 0.5">' + xml[a:b].rstrip() + "</frame>\n" + xml[b:]
    return xml.replace(
        'name="right_finger" pos="0 0 0.0584" quat="0 0 0 1"', 'name="right_finger" pos="0 0 0.0584" euler="0 0 3.1"'
    )


@pytest.mark.parametrize("xml", [seven_joint_xml(), _in_a_frame(seven_joint_xml())], ids=["quat", "frame-and-euler"])
def test_fingers_are_held_where_the_start_pose_puts_them(xml):
    """The gripper's joints are welded at the home keyframe: every body of the converted
    model sits where the original model puts it at that keyframe (bodies in frames and with
    euler orientations too); their servos, sensors and keyframe entries are gone."""
    src = mujoco.MjModel.from_xml_string(xml)
    d0 = mujoco.MjData(src)
    mujoco.mj_resetDataKeyframe(src, d0, 0)
    mujoco.mj_kinematics(src, d0)
    arm = torque_arm(mujoco.MjSpec.from_string(xml))
    m = arm.model
    d = mujoco.MjData(m)
    d.qpos[:] = arm.start
    mujoco.mj_kinematics(m, d)
    for name in ("hand", "left_finger", "right_finger", "link7"):
        np.testing.assert_allclose(d.xpos[m.body(name).id], d0.xpos[src.body(name).id], atol=1e-12)
        np.testing.assert_allclose(d.xmat[m.body(name).id], d0.xmat[src.body(name).id], atol=1e-12)
    assert arm.held == ("finger_left", "finger_right")
    assert [m.sensor(i).name for i in range(m.nsensor)] == ["q1", "f1"]
    assert {m.key(k).name for k in range(m.nkey)} == {"home", "start"}
    np.testing.assert_array_equal(m.key("home").qpos, HOME)


def test_a_gripper_on_a_tendon_is_held_with_its_tendon(tmp_path):
    """Panda's gripper style (one actuator on a tendon over the fingers, an equality
    between them) is removed with the fingers, as is a finger's second (velocity) servo;
    the arm is unchanged."""
    arm = _arm(tmp_path, tendon=GRIPPER_TENDON)
    assert arm.n == 7 and arm.model.ntendon == 0 and arm.model.neq == 0 and arm.model.nu == 7
    arm = _arm(tmp_path, tendon='<actuator><velocity name="damp" joint="finger_left" kv="2"/></actuator>')
    assert arm.n == 7 and arm.held == ("finger_left", "finger_right")


def test_equalities_inside_the_held_gripper_are_removed(tmp_path):
    """A connect between two bodies that move as one once the fingers are held (a gripper's
    linkage) is removed; an inactive weld on the arm is kept as the model has it."""
    extra = ('<equality><connect name="link" body1="left_finger" body2="right_finger" anchor="0 0 0"/>'
             '<weld name="off" body1="link7" active="false"/></equality>')  # fmt: skip
    arm = _arm(tmp_path, tendon=extra)
    assert [arm.model.equality(e).name for e in range(arm.model.neq)] == ["off"]


TETRAHEDRON = "v 0 0 0\nv 0.05 0 0\nv 0 0.05 0\nv 0 0 0.05\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n"


def test_the_written_model_is_the_converted_model(tmp_path):
    """``write_model`` writes MJCF that compiles from another folder (its mesh folder made
    absolute) to the same arm, to the six digits MJCF keeps."""
    (tmp_path / "robot" / "assets").mkdir(parents=True)
    (tmp_path / "robot" / "assets" / "tet.obj").write_text(TETRAHEDRON)
    xml = seven_joint_xml().replace('autolimits="true"/>', 'autolimits="true" meshdir="assets"/>\n'
                                    '  <asset><mesh name="tet" file="tet.obj"/></asset>')  # fmt: skip
    xml = xml.replace(
        '<joint name="j1" range="-2.8 2.8"/>', '<joint name="j1" range="-2.8 2.8"/><geom type="mesh" mesh="tet"/>'
    )
    arm = torque_arm(write(tmp_path / "robot", "arm.xml", xml))
    path = write_model(arm, tmp_path / "elsewhere" / "arm_torque.xml")
    m = mujoco.MjModel.from_xml_path(str(path))
    assert (m.nq, m.nu, m.nmesh) == (7, 7, 1)
    np.testing.assert_allclose(m.actuator_ctrlrange, arm.model.actuator_ctrlrange)
    np.testing.assert_allclose(m.body_mass, arm.model.body_mass, rtol=1e-6)
    np.testing.assert_allclose(m.body_pos, arm.model.body_pos, atol=1e-6)


def test_records_are_validated(seven):
    """The arm and chain records refuse fields that disagree (wrong lengths, bad signs)."""
    with pytest.raises(ModelError, match=r"arm.torque_limit has shape \(2,\); expected \(7,\)"):
        dataclasses.replace(seven, torque_limit=np.ones(2)).validated()
    with pytest.raises(ModelError, match="arm.start = .* lies outside"):
        dataclasses.replace(seven, start=seven.start + np.r_[0, 5.0, np.zeros(5)]).validated()
    chain = chain_inertia(seven)
    with pytest.raises(ModelError, match="chain.mass and chain.armature must be >= 0"):
        dataclasses.replace(chain, mass=-chain.mass).validated()
    with pytest.raises(ModelError, match="chain.kinds"):
        dataclasses.replace(chain, kinds=("ball",) * 7).validated()


def test_a_spec_converts_and_is_left_unchanged():
    """``torque_arm`` takes an MjSpec too; the caller's spec is not edited."""
    spec = mujoco.MjSpec.from_string(seven_joint_xml())
    arm = torque_arm(spec)
    assert arm.n == 7 and arm.source == "<MjSpec>"
    assert spec.compile().nu == 9 and len(spec.joints) == 9


def test_the_irp6_model_converts_to_itself():
    """The IRp-6 (already torque motors) converts with its Table 1 limits from the motors' ctrlrange."""
    arm = torque_arm(SCENE_XML)
    assert arm.joint_names == tuple(f"j{i}" for i in range(1, 7)) and arm.held == ()
    np.testing.assert_allclose(arm.torque_limit, PAPER.torque_limit)


def test_no_torque_limit_is_an_error_naming_the_joints_then_robot_table_fixes_it(tmp_path):
    """A model without any torque limit is refused naming every joint; a ``[robot]`` table
    (a TOML file) with torque_limit, torque_rate_limit and start makes it an arm."""
    with pytest.raises(
        ModelError, match=r"no torque limit for joint\(s\) \['j1', 'j2', .*'j7'\].*\[robot\] torque_limit"
    ):
        _arm(tmp_path, forcerange=False)
    toml = tmp_path / "params.toml"
    toml.write_text('[robot]\ntorque_limit = [80, 80, 80, 80, 10, 10, 10]\ntorque_rate_limit = 500\n'
                    'start = [0, 0, 0, -1, 0, 1, 0]\n\n[mpc]\nN = 10\n')  # fmt: skip
    arm = _arm(tmp_path, load_robot_options(toml), forcerange=False)
    np.testing.assert_array_equal(arm.torque_limit, [80, 80, 80, 80, 10, 10, 10])
    assert set(arm.torque_limit_source) == {"[robot] torque_limit"}
    np.testing.assert_array_equal(arm.torque_rate_limit, 500.0)
    np.testing.assert_array_equal(arm.start, [0, 0, 0, -1, 0, 1, 0])
    np.testing.assert_array_equal(arm.model.actuator_ctrlrange[:, 1], arm.torque_limit)
    with pytest.raises(ParameterError, match=r"robot.torque_limit has 2 entries; expected 1 or 7"):
        _arm(tmp_path, RobotOptions(torque_limit=(1.0, 2.0)), forcerange=False)


@pytest.mark.parametrize(
    ("kw", "message"),
    [
        (dict(base_joint='<freejoint name="float"/>'), "free joint 'float' (body 'base') is in the chain"),
        (
            dict(chain_joint='<joint name="knuckle" type="ball"/>'),
            "ball joint 'knuckle' (body 'link3') is in the chain",
        ),
        (
            dict(chain_joint='<joint name="passive" axis="1 0 0"/>'),
            "hinge joint 'passive' (body 'link3') is in the chain but no actuator",
        ),
        (dict(branch=True), "branching chain: body 'base' carries actuated branches ['other1', 'link1']"),
        (dict(tendon=COUPLED), "actuator 'tm' drives tendon 'couple', which moves arm joint 'j2'"),
        (
            dict(tendon='<actuator><velocity name="v2" joint="j2" kv="5"/></actuator>'),
            "arm joint 'j2' is driven by two actuators, 'a2' and 'v2'",
        ),
        (
            dict(tendon='<equality><joint name="mimic" joint1="j6" joint2="j5"/></equality>'),
            "equality 'mimic' couples arm joint 'j6'",
        ),
        (
            dict(tendon='<equality><weld name="bolt" body1="link7"/></equality>'),
            "equality 'bolt' ties body 'link7' to body 'world' across arm joints",
        ),
    ],
    ids=[
        "free-joint",
        "ball-joint",
        "undriven-joint",
        "branching",
        "tendon-actuator",
        "two-actuators",
        "coupled-joints",
        "closed-loop",
    ],
)
def test_refusals_name_the_element(tmp_path, kw, message):
    """A floating base, a ball joint or an undriven joint in the chain, a branching chain and
    an actuator on a tendon of arm joints are each refused in one line naming the element."""
    with pytest.raises(ModelError) as err:
        _arm(tmp_path, **kw)
    assert message in str(err.value) and "\n" not in str(err.value)


def test_robot_joints_picks_the_arm_and_holds_the_rest(tmp_path):
    """``[robot] joints`` names the arm where the model branches, or holds an undriven joint."""
    arm = _arm(tmp_path, RobotOptions(joints=tuple(f"j{i}" for i in range(1, 8))), branch=True)
    assert arm.n == 7 and set(arm.held) == {"o1", "o2", "o3", "finger_left", "finger_right"}
    options = RobotOptions(joints=("j1", "j2", "j3", "j4"), start=(0, 0.3, 0, -1.57))  # home no longer fits
    arm = _arm(tmp_path, options, base_joint='<joint name="passive" axis="1 0 0"/>')
    assert arm.joint_names == ("j1", "j2", "j3", "j4") and "passive" in arm.held
    with pytest.raises(ModelError, match="body 'link3' holds arm joint 'j3' and a held joint"):
        _arm(tmp_path, options, chain_joint='<joint name="passive" axis="1 0 0"/>')
    with pytest.raises(ModelError, match="branching chain: joints 'o1' and 'j1' are on different branches"):
        _arm(tmp_path, RobotOptions(joints=("j1", "o1")), branch=True)
    with pytest.raises(ParameterError, match="robot.joints names 'j9', which the model lacks"):
        _arm(tmp_path, RobotOptions(joints=("j9",)))


def test_start_pose_options(tmp_path):
    """``start``: a keyframe by name, or a pose; an unknown keyframe or a pose outside a range is refused."""
    np.testing.assert_array_equal(_arm(tmp_path, RobotOptions(start="home")).start, HOME)
    with pytest.raises(ModelError, match="robot.start names the keyframe 'rest', which the model lacks"):
        _arm(tmp_path, RobotOptions(start="rest"))
    with pytest.raises(ParameterError, match="start pose of joint 'j2' is 2, outside its range"):
        _arm(tmp_path, RobotOptions(start=(0, 2, 0, -1, 0, 1, 0)))
    with pytest.raises(ParameterError, match="robot.start has 2 entries; expected 7"):
        _arm(tmp_path, RobotOptions(start=(0, 1)))


@pytest.mark.parametrize(
    ("table", "message"),
    [
        ({"torque": 3}, "robot.torque is not a robot option"),
        ({"torque_limit": -1}, "robot.torque_limit must be a number > 0"),
        ({"torque_rate_limit": [1, "x"]}, "robot.torque_rate_limit must be a number > 0"),
        ({"joints": "j1"}, "robot.joints must be a non-empty list of joint names"),
        ({"joints": ["j1", "j1"]}, "robot.joints names a joint twice"),
        ({"start": [0, float("nan")]}, "robot.start must be a keyframe name or a list of finite numbers"),
    ],
)
def test_robot_table_is_validated(table, message):
    """Every ``[robot]`` key is checked; the message names the key and what is allowed."""
    with pytest.raises(ParameterError, match=message):
        robot_options(table)


def test_check_dynamics_on_an_arm_and_write_model(tmp_path, capsys):
    """``irp6 check-dynamics --robot FILE --write-model PATH`` prints the arm, agrees, writes
    the model; misuse of the options is one line and exit 2."""
    path = write(tmp_path, "arm.xml", seven_joint_xml())
    out = tmp_path / "arm_torque.xml"
    assert main(["check-dynamics", "--robot", str(path), "--samples", "3", "--write-model", str(out)]) == 0
    text = capsys.readouterr().out
    assert "j7" in text and "joint 'j7' actuatorfrcrange" in text and "agree to 1e-09" in text
    assert mujoco.MjModel.from_xml_path(str(out)).nu == 7
    for args in (["--robot", str(path), "--write-model", str(tmp_path / "x.txt")], ["--write-model", str(out)],
                 ["--robot", str(path), "--model", str(SCENE_XML)]):  # fmt: skip
        assert main(["check-dynamics", *args]) == 2
        assert capsys.readouterr().err.count("\n") == 1
    nolimit = write(tmp_path, "nolimit.xml", seven_joint_xml(forcerange=False))
    assert main(["check-dynamics", "--robot", str(nolimit)]) == 2
    assert "no torque limit" in capsys.readouterr().err
