<!--
  Level ground with a 0.15 m kerb under the right-hand wheels (ramped, so a sphere tyre
  climbs it with traction), for driving one side up a bump. MuJoCo-only scene: includes the robot file (pinocchio reads only the robot).
  Options (docs/PHYSICS.md): elliptic cones with impratio 10 (cuts creep on slopes), implicitfast,
  auto-reset on divergence disabled (the plant raises PlantDivergence on any warning instead).
-->
<mujoco model="tipguard_scene_kerb">
  <include file="tipguard_machine.xml"/>

  <option timestep="0.002" integrator="implicitfast" cone="elliptic" impratio="10"
          gravity="0 0 -9.8066">
    <flag autoreset="disable"/>
  </option>
  <size memory="20M"/>

  <visual>
    <global offwidth="1280" offheight="720"/>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.5 0.5 0.5"/>
  </visual>

  <asset>
    <texture name="grid" type="2d" builtin="checker" width="512" height="512"
             rgb1="0.35 0.42 0.3" rgb2="0.3 0.36 0.26"/>
    <material name="ground" texture="grid" texrepeat="20 20" reflectance="0"/>
    <material name="kerb" rgba="0.6 0.6 0.6 1"/>
  </asset>

  <worldbody>
    <light name="sun" pos="0 0 30" dir="0.2 0.3 -1" directional="true"/>
    <geom name="ground" type="plane" size="100 100 0.1" material="ground"
          contype="1" conaffinity="7" priority="1" friction="0.8 0.005 0.0001" solref="0.02 1"
          solimp="0.99 0.99 0.001"/>
    <!-- kerb under the right track (y = -0.875): 0.6 m ramp up to 0.15 m, 1.8 m flat top,
         0.6 m ramp down; starts 0.3 m ahead of the front-right tyre -->
    <geom name="kerb_up" type="box" size="0.309 0.45 0.05" pos="2.1121 -0.875 0.0265"
          quat="0.99251 0 -0.12219 0" material="kerb" contype="1" conaffinity="7" priority="1"
          friction="0.8 0.005 0.0001" solref="0.02 1" solimp="0.99 0.99 0.001"/>
    <geom name="kerb_top" type="box" size="0.9 0.45 0.075" pos="3.3 -0.875 0.075"
          material="kerb" contype="1" conaffinity="7" priority="1"
          friction="0.8 0.005 0.0001" solref="0.02 1" solimp="0.99 0.99 0.001"/>
    <geom name="kerb_down" type="box" size="0.309 0.45 0.05" pos="4.4879 -0.875 0.0265"
          quat="0.99251 0 0.12219 0" material="kerb" contype="1" conaffinity="7" priority="1"
          friction="0.8 0.005 0.0001" solref="0.02 1" solimp="0.99 0.99 0.001"/>
    <camera name="overview" pos="-7 -7 5" mode="targetbody" target="chassis"/>
    <camera name="side" pos="0 -9 2.5" mode="targetbody" target="chassis"/>
  </worldbody>

  <!-- per-tyre normal contact force (touch sites on the wheel bodies), read by the plant
       to average the wheel loads over each control period -->
  <sensor>
    <touch name="load_fl" site="touch_fl"/>
    <touch name="load_fr" site="touch_fr"/>
    <touch name="load_rr" site="touch_rr"/>
    <touch name="load_rl" site="touch_rl"/>
  </sensor>
</mujoco>
