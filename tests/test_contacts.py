"""Contacts along a run (irp6_mj.simulation.contacts): the first pose in which two geoms
touch, as MuJoCo's collision detection finds it, and the commands' warning."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from irp6_mj import cli
from irp6_mj.simulation.contacts import Contact, first_contact

ARM = """<mujoco model="three">
  <compiler angle="radian"/>
  <option>{flag}</option>
  <worldbody>
    <geom name="floor" type="plane" size="2 2 0.1"/>
    <body name="base" pos="0 0 0.1">
      <joint name="j1" type="hinge" axis="0 0 1" range="-3 3" damping="0.5"/>
      <geom type="cylinder" size="0.05 0.05" mass="2"/>
      <body name="l1" pos="0 0 0.1">
        <joint name="j2" type="hinge" axis="0 1 0" range="-2 2" damping="0.5"/>
        <geom type="capsule" fromto="0 0 0 0.4 0 0" size="0.03" mass="1.5"/>
        <body name="l2" pos="0.4 0 0">
          <joint name="j3" type="hinge" axis="0 1 0" range="-2.5 2.5" damping="0.3"/>
          <geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.025" mass="0.8"/>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="m1" joint="j1" ctrlrange="-40 40"/>
    <motor name="m2" joint="j2" ctrlrange="-60 60"/>
    <motor name="m3" joint="j3" ctrlrange="-20 20"/>
  </actuator>
</mujoco>
"""


def _model(contact: bool = True) -> mujoco.MjModel:
    """The arm 0.2 m above a floor, its joints j1 (about z), j2 and j3 (about y)."""
    return mujoco.MjModel.from_xml_string(ARM.format(flag="" if contact else '<flag contact="disable"/>'))


def test_the_first_pose_whose_links_touch_is_found_with_its_geoms_and_the_count():
    """Poses held level (0.2 m up), then pointing down (the links reach 0.7 m: through the
    floor), then level again: the first contact is the first pointing-down pose's, between
    the floor and a link that reaches it (an unnamed geom named by its body), and the
    count is the pointing-down poses'."""
    model = _model()
    t = 0.01 * np.arange(6)
    q = np.zeros((6, 3))
    q[2:4, 1] = np.pi / 2  # j2 about y: +90 deg points the arm down
    hit = first_contact(model, t, q)
    assert isinstance(hit, Contact)
    assert hit.t == pytest.approx(0.02) and hit.steps == 2
    assert "floor" in hit.geoms and ({"a geom of l1", "a geom of l2"} & set(hit.geoms))


def test_no_contact_where_the_links_stay_clear_or_the_model_switches_contacts_off():
    """Level poses touch nothing; with contacts disabled in the model no pose does."""
    t = 0.01 * np.arange(3)
    assert first_contact(_model(), t, np.zeros((3, 3))) is None
    assert first_contact(_model(contact=False), t, np.tile([0.0, np.pi / 2, 0.0], (3, 1))) is None


def test_poses_of_another_shape_are_refused():
    """q must be one pose of every model joint per time."""
    with pytest.raises(ValueError, match=r"q must be \(len\(t\), nq\) = \(3, 3\)"):
        first_contact(_model(), np.zeros(3), np.zeros((3, 2)))


def test_a_run_whose_links_touch_is_reported_and_the_irp6s_runs_are_not(tmp_path, capsys):
    """``irp6 run`` on an arm 0.2 m above a floor whose derived ``reach`` move (every joint
    +0.5 rad) drives its links into the floor says so on stderr in one warning line (the
    run itself is written as usual); the IRp-6's scene has no contact, and its run prints
    no such line."""
    arm = tmp_path / "three.xml"
    arm.write_text(ARM.format(flag=""))
    code = cli.main(["run", "--robot", str(arm), "--controller", "computed-torque", "--out", str(tmp_path / "down")])
    err = capsys.readouterr().err
    assert code == 0 and (tmp_path / "down" / "metrics.json").is_file()
    warnings = [line for line in err.splitlines() if "links touch" in line]
    assert len(warnings) == 1 and "floor" in warnings[0], err
    code = cli.main(["run", "--controller", "ctc-pd", "--duration", "0.5", "--out", str(tmp_path / "irp6")])
    assert code == 0 and "links touch" not in capsys.readouterr().err
