<?xml version="1.0"?>
<!-- The UR10-class arm of tipguard_ur10.xml as a URDF, written from MuJoCo's compiled
     model of that file: link placements, joint axes and limits, masses, centres of mass
     and inertia tensors are the MJCF's; joint speed limits those of tipguard_ur10.toml
     (effort is not used). docs/MACHINES.md, "An arm given as URDF".
     The root link arm_mount is the mount B_M (site arm_mount, chassis axes). -->
<robot name="tipguard_ur10_arm">
  <link name="arm_mount"/>
  <link name="shoulder_link">
    <inertial><origin xyz="0.021 -0.027 0.1273" rpy="0 0 0"/><mass value="7.1"/><inertia ixx="0.029154400000000077" ixy="0.0" ixz="0.0" iyy="0.019968700000000054" iyz="0.0" izz="0.029154400000000077"/></inertial>
  </link>
  <joint name="shoulder_pan" type="revolute">
    <parent link="arm_mount"/><child link="shoulder_link"/>
    <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/><axis xyz="0.0 0.0 1.0"/><limit lower="-6.28319" upper="6.28319" effort="0" velocity="2.094"/>
  </joint>
  <link name="upper_arm_link">
    <inertial><origin xyz="-0.232 0.0 0.158" rpy="0 0 0"/><mass value="12.7"/><inertia ixx="0.03571870000000019" ixy="0.0" ixz="0.0" iyy="0.41425200000000223" iyz="0.0" izz="0.41425200000000223"/></inertial>
  </link>
  <joint name="shoulder_lift" type="revolute">
    <parent link="shoulder_link"/><child link="upper_arm_link"/>
    <origin xyz="0.0 0.0 0.1273" rpy="1.5707963267948966 -0.0 0.0"/><axis xyz="0.0 0.0 1.0"/><limit lower="-6.28319" upper="6.28319" effort="0" velocity="2.094"/>
  </joint>
  <link name="forearm_link">
    <inertial><origin xyz="-0.3323 0.0 0.068" rpy="0 0 0"/><mass value="4.27"/><inertia ixx="0.007686000000000042" ixy="0.0" ixz="0.0" iyy="0.12038800000000063" iyz="0.0" izz="0.12038800000000063"/></inertial>
  </link>
  <joint name="elbow" type="revolute">
    <parent link="upper_arm_link"/><child link="forearm_link"/>
    <origin xyz="-0.612 0.0 0.0" rpy="0.0 -0.0 0.0"/><axis xyz="0.0 0.0 1.0"/><limit lower="-3.14159" upper="3.14159" effort="0" velocity="3.142"/>
  </joint>
  <link name="wrist_1_link">
    <inertial><origin xyz="0.0 -0.018 0.170941" rpy="0 0 0"/><mass value="2.0"/><inertia ixx="0.003412500000000009" ixy="0.0" ixz="0.0" iyy="0.002025000000000005" iyz="0.0" izz="0.003412500000000009"/></inertial>
  </link>
  <joint name="wrist_1" type="revolute">
    <parent link="forearm_link"/><child link="wrist_1_link"/>
    <origin xyz="-0.5723 0.0 0.0" rpy="0.0 -0.0 0.0"/><axis xyz="0.0 0.0 1.0"/><limit lower="-6.28319" upper="6.28319" effort="0" velocity="3.142"/>
  </joint>
  <link name="wrist_2_link">
    <inertial><origin xyz="0.0 0.018 0.1087" rpy="0 0 0"/><mass value="2.0"/><inertia ixx="0.003412500000000009" ixy="0.0" ixz="0.0" iyy="0.002025000000000005" iyz="0.0" izz="0.003412500000000009"/></inertial>
  </link>
  <joint name="wrist_2" type="revolute">
    <parent link="wrist_1_link"/><child link="wrist_2_link"/>
    <origin xyz="0.0 0.0 0.163941" rpy="1.5707963267948966 -0.0 0.0"/><axis xyz="0.0 0.0 1.0"/><limit lower="-6.28319" upper="6.28319" effort="0" velocity="3.142"/>
  </joint>
  <link name="wrist_3_link">
    <inertial><origin xyz="0.0 0.0 0.0662" rpy="0 0 0"/><mass value="0.365"/><inertia ixx="0.00023344800000000125" ixy="0.0" ixz="0.0" iyy="0.00023344800000000125" iyz="0.0" izz="0.00036956200000000193"/></inertial>
  </link>
  <joint name="wrist_3" type="revolute">
    <parent link="wrist_2_link"/><child link="wrist_3_link"/>
    <origin xyz="0.0 0.0 0.1157" rpy="-1.5707963267948966 0.0 0.0"/><axis xyz="0.0 0.0 1.0"/><limit lower="-6.28319" upper="6.28319" effort="0" velocity="3.142"/>
  </joint>
  <link name="tool0">
    <inertial><origin xyz="0.0 0.0 0.03" rpy="0 0 0"/><mass value="1.0"/><inertia ixx="0.002" ixy="0.0" ixz="0.0" iyy="0.002" iyz="0.0" izz="0.001"/></inertial>
  </link>
  <joint name="tool0_fixed" type="fixed">
    <parent link="wrist_3_link"/><child link="tool0"/>
    <origin xyz="0.0 0.0 0.0922" rpy="0.0 -0.0 0.0"/>
  </joint>
  <link name="payload">
    <inertial><origin xyz="0.0 0.0 0.0" rpy="0 0 0"/><mass value="0.0"/><inertia ixx="0.0" ixy="0.0" ixz="0.0" iyy="0.0" iyz="0.0" izz="0.0"/></inertial>
  </link>
  <joint name="payload_fixed" type="fixed">
    <parent link="tool0"/><child link="payload"/>
    <origin xyz="0.0 0.0 0.1" rpy="0.0 -0.0 0.0"/>
  </joint>
</robot>
