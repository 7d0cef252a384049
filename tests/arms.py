"""Arms the tests write themselves (no download): MJCF text for a planar two-link arm, a
seven-joint arm with position servos and a two-finger gripper, and variants of it that the
converter must refuse."""

from __future__ import annotations

from pathlib import Path

TWO_LINK = dict(m1=1.3, m2=0.7, l1=0.6, lc1=0.27, lc2=0.21, i1=0.05, i2=0.02, g=9.81)
"""Parameters of :func:`two_link_xml` [kg, m, kg m^2, m/s^2]."""


def two_link_xml(p: dict[str, float] = TWO_LINK) -> str:
    """A planar arm in the x-z plane: two hinges about -y (so +q lifts the link from +x
    toward +z), link i's mass centre at lc_i along it, inertia I_i about the mass centre
    for the rotation axis; torque motors with a ctrlrange."""
    return f"""<mujoco model="two_link">
  <option gravity="0 0 -{p["g"]}"/>
  <worldbody>
    <body name="link1">
      <joint name="shoulder" axis="0 -1 0"/>
      <inertial pos="{p["lc1"]} 0 0" mass="{p["m1"]}" diaginertia="0.03 {p["i1"]} 0.03"/>
      <body name="link2" pos="{p["l1"]} 0 0">
        <joint name="elbow" axis="0 -1 0"/>
        <inertial pos="{p["lc2"]} 0 0" mass="{p["m2"]}" diaginertia="0.03 {p["i2"]} 0.03"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="shoulder_motor" joint="shoulder" ctrlrange="-40 40"/>
    <motor name="elbow_motor" joint="elbow" ctrlrange="-20 20"/>
  </actuator>
</mujoco>
"""


def seven_joint_xml(
    *, forcerange: bool = True, chain_joint: str = "", base_joint: str = "", tendon: str = "", branch: bool = False
) -> str:
    """A seven-joint arm on a fixed base with a two-finger gripper.

    Joints 1-4 are ``general`` servos with affine bias (Panda style) and a forcerange;
    joints 5-7 ``position`` servos with kp/kv (UR style), joint 7's limit on the joint
    (actuatorfrcrange) instead, joint 6 limited by both (the joint's the tighter); the fingers are slide joints with position servos; a
    ``home`` keyframe. Full inertias, a rotated jointless body mid-chain, an euler-rotated
    body, joint armature and damping, and an actuator armature make the dynamics general;
    link 5 has gravity compensation (gravcomp), which the torque-driven arm must not keep.

    Args:
        forcerange: give the servos their torque limits (False: none anywhere).
        chain_joint: extra joint XML placed in link 3 (e.g. a ball joint, to be refused).
        base_joint: joint XML placed in the base body (e.g. a free joint: a floating base).
        tendon: extra tendon and actuator XML (e.g. one on arm joints, to be refused).
        branch: add a second three-joint arm on the base (a branching chain).
    """
    fr = (lambda lim: f' forcerange="-{lim} {lim}"') if forcerange else (lambda lim: "")
    afr = (lambda lim: f' actuatorfrcrange="-{lim} {lim}"') if forcerange else (lambda lim: "")
    second = (
        """
      <body name="other1" pos="0 0.5 0.1"><joint name="o1" axis="0 0 1"/><inertial pos="0 0 0.1" mass="1" diaginertia="0.01 0.01 0.01"/>
        <body name="other2" pos="0 0 0.2"><joint name="o2" axis="0 1 0"/><inertial pos="0 0 0.1" mass="1" diaginertia="0.01 0.01 0.01"/>
          <body name="other3" pos="0 0 0.2"><joint name="o3" axis="0 1 0"/><inertial pos="0 0 0.1" mass="1" diaginertia="0.01 0.01 0.01"/></body>
        </body>
      </body>"""
        if branch
        else ""
    )
    other_act = (
        """
    <motor name="ao1" joint="o1" ctrlrange="-5 5"/><motor name="ao2" joint="o2" ctrlrange="-5 5"/>
    <motor name="ao3" joint="o3" ctrlrange="-5 5"/>"""
        if branch
        else ""
    )
    return f"""<mujoco model="seven">
  <compiler angle="radian" autolimits="true"/>
  <default>
    <joint armature="0.05" damping="0.5" axis="0 0 1"/>
    <general dyntype="none" biastype="affine" ctrlrange="-2.8 2.8"/>
  </default>
  <worldbody>
    <geom name="floor" type="plane" size="2 2 0.1"/>
    <body name="base" pos="0.1 -0.2 0.05" quat="0.9659258 0 0 0.2588190">
      <inertial pos="0 0 0.05" mass="3" diaginertia="0.02 0.02 0.02"/>{base_joint}{second}
      <body name="link1" pos="0 0 0.33">
        <joint name="j1" range="-2.8 2.8"/>
        <inertial pos="0.003 0.002 -0.05" mass="4.9" fullinertia="0.70 0.70 0.009 -0.0001 0.0067 0.019"/>
        <body name="link2" quat="1 -1 0 0">
          <joint name="j2" range="-1.7 1.7"/>
          <inertial pos="-0.003 -0.028 0.003" mass="0.65" fullinertia="0.008 0.028 0.026 -0.0039 0.0102 0.0007"/>
          <body name="link3" pos="0 -0.316 0" quat="1 1 0 0">
            <joint name="j3"/>{chain_joint}
            <inertial pos="0.027 0.039 -0.066" mass="3.2" fullinertia="0.037 0.036 0.011 -0.0048 -0.0114 -0.0128"/>
            <body name="spacer" pos="0.04 0 0" euler="0 0 0.3">
              <inertial pos="0.01 0 0" mass="0.4" diaginertia="0.001 0.002 0.003"/>
              <body name="link4" pos="0.0425 0 0" quat="1 1 0 0">
                <joint name="j4" range="-3.0 -0.07"/>
                <inertial pos="-0.053 0.104 0.027" mass="3.6" fullinertia="0.026 0.0196 0.0283 0.0078 -0.0013 0.0086"/>
                <body name="link5" pos="-0.0825 0.384 0" euler="-1.5707963 0 0" gravcomp="1">
                  <joint name="j5" range="-2.8 2.8"/>
                  <inertial pos="-0.012 0.041 -0.038" mass="1.2" fullinertia="0.0355 0.0295 0.0086 -0.0021 -0.004 0.0002"/>
                  <body name="link6" quat="1 1 0 0">
                    <joint name="j6" range="-0.0175 3.75"{afr(10)}/>
                    <inertial pos="0.06 -0.014 -0.0105" mass="1.67" fullinertia="0.002 0.0044 0.0054 0.0001 -0.0012 0.0003"/>
                    <body name="link7" pos="0.088 0 0" quat="1 1 0 0">
                      <joint name="j7" range="-2.8 2.8"{afr(9)}/>
                      <inertial pos="0.0105 -0.004 0.062" mass="0.74" fullinertia="0.0125 0.01 0.0048 -0.0004 -0.0012 -0.0007"/>
                      <body name="hand" pos="0 0 0.107" quat="0.9238795 0 0 -0.3826834">
                        <inertial pos="-0.01 0 0.03" mass="0.73" diaginertia="0.001 0.0025 0.0017"/>
                        <body name="left_finger" pos="0 0 0.0584">
                          <joint name="finger_left" type="slide" axis="0 1 0" range="0 0.04"/>
                          <inertial pos="0 0.01 0.02" mass="0.05" diaginertia="2e-5 2e-5 1e-5"/>
                        </body>
                        <body name="right_finger" pos="0 0 0.0584" quat="0 0 0 1">
                          <joint name="finger_right" type="slide" axis="0 1 0" range="0 0.04"/>
                          <inertial pos="0 0.01 0.02" mass="0.05" diaginertia="2e-5 2e-5 1e-5"/>
                        </body>
                      </body>
                    </body>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <general name="a1" joint="j1" gainprm="4500" biasprm="0 -4500 -450"{fr(87)}/>
    <general name="a2" joint="j2" gainprm="4500" biasprm="0 -4500 -450" ctrlrange="-1.7 1.7"{fr(87)}/>
    <general name="a3" joint="j3" gainprm="3500" biasprm="0 -3500 -350"{fr(87)} armature="0.2"/>
    <general name="a4" joint="j4" gainprm="3500" biasprm="0 -3500 -350" ctrlrange="-3.0 -0.07"{fr(87)}/>
    <position name="a5" joint="j5" kp="2000" kv="200" ctrlrange="-2.8 2.8"{fr(12)}/>
    <position name="a6" joint="j6" kp="2000" kv="200" ctrlrange="-0.0175 3.75"{fr(12)}/>
    <position name="a7" joint="j7" kp="2000" kv="200" ctrlrange="-2.8 2.8"/>
    <position name="grip_left" joint="finger_left" kp="100" ctrlrange="0 0.04" forcerange="-20 20"/>
    <position name="grip_right" joint="finger_right" kp="100" ctrlrange="0 0.04" forcerange="-20 20"/>{other_act}
  </actuator>
  {tendon}
  <sensor>
    <jointpos name="q1" joint="j1"/>
    <jointpos name="qf" joint="finger_left"/>
    <actuatorfrc name="f1" actuator="a1"/>
    <actuatorfrc name="fg" actuator="grip_left"/>
  </sensor>
  <keyframe>
    <key name="home" qpos="0 0.3 0 -1.57 0 1.57 -0.78 0.03 0.01" ctrl="0 0.3 0 -1.57 0 1.57 -0.78 0.03 0.01"/>
  </keyframe>
</mujoco>
"""


MIXED_XML = """<mujoco model="mixed">
  <option gravity="0.5 -1 -9.7"/>
  <worldbody>
    <body name="carriage" pos="0.2 0 0.3" euler="0.1 0.2 0.3">
      <joint name="rail" type="slide" axis="1 0.2 0" range="-0.5 0.5"/>
      <inertial pos="0.05 0.01 0" mass="2" fullinertia="0.02 0.03 0.04 0.001 0.002 0.003"/>
      <body name="wrist" pos="0 0 0.2">
        <joint name="tilt" axis="0 1 0" pos="0.01 0 -0.02" ref="0.2"/>
        <joint name="roll" axis="1 0 0.3" pos="0 0.02 0"/>
        <inertial pos="0.1 0 0.02" mass="1.1" fullinertia="0.01 0.02 0.015 0.001 -0.002 0.0005"/>
        <body name="tip" pos="0.3 0 0" quat="0.9 0.1 0.3 0.2">
          <joint name="extend" type="slide" axis="0 0 1" ref="0.05"/>
          <inertial pos="0 0.03 0.1" mass="0.6" diaginertia="0.004 0.005 0.006"/>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor joint="rail" ctrlrange="-200 200"/>
    <motor joint="tilt" ctrlrange="-50 50" gear="2"/>
    <motor joint="roll" ctrlrange="-30 30"/>
    <motor joint="extend" ctrlrange="-80 80"/>
  </actuator>
</mujoco>
"""
"""A four-joint arm of slide and hinge joints: a slide at the root, two hinges in one body
(with anchors off the origin and a ref), a slide at the tip, gravity off the vertical,
unnamed motors (one geared)."""


def write(tmp_path: Path, name: str, xml: str) -> Path:
    """``xml`` written to ``tmp_path / name``; the path."""
    path = tmp_path / name
    path.write_text(xml)
    return path
