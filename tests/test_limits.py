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


def _base(**change):
    base = {"names": ("a",), "torque_limit": [1.0], "q_min": [-1.0], "q_max": [1.0], "torque_rate_limit": [np.inf]}
    return ArmLimits(**{**base, **change})


def test_validated_refuses_each_bad_value_in_one_line_and_keeps_good_ones_as_read_only_floats():
    """validated(): a name twice, a rate limit 0 or NaN, a NaN bound or q_min = q_max are
    refused with the field, its value and what is expected; a rate limit below 1 and integer
    values are accepted, every vector coming back as a read-only float array."""
    from irp6_mj.model.limits import frozen_array

    with pytest.raises(ModelError) as err:
        _base(names=("a", "a"), torque_limit=[1.0, 1.0], q_min=[-1.0, -1.0], q_max=[1.0, 1.0],
              torque_rate_limit=[1.0, 1.0]).validated()  # fmt: skip
    assert str(err.value) == "limits.names = ('a', 'a') names a joint twice; expected distinct names"
    for rate in (0.0, np.nan):
        with pytest.raises(ModelError, match=r"torque_rate_limit = .*expected values > 0"):
            _base(torque_rate_limit=[rate]).validated()
    for lo, hi in ((np.nan, 1.0), (-1.0, np.nan), (1.0, 1.0)):
        with pytest.raises(ModelError, match="expected q_min < q_max per joint"):
            _base(q_min=[lo], q_max=[hi]).validated()
    ok = _base(torque_limit=[2], q_min=[-1], q_max=[1], torque_rate_limit=[0.5]).validated()
    for v in (ok.torque_limit, ok.q_min, ok.q_max, ok.torque_rate_limit):
        assert v.dtype == np.float64 and not v.flags.writeable
    assert ok.torque_rate_limit[0] == 0.5
    a = frozen_array([1, 2])
    assert a.dtype == np.float64 and not a.flags.writeable and a.tolist() == [1.0, 2.0]


def test_from_model_reads_each_motor_and_range_and_refuses_what_is_not_one_torque_motor_per_joint():
    """from_model on edits of the IRp-6's spec: a joint without a range has none (+-inf); a
    motor of ctrlrange +-0.5 has the limit 0.5; a missing actuator, a joint with two, a
    motor without ctrlrange and an asymmetric one are each refused in one line saying
    what is expected."""
    import mujoco

    from irp6_mj import load_spec

    spec = load_spec()
    spec.joints[5].range = [0.0, 0.0]  # limited="false" and no range: no position limit
    spec.actuators[0].ctrlrange = [-0.5, 0.5]
    lim = ArmLimits.from_model(spec.compile())
    assert lim.q_min[5] == -np.inf and lim.q_max[5] == np.inf and lim.torque_limit[0] == 0.5
    assert np.array_equal(lim.q_min[:5], IRP6_LIMITS.q_min[:5]) and lim.limited.tolist() == [True] * 5 + [False]

    def refused(edit) -> str:
        spec = load_spec()
        edit(spec)
        with pytest.raises(ModelError) as err:
            ArmLimits.from_model(spec.compile())
        return str(err.value)

    assert refused(lambda s: s.delete(s.actuators[5])) == (
        "the model has nq=6, nv=6, nu=5; expected a torque-driven arm with one motor per hinge or slide joint "
        "(irp6_mj.torque_arm converts one)")  # fmt: skip

    def two_on_j1(s):
        s.actuators[1].target = "j1"

    assert refused(two_on_j1) == ("joint 'j1' has 2 actuators; expected one torque motor; convert the model with "
                                  "irp6_mj.torque_arm (irp6 ... --robot FILE)")  # fmt: skip

    def no_ctrlrange(s):
        s.actuators[0].ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE

    assert refused(no_ctrlrange) == "actuator 'a1' has no ctrlrange; expected its torque limit -limit..limit [N m]"

    def asymmetric(s):
        s.actuators[0].ctrlrange = [-5.0, 4.0]

    assert refused(asymmetric) == "actuator 'a1' ctrlrange [-5, 4]; expected a symmetric range -limit..limit [N m]"
