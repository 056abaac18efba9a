<?xml version="1.0"?>
<!-- Exported from the CAD assembly "PickArm_v2" (scripts/make_cad_export.py writes this
     copy). Units: m, kg. Loop closure at the closing_* frames. -->
<robot name="pick_arm" xmlns:drake="http://drake.mit.edu">
  <link name="frame">
    <inertial>
      <origin xyz="0 0.06 -0.03" rpy="0 0 0"/>
      <mass value="3.0"/>
      <inertia ixx="0.006" ixy="0" ixz="0" iyy="0.002" iyz="0" izz="0.006"/>
    </inertial>
    <visual>
      <origin xyz="0 0.06 -0.03" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/frame.stl"/></geometry>
    </visual>
  </link>
  <link name="upper_arm_L">
    <inertial>
      <origin xyz="0 0.11 0" rpy="0 0 0"/>
      <mass value="0.45"/>
      <inertia ixx="0.00183" ixy="0" ixz="0" iyy="3e-05" iyz="0" izz="0.00183"/>
    </inertial>
    <visual>
      <origin xyz="0 0.11 0" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/upper_arm.stl"/></geometry>
    </visual>
  </link>
  <link name="forearm_L">
    <inertial>
      <origin xyz="0 0.15 0" rpy="0 0 0"/>
      <mass value="0.35"/>
      <inertia ixx="0.00263667" ixy="0" ixz="0" iyy="2.33333e-05" iyz="0" izz="0.00263667"/>
    </inertial>
    <visual>
      <origin xyz="0 0.15 0" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/forearm.stl"/></geometry>
    </visual>
  </link>
  <link name="closing_link_L">
    <inertial>
      <mass value="410000"/>
      <inertia ixx="4.1" ixy="0" ixz="0" iyy="4.1" iyz="0" izz="4.1"/>
    </inertial>
    <visual><geometry><sphere radius="0.005"/></geometry></visual>
  </link>
  <link name="upper_arm_R">
    <inertial>
      <origin xyz="0 0.11 0" rpy="0 0 0"/>
      <mass value="0.45"/>
      <inertia ixx="0.00183" ixy="0" ixz="0" iyy="3e-05" iyz="0" izz="0.00183"/>
    </inertial>
    <visual>
      <origin xyz="0 0.11 0" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/upper_arm.stl"/></geometry>
    </visual>
  </link>
  <link name="forearm_R">
    <inertial>
      <origin xyz="0 0.15 0" rpy="0 0 0"/>
      <mass value="0.35"/>
      <inertia ixx="0.00263667" ixy="0" ixz="0" iyy="2.33333e-05" iyz="0" izz="0.00263667"/>
    </inertial>
    <visual>
      <origin xyz="0 0.15 0" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/forearm.stl"/></geometry>
    </visual>
  </link>
  <link name="closing_link_R">
    <inertial>
      <mass value="410000"/>
      <inertia ixx="4.1" ixy="0" ixz="0" iyy="4.1" iyz="0" izz="4.1"/>
    </inertial>
    <visual><geometry><sphere radius="0.005"/></geometry></visual>
  </link>
  <link name="tool">
    <inertial>
      <mass value="1e-09"/>
      <inertia ixx="1e-15" ixy="0" ixz="0" iyy="1e-15" iyz="0" izz="1e-15"/>
    </inertial>
  </link>
  <joint name="shoulder_L" type="continuous">
    <parent link="frame"/>
    <child link="upper_arm_L"/>
    <origin xyz="0 0.0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit effort="1" velocity="1"/>
  </joint>
  <joint name="elbow_L" type="continuous">
    <parent link="upper_arm_L"/>
    <child link="forearm_L"/>
    <origin xyz="0 0.22 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit effort="1" velocity="1"/>
  </joint>
  <joint name="closing_L" type="continuous">
    <parent link="forearm_L"/>
    <child link="closing_link_L"/>
    <origin xyz="0 0.3 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit effort="1" velocity="1"/>
  </joint>
  <joint name="shoulder_R" type="continuous">
    <parent link="frame"/>
    <child link="upper_arm_R"/>
    <origin xyz="0 0.12 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit effort="1" velocity="1"/>
  </joint>
  <joint name="elbow_R" type="continuous">
    <parent link="upper_arm_R"/>
    <child link="forearm_R"/>
    <origin xyz="0 0.22 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit effort="1" velocity="1"/>
  </joint>
  <joint name="closing_R" type="continuous">
    <parent link="forearm_R"/>
    <child link="closing_link_R"/>
    <origin xyz="0 0.3 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit effort="1" velocity="1"/>
  </joint>
  <joint name="tool_frame" type="fixed">
    <parent link="forearm_L"/>
    <child link="tool"/>
    <origin xyz="0 0.3 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
  </joint>
  <drake:ball_constraint>
    <drake:ball_constraint_body_A name="closing_link_L"/>
    <drake:ball_constraint_body_B name="closing_link_R"/>
    <drake:ball_constraint_p_AP value="0 0 0"/>
    <drake:ball_constraint_p_BQ value="0 0 0"/>
  </drake:ball_constraint>
</robot>
