<!--
  tipguard compact machine: a 0.56 t carrier with a 0.55-scale crane (robot only, no world
  and no options, so that pinocchio can read it; the scenes include it).

  Chassis (the Table 1 symbols): m_BC = 360 kg, l1 = l2 = 0.63 m, w = 0.48 m, R_w = 0.2 m,
  z_C = 0.25 m, m_w = 12 kg per corner (susp 3 + steer 2 + wheel 7, COMs at the wheel
  centre), arm mount B_M = (0.28, 0, 0.14) m from the chassis COM. Total 561 kg.
  The chassis body frame is {B_C} (origin at the chassis COM, x forward, y left, z up).
  Suspension: vertical slides of equal stiffness 200000 N/m (D = 0.5); springref puts the
  machine with the arm and no payload (513 kg sprung) at qpos ~ 0; damping 4 kN s/m
  (damping ratio ~ 0.4). Tyres: spheres of R_w (one contact below the wheel centre);
  contact parameters as the reference machine's.

  Arm (the reference crane at 0.55 scale, masses x 0.16): slew column 25 kg (±170°), lift
  boom 0.55 m 60 kg, tilt jib 0.62 m 20 kg, telescope 40 kg with 0-0.66 m stroke, tool 8 kg,
  payload body (mass set at run time; rated 150 kg in tipguard_compact.toml).
  Velocity servos throughout; the plant closes the position loop and applies the limits of
  the machine file.
-->
<mujoco model="tipguard_compact">
  <compiler angle="radian" inertiafromgeom="false" autolimits="true"/>

  <default>
    <default class="visual">
      <geom contype="0" conaffinity="0" group="1" mass="0"/>
    </default>
  </default>

  <worldbody>
    <body name="chassis" pos="0 0 0.25">
      <freejoint name="root"/>
      <inertial pos="0 0 0" mass="360" fullinertia="30 55 70 1 -3 1"/>
      <geom name="chassis_box" type="box" size="0.85 0.33 0.12" pos="0 0 0.02" mass="0"
            contype="2" conaffinity="0" rgba="0.2 0.55 0.75 1"/>
      <site name="arm_mount" pos="0.28 0 0.14" size="0.03"/>
      <site name="imu" pos="0 0 0" size="0.02"/>

      <body name="susp_fl" pos="0.63 0.48 -0.050">
        <joint name="susp_fl" type="slide" axis="0 0 1" stiffness="200000" springref="-0.006288"
               damping="4000" range="-0.04 0.04"/>
        <inertial pos="0 0 0" mass="3" diaginertia="0.01 0.01 0.01"/>
        <body name="steer_fl" pos="0 0 0">
          <joint name="steer_fl" type="hinge" axis="0 0 1" range="-1.67 1.67" damping="5" armature="0.5"/>
          <inertial pos="0 0 0" mass="2" diaginertia="0.008 0.008 0.008"/>
          <body name="wheel_fl" pos="0 0 0">
            <joint name="drive_fl" type="hinge" axis="0 1 0" damping="0.5" armature="0.2"/>
            <inertial pos="0 0 0" mass="7" diaginertia="0.07 0.14 0.07"/>
            <geom name="tyre_fl" type="sphere" size="0.2" mass="0" contype="1" conaffinity="0"
                  condim="3" friction="0.8 0.005 0.0001" solref="0.02 1"
                  solimp="0.99 0.99 0.001" rgba="0.1 0.1 0.1 0.25"/>
            <site name="touch_fl" type="sphere" size="0.230" group="5" rgba="0 0 0 0"/>
            <geom name="tyre_fl_visual" type="cylinder" size="0.2 0.09" quat="0.7071068 0.7071068 0 0"
                  class="visual" rgba="0.15 0.15 0.15 1"/>
          </body>
        </body>
      </body>
      <body name="susp_fr" pos="0.63 -0.48 -0.050">
        <joint name="susp_fr" type="slide" axis="0 0 1" stiffness="200000" springref="-0.006288"
               damping="4000" range="-0.04 0.04"/>
        <inertial pos="0 0 0" mass="3" diaginertia="0.01 0.01 0.01"/>
        <body name="steer_fr" pos="0 0 0">
          <joint name="steer_fr" type="hinge" axis="0 0 1" range="-1.67 1.67" damping="5" armature="0.5"/>
          <inertial pos="0 0 0" mass="2" diaginertia="0.008 0.008 0.008"/>
          <body name="wheel_fr" pos="0 0 0">
            <joint name="drive_fr" type="hinge" axis="0 1 0" damping="0.5" armature="0.2"/>
            <inertial pos="0 0 0" mass="7" diaginertia="0.07 0.14 0.07"/>
            <geom name="tyre_fr" type="sphere" size="0.2" mass="0" contype="1" conaffinity="0"
                  condim="3" friction="0.8 0.005 0.0001" solref="0.02 1"
                  solimp="0.99 0.99 0.001" rgba="0.1 0.1 0.1 0.25"/>
            <site name="touch_fr" type="sphere" size="0.230" group="5" rgba="0 0 0 0"/>
            <geom name="tyre_fr_visual" type="cylinder" size="0.2 0.09" quat="0.7071068 0.7071068 0 0"
                  class="visual" rgba="0.15 0.15 0.15 1"/>
          </body>
        </body>
      </body>
      <body name="susp_rr" pos="-0.63 -0.48 -0.050">
        <joint name="susp_rr" type="slide" axis="0 0 1" stiffness="200000" springref="-0.006288"
               damping="4000" range="-0.04 0.04"/>
        <inertial pos="0 0 0" mass="3" diaginertia="0.01 0.01 0.01"/>
        <body name="steer_rr" pos="0 0 0">
          <joint name="steer_rr" type="hinge" axis="0 0 1" range="-1.67 1.67" damping="5" armature="0.5"/>
          <inertial pos="0 0 0" mass="2" diaginertia="0.008 0.008 0.008"/>
          <body name="wheel_rr" pos="0 0 0">
            <joint name="drive_rr" type="hinge" axis="0 1 0" damping="0.5" armature="0.2"/>
            <inertial pos="0 0 0" mass="7" diaginertia="0.07 0.14 0.07"/>
            <geom name="tyre_rr" type="sphere" size="0.2" mass="0" contype="1" conaffinity="0"
                  condim="3" friction="0.8 0.005 0.0001" solref="0.02 1"
                  solimp="0.99 0.99 0.001" rgba="0.1 0.1 0.1 0.25"/>
            <site name="touch_rr" type="sphere" size="0.230" group="5" rgba="0 0 0 0"/>
            <geom name="tyre_rr_visual" type="cylinder" size="0.2 0.09" quat="0.7071068 0.7071068 0 0"
                  class="visual" rgba="0.15 0.15 0.15 1"/>
          </body>
        </body>
      </body>
      <body name="susp_rl" pos="-0.63 0.48 -0.050">
        <joint name="susp_rl" type="slide" axis="0 0 1" stiffness="200000" springref="-0.006288"
               damping="4000" range="-0.04 0.04"/>
        <inertial pos="0 0 0" mass="3" diaginertia="0.01 0.01 0.01"/>
        <body name="steer_rl" pos="0 0 0">
          <joint name="steer_rl" type="hinge" axis="0 0 1" range="-1.67 1.67" damping="5" armature="0.5"/>
          <inertial pos="0 0 0" mass="2" diaginertia="0.008 0.008 0.008"/>
          <body name="wheel_rl" pos="0 0 0">
            <joint name="drive_rl" type="hinge" axis="0 1 0" damping="0.5" armature="0.2"/>
            <inertial pos="0 0 0" mass="7" diaginertia="0.07 0.14 0.07"/>
            <geom name="tyre_rl" type="sphere" size="0.2" mass="0" contype="1" conaffinity="0"
                  condim="3" friction="0.8 0.005 0.0001" solref="0.02 1"
                  solimp="0.99 0.99 0.001" rgba="0.1 0.1 0.1 0.25"/>
            <site name="touch_rl" type="sphere" size="0.230" group="5" rgba="0 0 0 0"/>
            <geom name="tyre_rl_visual" type="cylinder" size="0.2 0.09" quat="0.7071068 0.7071068 0 0"
                  class="visual" rgba="0.15 0.15 0.15 1"/>
          </body>
        </body>
      </body>

      <body name="slew" pos="0.28 0 0.14">
        <joint name="slew" type="hinge" axis="0 0 1" range="-2.967 2.967" damping="20"/>
        <inertial pos="0.03 0 0.06" mass="25" fullinertia="0.3 0.3 0.2 0 -0.02 0"/>
        <geom name="slew_column" type="cylinder" size="0.12 0.08" pos="0.03 0 0.07" mass="0"
              contype="4" conaffinity="0" rgba="0.9 0.45 0.1 1"/>
        <body name="boom" pos="0.10 0 0.11">
          <joint name="lift" type="hinge" axis="0 -1 0" range="-0.35 1.40" damping="50"/>
          <inertial pos="0.275 0 0.03" mass="60" fullinertia="0.25 1.75 1.7 0 -0.08 0"/>
          <geom name="boom_link" type="box" size="0.275 0.066 0.082" pos="0.275 0 0" mass="0"
                contype="4" conaffinity="0" rgba="0.9 0.55 0.1 1"/>
          <body name="jib" pos="0.55 0 0">
            <joint name="tilt" type="hinge" axis="0 -1 0" range="-2.70 0.40" damping="30"/>
            <inertial pos="0.275 0 0" mass="20" diaginertia="0.04 0.67 0.67"/>
            <geom name="jib_link" type="box" size="0.31 0.055 0.055" pos="0.31 0 0" mass="0"
                  contype="4" conaffinity="0" rgba="0.9 0.65 0.1 1"/>
            <body name="telescope" pos="0.18 0 0">
              <joint name="extend" type="slide" axis="1 0 0" range="0 0.66" damping="100"/>
              <inertial pos="0.22 0 0" mass="40" diaginertia="0.05 0.67 0.67"/>
              <geom name="telescope_link" type="box" size="0.22 0.041 0.041" pos="0.22 0 0"
                    mass="0" contype="4" conaffinity="0" rgba="0.7 0.7 0.7 1"/>
              <body name="tool" pos="0.44 0 0">
                <inertial pos="0 0 -0.08" mass="8" diaginertia="0.05 0.05 0.03"/>
                <geom name="tool_body" type="cylinder" size="0.066 0.08" pos="0 0 -0.08" mass="0"
                      contype="4" conaffinity="0" rgba="0.3 0.3 0.3 1"/>
                <site name="tool_tip" pos="0 0 -0.165" size="0.02"/>
                <body name="payload" pos="0 0 -0.25">
                  <inertial pos="0 0 0" mass="0.001" diaginertia="1e-6 1e-6 1e-6"/>
                  <geom name="payload_visual" type="box" size="0.08 0.08 0.08" class="visual"
                        rgba="0.45 0.3 0.15 0.8"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <velocity name="steer_fl" joint="steer_fl" kv="300" forcerange="-1000 1000"/>
    <velocity name="steer_fr" joint="steer_fr" kv="300" forcerange="-1000 1000"/>
    <velocity name="steer_rr" joint="steer_rr" kv="300" forcerange="-1000 1000"/>
    <velocity name="steer_rl" joint="steer_rl" kv="300" forcerange="-1000 1000"/>
    <velocity name="drive_fl" joint="drive_fl" kv="600" forcerange="-600 600"/>
    <velocity name="drive_fr" joint="drive_fr" kv="600" forcerange="-600 600"/>
    <velocity name="drive_rr" joint="drive_rr" kv="600" forcerange="-600 600"/>
    <velocity name="drive_rl" joint="drive_rl" kv="600" forcerange="-600 600"/>
    <velocity name="slew" joint="slew" kv="100000" forcerange="-5000 5000"/>
    <velocity name="lift" joint="lift" kv="100000" forcerange="-12000 12000"/>
    <velocity name="tilt" joint="tilt" kv="100000" forcerange="-8000 8000"/>
    <velocity name="extend" joint="extend" kv="100000" forcerange="-6000 6000"/>
  </actuator>
</mujoco>
