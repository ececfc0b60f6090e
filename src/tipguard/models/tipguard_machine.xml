<!--
  tipguard reference machine: robot only (no world, no options) so that pinocchio can read it.

  Chassis = Petrović & Mattila 2022 Table 1 (docs/PHYSICS.md):
    m_BC = 2200 kg, l1 = l2 = 1.15 m, w = 0.875 m, z_C = 0.45 m, R_w = 0.35 m,
    m_w = 60 kg per corner (susp 15 + steer 10 + wheel 35, all COMs at the wheel centre),
    arm mount B_M = (0.5, 0, 0.25) m from the chassis COM.
  The chassis body frame IS {B_C}: origin at the chassis COM (inertial pos = 0), x forward,
  y left, z up. The wheel bodies sit at their corners (+-l, +-w, R_w - z_C) at qpos = 0.
  Chassis inertia tensor about the COM (fullinertia = Ixx Iyy Izz Ixy Ixz Iyz, tensor entries
  as they appear in I*omega) with non-zero products so every analytic term is exercised.

  Suspension: vertical slide joints of equal stiffness k = 1e6 N/m (=> the D = 0.5 split);
  springref = -7690 N / k puts the nominal machine (arm folded, no payload, ~3137 kg sprung)
  at qpos ~ 0; damping 22 kN s/m ~ damping ratio 0.4 for ~785 kg per corner.
  Tyres: spheres of R_w (a single contact straight below the wheel centre along the ground
  normal on plane, slope and kerb; contact point stays at (+-l, +-w) when steering).
  Contacts: solref 0.02 (stiff next to the springs: ~0.3 mm penetration per 10 kN) and a
  constant impedance solimp 0.99 0.99 (a LINEAR contact in series with the equal springs
  keeps D = 0.5; a rising impedance 0.95-0.99 made the effective corner stiffness
  load-dependent: ~90 N split error). 0.02 rather than 0.01 halves the single-sample wheel
  hops of a scrubbing tyre. Elliptic cones / impratio 10 are set in the scenes. Spheres
  measured against cylinders: a cylinder makes 2 rim contacts per tyre on a plane and 4x
  the dropouts while driving. Joint armature (steer 5, drive 2 kg m^2) stands for the
  hydraulic motors and keeps the velocity servos well conditioned.
  Touch sites touch_w on the wheel bodies feed the scenes' per-tyre touch sensors.
  Collision bits: tyres contype 1, chassis contype 2, arm contype 4; the scene ground has
  conaffinity 7. Robot parts never collide with each other.

  Arm (serial equivalent of the authors' heavy-duty crane, docs/PHYSICS.md):
    slew (hinge z, +-170 deg) 150 kg column; lift boom 1.0 m, 367 kg (307 + lift cylinder);
    tilt jib 1.13 m, 120 kg (55 + tilt/extension cylinders); telescope 250 kg, stroke 0-1.2 m;
    tool 50 kg; payload (mass set at run time, 0-800 kg; 1 g placeholder).
    Positive lift and tilt raise the boom / jib (axes -y). Reach at full extension ~3.5 m.
  All actuators are velocity servos; the plant closes an outer position loop and enforces
  the hydraulic speed / acceleration limits (tipguard.simulation.plant.PlantConfig).
-->
<mujoco model="tipguard_machine">
  <compiler angle="radian" inertiafromgeom="false" autolimits="true"/>

  <default>
    <default class="visual">
      <geom contype="0" conaffinity="0" group="1" mass="0"/>
    </default>
  </default>

  <worldbody>
    <body name="chassis" pos="0 0 0.45">
      <freejoint name="root"/>
      <inertial pos="0 0 0" mass="2200" fullinertia="900 2000 2300 30 -120 40"/>
      <geom name="chassis_box" type="box" size="1.55 0.6 0.22" pos="0 0 0.03" mass="0"
            contype="2" conaffinity="0" rgba="0.85 0.6 0.1 1"/>
      <geom name="cab" type="box" size="0.45 0.5 0.45" pos="-0.85 0 0.7" class="visual"
            rgba="0.3 0.3 0.35 1"/>
      <site name="arm_mount" pos="0.5 0 0.25" size="0.05"/>
      <site name="imu" pos="0 0 0" size="0.03"/>

      <body name="susp_fl" pos="1.15 0.875 -0.1">
        <joint name="susp_fl" type="slide" axis="0 0 1" stiffness="1e6" springref="-0.00769"
               damping="22000" range="-0.08 0.08"/>
        <inertial pos="0 0 0" mass="15" diaginertia="0.2 0.2 0.2"/>
        <body name="steer_fl" pos="0 0 0">
          <joint name="steer_fl" type="hinge" axis="0 0 1" range="-1.67 1.67" damping="50" armature="5"/>
          <inertial pos="0 0 0" mass="10" diaginertia="0.15 0.15 0.15"/>
          <body name="wheel_fl" pos="0 0 0">
            <joint name="drive_fl" type="hinge" axis="0 1 0" damping="5" armature="2"/>
            <inertial pos="0 0 0" mass="35" diaginertia="1.2 2.1 1.2"/>
            <geom name="tyre_fl" type="sphere" size="0.35" mass="0" contype="1" conaffinity="0"
                  condim="3" friction="0.8 0.005 0.0001" solref="0.02 1"
                  solimp="0.99 0.99 0.001" rgba="0.1 0.1 0.1 0.25"/>
            <site name="touch_fl" type="sphere" size="0.4" group="5" rgba="0 0 0 0"/>
            <geom name="tyre_fl_visual" type="cylinder" size="0.35 0.17" quat="0.7071068 0.7071068 0 0"
                  class="visual" rgba="0.15 0.15 0.15 1"/>
          </body>
        </body>
      </body>

      <body name="susp_fr" pos="1.15 -0.875 -0.1">
        <joint name="susp_fr" type="slide" axis="0 0 1" stiffness="1e6" springref="-0.00769"
               damping="22000" range="-0.08 0.08"/>
        <inertial pos="0 0 0" mass="15" diaginertia="0.2 0.2 0.2"/>
        <body name="steer_fr" pos="0 0 0">
          <joint name="steer_fr" type="hinge" axis="0 0 1" range="-1.67 1.67" damping="50" armature="5"/>
          <inertial pos="0 0 0" mass="10" diaginertia="0.15 0.15 0.15"/>
          <body name="wheel_fr" pos="0 0 0">
            <joint name="drive_fr" type="hinge" axis="0 1 0" damping="5" armature="2"/>
            <inertial pos="0 0 0" mass="35" diaginertia="1.2 2.1 1.2"/>
            <geom name="tyre_fr" type="sphere" size="0.35" mass="0" contype="1" conaffinity="0"
                  condim="3" friction="0.8 0.005 0.0001" solref="0.02 1"
                  solimp="0.99 0.99 0.001" rgba="0.1 0.1 0.1 0.25"/>
            <site name="touch_fr" type="sphere" size="0.4" group="5" rgba="0 0 0 0"/>
            <geom name="tyre_fr_visual" type="cylinder" size="0.35 0.17" quat="0.7071068 0.7071068 0 0"
                  class="visual" rgba="0.15 0.15 0.15 1"/>
          </body>
        </body>
      </body>

      <body name="susp_rr" pos="-1.15 -0.875 -0.1">
        <joint name="susp_rr" type="slide" axis="0 0 1" stiffness="1e6" springref="-0.00769"
               damping="22000" range="-0.08 0.08"/>
        <inertial pos="0 0 0" mass="15" diaginertia="0.2 0.2 0.2"/>
        <body name="steer_rr" pos="0 0 0">
          <joint name="steer_rr" type="hinge" axis="0 0 1" range="-1.67 1.67" damping="50" armature="5"/>
          <inertial pos="0 0 0" mass="10" diaginertia="0.15 0.15 0.15"/>
          <body name="wheel_rr" pos="0 0 0">
            <joint name="drive_rr" type="hinge" axis="0 1 0" damping="5" armature="2"/>
            <inertial pos="0 0 0" mass="35" diaginertia="1.2 2.1 1.2"/>
            <geom name="tyre_rr" type="sphere" size="0.35" mass="0" contype="1" conaffinity="0"
                  condim="3" friction="0.8 0.005 0.0001" solref="0.02 1"
                  solimp="0.99 0.99 0.001" rgba="0.1 0.1 0.1 0.25"/>
            <site name="touch_rr" type="sphere" size="0.4" group="5" rgba="0 0 0 0"/>
            <geom name="tyre_rr_visual" type="cylinder" size="0.35 0.17" quat="0.7071068 0.7071068 0 0"
                  class="visual" rgba="0.15 0.15 0.15 1"/>
          </body>
        </body>
      </body>

      <body name="susp_rl" pos="-1.15 0.875 -0.1">
        <joint name="susp_rl" type="slide" axis="0 0 1" stiffness="1e6" springref="-0.00769"
               damping="22000" range="-0.08 0.08"/>
        <inertial pos="0 0 0" mass="15" diaginertia="0.2 0.2 0.2"/>
        <body name="steer_rl" pos="0 0 0">
          <joint name="steer_rl" type="hinge" axis="0 0 1" range="-1.67 1.67" damping="50" armature="5"/>
          <inertial pos="0 0 0" mass="10" diaginertia="0.15 0.15 0.15"/>
          <body name="wheel_rl" pos="0 0 0">
            <joint name="drive_rl" type="hinge" axis="0 1 0" damping="5" armature="2"/>
            <inertial pos="0 0 0" mass="35" diaginertia="1.2 2.1 1.2"/>
            <geom name="tyre_rl" type="sphere" size="0.35" mass="0" contype="1" conaffinity="0"
                  condim="3" friction="0.8 0.005 0.0001" solref="0.02 1"
                  solimp="0.99 0.99 0.001" rgba="0.1 0.1 0.1 0.25"/>
            <site name="touch_rl" type="sphere" size="0.4" group="5" rgba="0 0 0 0"/>
            <geom name="tyre_rl_visual" type="cylinder" size="0.35 0.17" quat="0.7071068 0.7071068 0 0"
                  class="visual" rgba="0.15 0.15 0.15 1"/>
          </body>
        </body>
      </body>

      <body name="slew" pos="0.5 0 0.25">
        <joint name="slew" type="hinge" axis="0 0 1" range="-2.967 2.967" damping="200"/>
        <inertial pos="0.05 0 0.1" mass="150" fullinertia="8 8 5 0 -0.5 0"/>
        <geom name="slew_column" type="cylinder" size="0.22 0.15" pos="0.05 0 0.12" mass="0"
              contype="4" conaffinity="0" rgba="0.9 0.45 0.1 1"/>
        <body name="boom" pos="0.185 0 0.205">
          <joint name="lift" type="hinge" axis="0 -1 0" range="-0.35 1.40" damping="500"/>
          <inertial pos="0.5 0 0.05" mass="367" fullinertia="4.7 33.3 32.5 0 -1.5 0"/>
          <geom name="boom_link" type="box" size="0.5 0.12 0.15" pos="0.5 0 0" mass="0"
                contype="4" conaffinity="0" rgba="0.9 0.55 0.1 1"/>
          <body name="jib" pos="1.0 0 0">
            <joint name="tilt" type="hinge" axis="0 -1 0" range="-2.70 0.40" damping="300"/>
            <inertial pos="0.5 0 0" mass="120" diaginertia="0.8 13.2 13.2"/>
            <geom name="jib_link" type="box" size="0.565 0.1 0.1" pos="0.565 0 0" mass="0"
                  contype="4" conaffinity="0" rgba="0.9 0.65 0.1 1"/>
            <body name="telescope" pos="0.33 0 0">
              <joint name="extend" type="slide" axis="1 0 0" range="0 1.2" damping="1000"/>
              <inertial pos="0.4 0 0" mass="250" diaginertia="0.94 13.8 13.8"/>
              <geom name="telescope_link" type="box" size="0.4 0.075 0.075" pos="0.4 0 0"
                    mass="0" contype="4" conaffinity="0" rgba="0.7 0.7 0.7 1"/>
              <body name="tool" pos="0.8 0 0">
                <inertial pos="0 0 -0.15" mass="50" diaginertia="1.0 1.0 0.6"/>
                <geom name="tool_body" type="cylinder" size="0.12 0.15" pos="0 0 -0.15" mass="0"
                      contype="4" conaffinity="0" rgba="0.3 0.3 0.3 1"/>
                <site name="tool_tip" pos="0 0 -0.3" size="0.04"/>
                <body name="payload" pos="0 0 -0.45">
                  <inertial pos="0 0 0" mass="0.001" diaginertia="1e-6 1e-6 1e-6"/>
                  <geom name="payload_visual" type="box" size="0.15 0.15 0.15" class="visual"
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
    <velocity name="steer_fl" joint="steer_fl" kv="2000" forcerange="-8000 8000"/>
    <velocity name="steer_fr" joint="steer_fr" kv="2000" forcerange="-8000 8000"/>
    <velocity name="steer_rr" joint="steer_rr" kv="2000" forcerange="-8000 8000"/>
    <velocity name="steer_rl" joint="steer_rl" kv="2000" forcerange="-8000 8000"/>
    <velocity name="drive_fl" joint="drive_fl" kv="5000" forcerange="-6000 6000"/>
    <velocity name="drive_fr" joint="drive_fr" kv="5000" forcerange="-6000 6000"/>
    <velocity name="drive_rr" joint="drive_rr" kv="5000" forcerange="-6000 6000"/>
    <velocity name="drive_rl" joint="drive_rl" kv="5000" forcerange="-6000 6000"/>
    <velocity name="slew" joint="slew" kv="1000000" forcerange="-60000 60000"/>
    <velocity name="lift" joint="lift" kv="1000000" forcerange="-120000 120000"/>
    <velocity name="tilt" joint="tilt" kv="1000000" forcerange="-80000 80000"/>
    <velocity name="extend" joint="extend" kv="1000000" forcerange="-40000 40000"/>
  </actuator>
</mujoco>
