<!--
  IRp-6 six-joint industrial arm, built from the tables of "Application of Linear
  MPC-CTC Hybrid Controller to IRp_6 Robot", read as the README's "Reading the paper" tables say.

  Kinematics: Table 1, modified (Craig) DH. Frame i = Rx(alpha_{i-1}) Tx(a_{i-1})
  Rz(theta_i) Tz(d_i), so body i sits at pos (a_{i-1}, -d_i sin(alpha_{i-1}),
  d_i cos(alpha_{i-1})) with rotation Rx(alpha_{i-1}) and a hinge about its local z.
  Inertia: Table 2, principal moments in the link frame, mass centre at the link frame
  origin (the paper gives none: Reading 2). Link 1 mass 0 -> 1e-3 kg (Reading 3); zero
  moments -> 1e-6 kg m^2; link 6 (4.096, 0, 0) -> (2.048, 2.048, 1e-6) (Reading 4).
  armature = Jm * eta^2 (Reading 5); damping = B * eta^2 with B the motor-side viscous
  friction of the Corke toolbox's PUMA 560 template (Reading 6); no Coulomb friction.
  Ranges: Table 1, kept as controller constraints; limited="false" so the paper's
  start q_int(4) = -pi, outside [-90, 90] deg, can run (Reading 8). Load with
  irp6_mj.load_model(hard_stops=True) to make them hard stops.
  The numbers here are restated in irp6_mj/model/params.py; tests/test_model.py checks both.
-->
<mujoco model="irp6">
  <compiler angle="radian" inertiafromgeom="false" autolimits="true"/>
  <!-- Largest physics step; the closed loop splits each control period Ts into
       ceil(Ts / timestep) equal RK4 sub-steps. Chosen by the convergence test in
       tests/test_closed_loop.py (halving it changes no RMS error by 1 %). -->
  <option timestep="0.005" integrator="RK4" gravity="0 0 -9.81"/>

  <default>
    <default class="irp6">
      <joint type="hinge" axis="0 0 1" limited="false"/>
      <default class="visual">
        <geom contype="0" conaffinity="0" group="2" density="0" material="link"/>
        <default class="housing">
          <geom type="cylinder" material="housing"/>
        </default>
      </default>
      <!-- Drives shared by several joints: the reflected rotor inertia Jm eta^2 (Reading 5)
           and the torque limit of eq. 5 (derived above the actuators below); joint 1's
           drive is its own, and damping differs per joint. -->
      <default class="arm_drive">
        <joint armature="3.99424"/>
        <motor ctrlrange="-250 250"/>
      </default>
      <default class="wrist_drive">
        <joint armature="2.62144"/>
        <motor ctrlrange="-67 67"/>
      </default>
    </default>
  </default>

  <asset>
    <material name="link" rgba="0.93 0.55 0.12 1"/>
    <material name="housing" rgba="0.25 0.25 0.28 1"/>
    <material name="base" rgba="0.35 0.37 0.40 1"/>
    <material name="flange" rgba="0.75 0.75 0.78 1"/>
    <material name="marker_x" rgba="0.85 0.1 0.1 1"/>
    <material name="marker_y" rgba="0.1 0.7 0.1 1"/>
  </asset>

  <worldbody>
    <body name="base" pos="0 0 0.8" childclass="irp6">
      <!-- Fixed pedestal; its top is the joint-2 height. Visual only. -->
      <geom class="visual" type="cylinder" size="0.2 0.4" pos="0 0 -0.4" material="base"/>
      <geom class="visual" type="cylinder" size="0.28 0.03" pos="0 0 -0.77" material="base"/>

      <!-- Joint 1: a_0 = 0, alpha_0 = 0, d_1 = 0. Range Table 1: [-170, 170] deg. -->
      <body name="link1">
        <inertial pos="0 0 0" mass="0.001" diaginertia="1.57 1.57 1.57"/>
        <joint name="j1" range="-2.9670597283903604 2.9670597283903604"
               armature="4.094096" damping="36.94672"/>
        <geom class="visual" type="cylinder" size="0.16 0.08" pos="0 0 -0.1"/>
        <geom class="housing" size="0.12 0.16" quat="0.7071067811865476 0.7071067811865476 0 0"/>

        <!-- Joint 2: a_1 = 0, alpha_1 = -pi/2, d_2 = 0. Range Table 1: [-150, 50] deg. -->
        <body name="link2" axisangle="1 0 0 -1.5707963267948966">
          <inertial pos="0 0 0" mass="8" diaginertia="0.79 0.79 1e-6"/>
          <joint name="j2" class="arm_drive" range="-2.6179938779914944 0.8726646259971648"
                 damping="20.395588"/>
          <geom class="visual" type="capsule" size="0.07" fromto="0 0 0.12 0.45 0 0.12"/>
          <geom class="housing" size="0.1 0.06" pos="0 0 0.12"/>

          <!-- Joint 3: a_2 = 0.45, alpha_2 = 0, d_3 = 0. Range Table 1: [-25, 40] deg. -->
          <body name="link3" pos="0.45 0 0">
            <inertial pos="0 0 0" mass="29.78" diaginertia="1.86 7.43 7.43"/>
            <joint name="j3" class="arm_drive" range="-0.4363323129985824 0.6981317007977318"
                 damping="34.45032"/>
            <geom class="housing" size="0.09 0.07" pos="0 0 0.12"/>
            <geom class="visual" type="capsule" size="0.06" fromto="0 0 0.12 0.67 0 0.12"/>
            <geom class="visual" type="box" size="0.08 0.05 0.05" pos="-0.08 0 0.12"/>

            <!-- Joint 4: a_3 = 0.67, alpha_3 = 0, d_4 = 0. Range Table 1: [-90, 90] deg. -->
            <body name="link4" pos="0.67 0 0">
              <inertial pos="0 0 0" mass="1" diaginertia="160e-6 160e-6 160e-6"/>
              <joint name="j4" class="wrist_drive" range="-1.5707963267948966 1.5707963267948966"
                 damping="1.1665408"/>
              <geom class="housing" size="0.065 0.06" pos="0 0 0.12"/>
              <geom class="visual" type="capsule" size="0.045" fromto="0 0 0.12 0 0.15 0.12"/>
              <geom class="visual" type="capsule" size="0.045" fromto="0 0.15 0.12 0 0.15 0"/>

              <!-- Joint 5: a_4 = 0, alpha_4 = -pi/2, d_5 = 0.15. Range Table 1: [-180, 180] deg. -->
              <body name="link5" pos="0 0.15 0" axisangle="1 0 0 -1.5707963267948966">
                <inertial pos="0 0 0" mass="3" diaginertia="160e-6 160e-6 160e-6"/>
                <joint name="j5" class="wrist_drive" range="-3.141592653589793 3.141592653589793"
                 damping="1.3533184"/>
                <geom class="housing" size="0.055 0.05"/>

                <!-- Joint 6: a_5 = 0, alpha_5 = pi/2, d_6 = 0. Range Table 1: [-180, 180] deg. -->
                <body name="link6" axisangle="1 0 0 1.5707963267948966">
                  <inertial pos="0 0 0" mass="1" diaginertia="2.048 2.048 1e-6"/>
                  <joint name="j6" class="wrist_drive" range="-3.141592653589793 3.141592653589793"
                 damping="0.6012928"/>
                  <!-- Gripper flange along z6; red finger marks +x6, green tab marks +y6. -->
                  <geom class="visual" type="cylinder" size="0.03 0.05" pos="0 0 0.06" material="flange"/>
                  <geom class="visual" type="cylinder" size="0.07 0.012" pos="0 0 0.12" material="flange"/>
                  <geom class="visual" type="box" size="0.012 0.02 0.05" pos="0.045 0 0.18" material="marker_x"/>
                  <geom class="visual" type="box" size="0.012 0.02 0.05" pos="-0.045 0 0.18" material="flange"/>
                  <geom class="visual" type="box" size="0.015 0.03 0.008" pos="0 0.07 0.12" material="marker_y"/>
                  <site name="flange" pos="0 0 0.13" size="0.01"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <!--
    Torque actuators, eq. 4-5: tau_joint = k_a * I_max * eta, k_a = 0.105 N m/A.
    Joint 1: 0.105 * 27 * 158 = 447.9 -> 450 N m; joints 2-3: 0.105 * 15 * 158 = 248.9
    -> 250 N m; joints 4-6: 0.105 * 5 * 128 = 67.2 -> 67 N m (the paper's rounding, eq. 5).
  -->
  <actuator>
    <motor name="a1" joint="j1" ctrlrange="-450 450"/>
    <motor name="a2" joint="j2" class="arm_drive"/>
    <motor name="a3" joint="j3" class="arm_drive"/>
    <motor name="a4" joint="j4" class="wrist_drive"/>
    <motor name="a5" joint="j5" class="wrist_drive"/>
    <motor name="a6" joint="j6" class="wrist_drive"/>
  </actuator>

  <!-- Named poses of Reading 11. -->
  <keyframe>
    <key name="zero" qpos="0 0 0 0 0 0"/>
    <key name="q_int" qpos="0 -0.7853981633974483 0 -3.141592653589793 -1.5707963267948966 -1.5707963267948966"/>
    <key name="q_g" qpos="0.7853981633974483 0.7853981633974483 -1.5707963267948966 0 0 0"/>
  </keyframe>
</mujoco>
