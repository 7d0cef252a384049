"""The MJCF model: compiles, steps cleanly, and equals the parameter table."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from irp6_mj.errors import ModelError
from irp6_mj.model.mjcf import ROBOT_XML, SCENE_XML, keyframe_qpos, load_model
from irp6_mj.model.params import KEYFRAMES, MOTOR_CURRENT_MAX, PAPER, TORQUE_CONSTANT, RobotParameters, limit_violation


def test_robot_compiles_alone_and_in_scene():
    robot = mujoco.MjModel.from_xml_path(str(ROBOT_XML))
    scene = mujoco.MjModel.from_xml_path(str(SCENE_XML))
    for m in (robot, scene):
        assert (m.nq, m.nv, m.nu) == (6, 6, 6)
        assert [m.joint(i).name for i in range(6)] == [f"j{i}" for i in range(1, 7)]
        assert [m.actuator(i).name for i in range(6)] == [f"a{i}" for i in range(1, 7)]
        assert [m.body(i).name for i in range(2, 8)] == [f"link{i}" for i in range(1, 7)]


def test_model_equals_parameter_table(model):
    bodies = [model.body(f"link{i}").id for i in range(1, 7)]
    np.testing.assert_allclose(model.body_mass[bodies], PAPER.mass, rtol=1e-12)
    np.testing.assert_allclose(model.body_inertia[bodies], PAPER.inertia, rtol=1e-12)
    np.testing.assert_allclose(model.body_ipos[bodies], PAPER.com, atol=1e-12)
    np.testing.assert_allclose(model.dof_armature, PAPER.armature, rtol=1e-12)
    np.testing.assert_allclose(model.dof_damping, PAPER.viscous, rtol=1e-12)
    np.testing.assert_allclose(model.dof_frictionloss, 0.0)
    np.testing.assert_allclose(model.jnt_range[:, 0], PAPER.q_min, rtol=1e-12)
    np.testing.assert_allclose(model.jnt_range[:, 1], PAPER.q_max, rtol=1e-12)
    assert not np.any(model.jnt_limited), "Table 1 ranges are controller constraints by default"
    np.testing.assert_allclose(model.actuator_ctrlrange[:, 0], -PAPER.torque_limit)
    np.testing.assert_allclose(model.actuator_ctrlrange[:, 1], PAPER.torque_limit)
    assert np.all(model.actuator_ctrllimited)
    np.testing.assert_allclose(model.actuator_gear[:, 0], 1.0)
    # Kinematics: body frames of Table 1 in modified DH (Reading 1).
    for i, b in enumerate(bodies):
        pos = [PAPER.a[i], -PAPER.d[i] * np.sin(PAPER.alpha[i]), PAPER.d[i] * np.cos(PAPER.alpha[i])]
        np.testing.assert_allclose(model.body_pos[b], pos, atol=1e-12)
        quat = [np.cos(PAPER.alpha[i] / 2), np.sin(PAPER.alpha[i] / 2), 0, 0]
        np.testing.assert_allclose(model.body_quat[b], quat, atol=1e-12)
        np.testing.assert_allclose(model.jnt_axis[i], [0, 0, 1])
    np.testing.assert_allclose(model.opt.gravity, [0, 0, -9.81])


def test_torque_limits_follow_eq4():
    derived = TORQUE_CONSTANT * MOTOR_CURRENT_MAX * PAPER.gear_ratio
    np.testing.assert_allclose(derived, [447.93, 248.85, 248.85, 67.2, 67.2, 67.2], rtol=1e-12)
    # The paper rounds eq. 4 to eq. 5 within 1 %.
    np.testing.assert_allclose(PAPER.torque_limit, derived, rtol=0.01)


def test_keyframes(model):
    for name, q in KEYFRAMES.items():
        np.testing.assert_allclose(keyframe_qpos(model, name), q, atol=1e-15)
    with pytest.raises(ModelError, match="unknown keyframe 'nope'; expected one of"):
        keyframe_qpos(model, "nope")


def test_hard_stops_option():
    hard = load_model(hard_stops=True)
    assert np.all(hard.jnt_limited)
    d = mujoco.MjData(hard)
    d.qpos[:] = KEYFRAMES["q_int"]  # q4 = -pi is outside [-90, 90] deg
    mujoco.mj_forward(hard, d)
    assert d.nefc > 0, "the joint limit constraint is active outside the range"


def test_scene_steps_under_random_controls_without_warnings(model):
    rng = np.random.default_rng(0)
    d = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, d, model.key("q_g").id)
    lo, hi = model.actuator_ctrlrange.T
    for _ in range(int(2.0 / model.opt.timestep)):
        d.ctrl[:] = rng.uniform(lo, hi)
        mujoco.mj_step(model, d)
    assert np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.qvel))
    assert all(w.number == 0 for w in d.warning), [(i, w.number) for i, w in enumerate(d.warning) if w.number]


def test_energy_conserved_without_torque_and_friction():
    spec_model = load_model()
    spec_model.dof_damping[:] = 0.0
    spec_model.opt.enableflags |= mujoco.mjtEnableBit.mjENBL_ENERGY
    d = mujoco.MjData(spec_model)
    rng = np.random.default_rng(1)
    d.qpos[:] = rng.uniform(-np.pi, np.pi, 6)
    d.qvel[:] = rng.uniform(-1, 1, 6)
    mujoco.mj_forward(spec_model, d)
    e0 = d.energy.sum()
    drift = 0.0
    for _ in range(int(2.0 / spec_model.opt.timestep)):
        mujoco.mj_step(spec_model, d)
        drift = max(drift, abs(d.energy.sum() - e0))
    # RK4 at 1 ms: relative drift below 1e-6 of the total energy scale over 2 s.
    scale = abs(d.energy[0]) + abs(d.energy[1]) + 1.0
    assert drift / scale < 1e-6, (drift, scale)


def test_missing_and_malformed_model_files(tmp_path):
    with pytest.raises(ModelError, match="not found; expected an MJCF file"):
        load_model(tmp_path / "absent.xml")
    bad = tmp_path / "bad.xml"
    bad.write_text("<mujoco><worldbody><body>")
    with pytest.raises(ModelError, match="is not valid MJCF"):
        load_model(bad)
    other = tmp_path / "other.xml"
    other.write_text('<mujoco><worldbody><body><joint/><geom size="1"/></body></worldbody></mujoco>')
    with pytest.raises(ModelError, match="expected the IRp-6 with 6 hinge joints"):
        load_model(other)


def test_zero_torque_equilibria():
    from irp6_mj.model.equilibria import zero_torque_equilibria
    from irp6_mj.model.rne import AnalyticDynamics

    eqs = zero_torque_equilibria(grid=2)  # 8 starts already reach all 8 (the README's table: the default grid)
    an = AnalyticDynamics()
    assert len(eqs) == 8
    for e in eqs:
        np.testing.assert_allclose(an.rne(e.q, np.zeros(6), np.zeros(6)), 0.0, atol=1e-8)
        assert e.free == (0, 4, 5)  # gravity never loads joints 1, 5, 6 with r = 0
    stable = [e for e in eqs if e.stable]
    assert len(stable) == 1  # arm hanging down, wrist mass below joint 4
    np.testing.assert_allclose(stable[0].q[[1, 2, 3]], [np.pi / 2, 0.0, -np.pi / 2], atol=1e-8)
    # The hanging pose is a potential minimum: small displacements raise the potential.
    d = mujoco.MjData(m := load_model())
    m.opt.enableflags |= mujoco.mjtEnableBit.mjENBL_ENERGY
    d.qpos[:] = stable[0].q
    mujoco.mj_forward(m, d)
    e0 = d.energy[0]
    rng = np.random.default_rng(2)
    for _ in range(5):
        d.qpos[:] = stable[0].q + rng.normal(0, 0.05, 6)
        mujoco.mj_forward(m, d)
        assert d.energy[0] > e0


def test_a_fresh_parameter_table_is_read_only_float() -> None:
    """Every vector of a new RobotParameters is a read-only float64 copy of its table values."""
    p = RobotParameters()
    np.testing.assert_array_equal(p.torque_limit, [450.0, 250.0, 250.0, 67.0, 67.0, 67.0])
    np.testing.assert_array_equal(p.gear_ratio, [158.0, 158.0, 158.0, 128.0, 128.0, 128.0])
    for name in ("a", "alpha", "d", "mass", "motor_inertia", "gear_ratio", "viscous_motor", "torque_limit"):
        v = getattr(p, name)
        assert v.shape == (6,) and v.dtype == np.float64 and not v.flags.writeable, name
    assert p.gear_ratio is not PAPER.gear_ratio
    with pytest.raises(ValueError, match="read-only"):
        p.torque_limit[0] = 1.0


def test_limit_violation_against_table_1_and_given_limits() -> None:
    """v = max(q_min - q, 0) + max(q - q_max, 0): Table 1 by default, else the given range."""
    q = np.array([[0.0, 0.0, 0.0, 0.0, 0.0, 0.0], [3.0, -2.7, 0.8, 1.5, -3.2, 3.0]])
    expected = np.array([[0.0] * 6, [3.0 - np.deg2rad(170), np.deg2rad(-150) + 2.7, 0.8 - np.deg2rad(40), 0.0,
                                     np.deg2rad(-180) + 3.2, 0.0]])  # fmt: skip
    np.testing.assert_allclose(limit_violation(q), expected, rtol=0, atol=1e-12)
    lo, hi = np.full(6, -0.5), np.full(6, 1.0)
    np.testing.assert_allclose(limit_violation(q, lo, hi), [[0.0] * 6, [2.0, 2.2, 0.0, 0.5, 2.7, 2.0]], atol=1e-12)
    # Each side may be given alone; the other stays Table 1's.
    np.testing.assert_allclose(limit_violation(q, q_min=lo)[1], [expected[1, 0], 2.2, expected[1, 2], 0.0, 2.7, 0.0],
                               atol=1e-12)  # fmt: skip
    np.testing.assert_allclose(limit_violation(q, q_max=hi)[1], [2.0, expected[1, 1], 0.0, 0.5, expected[1, 4], 2.0],
                               atol=1e-12)  # fmt: skip
