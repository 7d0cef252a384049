"""The arm-limits record the controllers read (irp6_mj.model.limits)."""

from __future__ import annotations

import numpy as np
import pytest

from irp6_mj import IRP6_LIMITS, PAPER, ArmLimits, ModelError, MujocoDynamics, load_model


def test_the_irp6_model_carries_eq5_and_table1_exactly():
    """Read from models/irp6.xml, the limits are eq. 5's and Table 1's to the last bit (the
    joints are limited="false": Table 1 is the controllers' constraint, not a stop)."""
    got = ArmLimits.from_model(load_model())
    assert got.names == ("j1", "j2", "j3", "j4", "j5", "j6")
    for key in ("torque_limit", "q_min", "q_max"):
        assert np.array_equal(getattr(got, key), getattr(IRP6_LIMITS, key))
    assert np.array_equal(IRP6_LIMITS.q_max, PAPER.q_max)
    assert np.all(np.isinf(got.torque_rate_limit))


def test_dynamics_hands_the_controllers_its_models_limits():
    """MujocoDynamics reads the limits from its model unless given, and refuses a record whose
    length is not the model's."""
    dyn = MujocoDynamics(load_model())
    assert np.array_equal(dyn.limits.torque_limit, PAPER.torque_limit)
    short = ArmLimits(names=("a",), torque_limit=[1.0], q_min=[-1.0], q_max=[1.0], torque_rate_limit=[np.inf])
    with pytest.raises(ModelError, match="nv = 6"):
        MujocoDynamics(load_model(), limits=short)


@pytest.mark.parametrize(
    ("change", "match"),
    [
        ({"torque_limit": [0.0]}, "torque_limit"),
        ({"q_min": [2.0]}, "q_min < q_max"),
        ({"torque_rate_limit": [-1.0]}, "torque_rate_limit"),
        ({"names": ("",)}, "names"),
        ({"q_max": [1.0, 2.0]}, "shape"),
    ],
)
def test_a_bad_record_is_refused_naming_the_field(change, match):
    """Each field is checked by validated(), with the field's name in the message."""
    base = {"names": ("a",), "torque_limit": [1.0], "q_min": [-1.0], "q_max": [1.0], "torque_rate_limit": [np.inf]}
    with pytest.raises(ModelError, match=match):
        ArmLimits(**{**base, **change}).validated()


def test_load_robot_gives_the_irp6_by_default_and_any_arm_by_file(tmp_path):
    """No --robot (or "irp6") is the project's model with Table 1 and q_int; an MJCF file is
    converted, its limits the converted arm's; a [robot] table for the IRp-6 is refused."""
    from arms import seven_joint_xml, write  # the test arms the project writes itself

    from irp6_mj import KEYFRAMES, RobotOptions, load_robot

    irp6 = load_robot()
    assert irp6.is_irp6 and irp6.n == 6 and np.array_equal(irp6.start, KEYFRAMES["q_int"])
    assert load_robot("irp6").limits is irp6.limits
    with pytest.raises(Exception, match=r"\[robot\] table"):
        load_robot(None, RobotOptions(torque_limit=10.0))
    path = write(tmp_path, "seven.xml", seven_joint_xml())
    arm = load_robot(str(path))
    assert (arm.name, arm.n, arm.is_irp6) == ("seven", 7, False)
    assert arm.plant.nu == 7 and arm.limits.names == arm.arm.joint_names


def test_from_model_refuses_motors_whose_ctrl_is_not_the_joint_torque():
    """The closed loop writes dof d's torque into ctrl[d]: a motor with gear 2 (ctrl would be
    half the torque) or actuators out of joint order are refused in one line naming the
    actuator, pointing to torque_arm."""
    from irp6_mj import load_spec

    spec = load_spec()
    spec.actuators[2].gear[0] = 2.0
    with pytest.raises(ModelError, match=r"actuator 'a3' .* not a torque motor in joint order .*torque_arm"):
        ArmLimits.from_model(spec.compile())
    spec = load_spec()
    spec.actuators[0].target, spec.actuators[1].target = "j2", "j1"
    with pytest.raises(ModelError, match=r"index 1\) on joint 'j1' \(dof 0\)"):
        ArmLimits.from_model(spec.compile())


def test_of_parameters_reads_eq5_and_table1_from_the_record_it_is_given():
    """ArmLimits.of_parameters takes the torque limits and ranges of the record it is handed
    (not the paper's), names the joints j1..jn unless given names, sets no rate limit and
    returns a validated (read-only) record."""
    import dataclasses

    params = dataclasses.replace(
        PAPER, torque_limit=PAPER.torque_limit * 2.0, q_min=PAPER.q_min - 0.1, q_max=PAPER.q_max + 0.2
    )
    got = ArmLimits.of_parameters(params)
    assert got.names == ("j1", "j2", "j3", "j4", "j5", "j6")
    np.testing.assert_array_equal(got.torque_limit, PAPER.torque_limit * 2.0)
    np.testing.assert_array_equal(got.q_min, PAPER.q_min - 0.1)
    np.testing.assert_array_equal(got.q_max, PAPER.q_max + 0.2)
    assert got.torque_rate_limit.shape == (6,) and np.all(got.torque_rate_limit == np.inf)
    assert not got.torque_limit.flags.writeable
    names = ("a", "b", "c", "d", "e", "f")
    assert ArmLimits.of_parameters(params, names).names == names
