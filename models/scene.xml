<!-- The world around the IRp-6: floor, lights, cameras. The robot itself is in irp6.xml. -->
<mujoco model="irp6 scene">
  <include file="irp6.xml"/>

  <statistic center="0.4 0 0.9" extent="1.6"/>

  <visual>
    <headlight diffuse="0.5 0.5 0.5" ambient="0.3 0.3 0.3" specular="0 0 0"/>
    <global azimuth="135" elevation="-20" offwidth="1920" offheight="1080"/>
    <quality shadowsize="4096"/>
  </visual>

  <asset>
    <texture type="skybox" builtin="gradient" rgb1="0.55 0.65 0.8" rgb2="0.1 0.1 0.15" width="512" height="512"/>
    <texture type="2d" name="groundplane" builtin="checker" mark="edge" rgb1="0.3 0.32 0.35"
             rgb2="0.22 0.24 0.26" markrgb="0.8 0.8 0.8" width="300" height="300"/>
    <material name="groundplane" texture="groundplane" texuniform="true" texrepeat="5 5" reflectance="0.1"/>
  </asset>

  <worldbody>
    <light pos="0.5 -1 3" dir="-0.2 0.3 -1" directional="true"/>
    <light pos="-1 1 2.5" dir="0.3 -0.3 -1" diffuse="0.3 0.3 0.3"/>
    <geom name="floor" size="0 0 0.05" type="plane" material="groundplane" contype="0" conaffinity="0"/>
    <camera name="front" pos="2.6 -2.2 1.9" xyaxes="0.646 0.763 0 -0.29 0.245 0.925"/>
    <camera name="side" pos="0.4 -3.2 1.2" xyaxes="1 0 0 0 0.1 1"/>
  </worldbody>
</mujoco>
