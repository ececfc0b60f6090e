<!--
  tipguard_ur10: a UR10-class six-axis arm on a four-wheel omnidirectional base (robot only:
  no world, no options; the scenes include it). Primitive geoms, no meshes.

  Arm: Universal Robots UR10 (CB3), from the manufacturer's published table "Parameters for
  calculations of kinematics and dynamics" (Universal Robots support article): standard DH
  a = (0, -0.612, -0.5723, 0, 0, 0) m, d = (0.1273, 0, 0, 0.163941, 0.1157, 0.0922) m,
  alpha = (pi/2, 0, 0, pi/2, -pi/2, 0); link masses (7.1, 12.7, 4.27, 2.0, 2.0, 0.365) kg;
  centres of mass in the DH frames (0.021, 0, 0.027), (0.38, 0, 0.158), (0.24, 0, 0.068),
  (0, 0.007, 0.018), (0, 0.007, 0.018), (0, 0, -0.026) m. The table gives no inertia
  tensors: each link's inertia is that of a solid cylinder of its mass (radii 0.075, 0.075,
  0.06, 0.045, 0.045, 0.045 m; lengths 0.18, 0.612, 0.5723, 0.12, 0.12, 0.04 m). Joint
  speed limits 120 deg/s (joints 1-2) and 180 deg/s (3-6), rated payload 10 kg, as
  published. The parameters are published facts; this file is written for tipguard and
  shares its licence. The "tool0" body is a 1 kg gripper; "payload" (mass set at run time)
  hangs 0.1 m beyond the flange. Body i is placed at DH frame i-1 and turns about its z
  axis; its inertial is the DH table's expressed in that frame.

  Base: a 150 kg chassis (l1 = l2 = 0.3 m, w = 0.26 m, COM 0.22 m above the ground) on four
  independently steered and driven wheels of R_w = 0.1 m (m_w = 8 kg per corner), vertical
  suspension slides of equal stiffness 60000 N/m (springref: the unladen machine at
  qpos ~ 0); the arm base is mounted at 0.15 0 0.14 m from the chassis COM. Total
  211.4 kg. Names: the tipguard naming contract for the chassis and corners;
  the arm's own names, listed in tipguard_ur10.toml.
-->
<mujoco model="tipguard_ur10">
  <compiler angle="radian" inertiafromgeom="false" autolimits="true"/>

  <default>
    <default class="visual">
      <geom contype="0" conaffinity="0" group="1" mass="0"/>
    </default>
  </default>

  <worldbody>
    <body name="chassis" pos="0 0 0.22">
      <freejoint name="root"/>
      <inertial pos="0 0 0" mass="150" fullinertia="4.5 7.5 10 0 0 0"/>
      <geom name="chassis_box" type="box" size="0.42 0.2 0.09" pos="0 0 0.02" mass="0"
            contype="2" conaffinity="0" rgba="0.25 0.3 0.35 1"/>
      <site name="arm_mount" pos="0.15 0 0.14" size="0.02"/>
      <site name="imu" pos="0 0 0" size="0.02"/>

      <body name="susp_fl" pos="0.3 0.26 -0.120">
        <joint name="susp_fl" type="slide" axis="0 0 1" stiffness="60000" springref="-0.007332"
               damping="1200" range="-0.03 0.03"/>
        <inertial pos="0 0 0" mass="2" diaginertia="0.004 0.004 0.004"/>
        <body name="steer_fl" pos="0 0 0">
          <joint name="steer_fl" type="hinge" axis="0 0 1" range="-1.67 1.67" damping="1" armature="0.1"/>
          <inertial pos="0 0 0" mass="2" diaginertia="0.004 0.004 0.004"/>
          <body name="wheel_fl" pos="0 0 0">
            <joint name="drive_fl" type="hinge" axis="0 1 0" damping="0.1" armature="0.05"/>
            <inertial pos="0 0 0" mass="4" diaginertia="0.01 0.02 0.01"/>
            <geom name="tyre_fl" type="sphere" size="0.1" mass="0" contype="1" conaffinity="0"
                  condim="3" friction="0.8 0.005 0.0001" solref="0.02 1"
                  solimp="0.99 0.99 0.001" rgba="0.1 0.1 0.1 0.25"/>
            <site name="touch_fl" type="sphere" size="0.115" group="5" rgba="0 0 0 0"/>
            <geom name="tyre_fl_visual" type="cylinder" size="0.1 0.04" quat="0.7071068 0.7071068 0 0"
                  class="visual" rgba="0.15 0.15 0.15 1"/>
          </body>
        </body>
      </body>
      <body name="susp_fr" pos="0.3 -0.26 -0.120">
        <joint name="susp_fr" type="slide" axis="0 0 1" stiffness="60000" springref="-0.007332"
               damping="1200" range="-0.03 0.03"/>
        <inertial pos="0 0 0" mass="2" diaginertia="0.004 0.004 0.004"/>
        <body name="steer_fr" pos="0 0 0">
          <joint name="steer_fr" type="hinge" axis="0 0 1" range="-1.67 1.67" damping="1" armature="0.1"/>
          <inertial pos="0 0 0" mass="2" diaginertia="0.004 0.004 0.004"/>
          <body name="wheel_fr" pos="0 0 0">
            <joint name="drive_fr" type="hinge" axis="0 1 0" damping="0.1" armature="0.05"/>
            <inertial pos="0 0 0" mass="4" diaginertia="0.01 0.02 0.01"/>
            <geom name="tyre_fr" type="sphere" size="0.1" mass="0" contype="1" conaffinity="0"
                  condim="3" friction="0.8 0.005 0.0001" solref="0.02 1"
                  solimp="0.99 0.99 0.001" rgba="0.1 0.1 0.1 0.25"/>
            <site name="touch_fr" type="sphere" size="0.115" group="5" rgba="0 0 0 0"/>
            <geom name="tyre_fr_visual" type="cylinder" size="0.1 0.04" quat="0.7071068 0.7071068 0 0"
                  class="visual" rgba="0.15 0.15 0.15 1"/>
          </body>
        </body>
      </body>
      <body name="susp_rr" pos="-0.3 -0.26 -0.120">
        <joint name="susp_rr" type="slide" axis="0 0 1" stiffness="60000" springref="-0.007332"
               damping="1200" range="-0.03 0.03"/>
        <inertial pos="0 0 0" mass="2" diaginertia="0.004 0.004 0.004"/>
        <body name="steer_rr" pos="0 0 0">
          <joint name="steer_rr" type="hinge" axis="0 0 1" range="-1.67 1.67" damping="1" armature="0.1"/>
          <inertial pos="0 0 0" mass="2" diaginertia="0.004 0.004 0.004"/>
          <body name="wheel_rr" pos="0 0 0">
            <joint name="drive_rr" type="hinge" axis="0 1 0" damping="0.1" armature="0.05"/>
            <inertial pos="0 0 0" mass="4" diaginertia="0.01 0.02 0.01"/>
            <geom name="tyre_rr" type="sphere" size="0.1" mass="0" contype="1" conaffinity="0"
                  condim="3" friction="0.8 0.005 0.0001" solref="0.02 1"
                  solimp="0.99 0.99 0.001" rgba="0.1 0.1 0.1 0.25"/>
            <site name="touch_rr" type="sphere" size="0.115" group="5" rgba="0 0 0 0"/>
            <geom name="tyre_rr_visual" type="cylinder" size="0.1 0.04" quat="0.7071068 0.7071068 0 0"
                  class="visual" rgba="0.15 0.15 0.15 1"/>
          </body>
        </body>
      </body>
      <body name="susp_rl" pos="-0.3 0.26 -0.120">
        <joint name="susp_rl" type="slide" axis="0 0 1" stiffness="60000" springref="-0.007332"
               damping="1200" range="-0.03 0.03"/>
        <inertial pos="0 0 0" mass="2" diaginertia="0.004 0.004 0.004"/>
        <body name="steer_rl" pos="0 0 0">
          <joint name="steer_rl" type="hinge" axis="0 0 1" range="-1.67 1.67" damping="1" armature="0.1"/>
          <inertial pos="0 0 0" mass="2" diaginertia="0.004 0.004 0.004"/>
          <body name="wheel_rl" pos="0 0 0">
            <joint name="drive_rl" type="hinge" axis="0 1 0" damping="0.1" armature="0.05"/>
            <inertial pos="0 0 0" mass="4" diaginertia="0.01 0.02 0.01"/>
            <geom name="tyre_rl" type="sphere" size="0.1" mass="0" contype="1" conaffinity="0"
                  condim="3" friction="0.8 0.005 0.0001" solref="0.02 1"
                  solimp="0.99 0.99 0.001" rgba="0.1 0.1 0.1 0.25"/>
            <site name="touch_rl" type="sphere" size="0.115" group="5" rgba="0 0 0 0"/>
            <geom name="tyre_rl_visual" type="cylinder" size="0.1 0.04" quat="0.7071068 0.7071068 0 0"
                  class="visual" rgba="0.15 0.15 0.15 1"/>
          </body>
        </body>
      </body>

      <body name="shoulder_link" pos="0.15 0 0.14">
        <joint name="shoulder_pan" type="hinge" axis="0 0 1" range="-6.28319 6.28319" damping="2.0" armature="0.1"/>
        <inertial pos="0.021 -0.027 0.1273" mass="7.1" fullinertia="0.0291544 0.0199687 0.0291544 0 0 0"/>
        <geom name="shoulder_link_geom" type="capsule" fromto="0 0 0 0 0 0.1273" size="0.075" mass="0" contype="4" conaffinity="0" rgba="0.55 0.6 0.65 1"/>
        <body name="upper_arm_link" pos="0 0 0.1273" quat="0.707107 0.707107 0 0">
          <joint name="shoulder_lift" type="hinge" axis="0 0 1" range="-6.28319 6.28319" damping="2.0" armature="0.1"/>
          <inertial pos="-0.232 0 0.158" mass="12.7" fullinertia="0.0357187 0.414252 0.414252 0 0 0"/>
          <geom name="upper_arm_link_geom" type="capsule" fromto="0 0 0 -0.612 0 0" size="0.075" mass="0" contype="4" conaffinity="0" rgba="0.55 0.6 0.65 1"/>
          <body name="forearm_link" pos="-0.612 0 0" quat="1 0 0 0">
            <joint name="elbow" type="hinge" axis="0 0 1" range="-3.14159 3.14159" damping="2.0" armature="0.1"/>
            <inertial pos="-0.3323 0 0.068" mass="4.27" fullinertia="0.007686 0.120388 0.120388 0 0 0"/>
            <geom name="forearm_link_geom" type="capsule" fromto="0 0 0 -0.5723 0 0" size="0.06" mass="0" contype="4" conaffinity="0" rgba="0.55 0.6 0.65 1"/>
            <body name="wrist_1_link" pos="-0.5723 0 0" quat="1 0 0 0">
              <joint name="wrist_1" type="hinge" axis="0 0 1" range="-6.28319 6.28319" damping="0.5" armature="0.02"/>
              <inertial pos="0 -0.018 0.170941" mass="2.0" fullinertia="0.0034125 0.002025 0.0034125 0 0 0"/>
              <geom name="wrist_1_link_geom" type="capsule" fromto="0 0 0 0 0 0.163941" size="0.045" mass="0" contype="4" conaffinity="0" rgba="0.55 0.6 0.65 1"/>
              <body name="wrist_2_link" pos="0 0 0.163941" quat="0.707107 0.707107 0 0">
                <joint name="wrist_2" type="hinge" axis="0 0 1" range="-6.28319 6.28319" damping="0.5" armature="0.02"/>
                <inertial pos="0 0.018 0.1087" mass="2.0" fullinertia="0.0034125 0.002025 0.0034125 0 0 0"/>
                <geom name="wrist_2_link_geom" type="capsule" fromto="0 0 0 0 0 0.1157" size="0.045" mass="0" contype="4" conaffinity="0" rgba="0.55 0.6 0.65 1"/>
                <body name="wrist_3_link" pos="0 0 0.1157" quat="0.707107 -0.707107 0 0">
                  <joint name="wrist_3" type="hinge" axis="0 0 1" range="-6.28319 6.28319" damping="0.5" armature="0.02"/>
                  <inertial pos="0 0 0.0662" mass="0.365" fullinertia="0.000233448 0.000233448 0.000369562 0 0 0"/>
                  <geom name="wrist_3_link_geom" type="capsule" fromto="0 0 0 0 0 0.0922" size="0.045" mass="0" contype="4" conaffinity="0" rgba="0.55 0.6 0.65 1"/>
                  <body name="tool0" pos="0 0 0.0922" quat="1 0 0 0">
                    <inertial pos="0 0 0.03" mass="1.0" diaginertia="0.002 0.002 0.001"/>
                    <geom name="gripper" type="cylinder" size="0.04 0.03" pos="0 0 0.03" mass="0" contype="4" conaffinity="0" rgba="0.2 0.2 0.2 1"/>
                    <site name="tool_tip" pos="0 0 0.08" size="0.01"/>
                    <body name="payload" pos="0 0 0.1">
                      <inertial pos="0 0 0" mass="0.001" diaginertia="1e-6 1e-6 1e-6"/>
                      <geom name="payload_visual" type="box" size="0.05 0.05 0.05" class="visual" rgba="0.45 0.3 0.15 0.8"/>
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
    <velocity name="steer_fl" joint="steer_fl" kv="80" forcerange="-200 200"/>
    <velocity name="steer_fr" joint="steer_fr" kv="80" forcerange="-200 200"/>
    <velocity name="steer_rr" joint="steer_rr" kv="80" forcerange="-200 200"/>
    <velocity name="steer_rl" joint="steer_rl" kv="80" forcerange="-200 200"/>
    <velocity name="drive_fl" joint="drive_fl" kv="60" forcerange="-80 80"/>
    <velocity name="drive_fr" joint="drive_fr" kv="60" forcerange="-80 80"/>
    <velocity name="drive_rr" joint="drive_rr" kv="60" forcerange="-80 80"/>
    <velocity name="drive_rl" joint="drive_rl" kv="60" forcerange="-80 80"/>
    <velocity name="shoulder_pan" joint="shoulder_pan" kv="3000" forcerange="-330 330"/>
    <velocity name="shoulder_lift" joint="shoulder_lift" kv="3000" forcerange="-330 330"/>
    <velocity name="elbow" joint="elbow" kv="2000" forcerange="-150 150"/>
    <velocity name="wrist_1" joint="wrist_1" kv="300" forcerange="-56 56"/>
    <velocity name="wrist_2" joint="wrist_2" kv="300" forcerange="-56 56"/>
    <velocity name="wrist_3" joint="wrist_3" kv="300" forcerange="-56 56"/>
  </actuator>
</mujoco>
