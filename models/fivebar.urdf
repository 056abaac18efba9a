<?xml version="1.0"?>
<!--
  Five-bar planar parallel manipulator of Le & Kang, Neurocomputing 137 (2014), section 5.

  Two serial chains hang from the world at A1 = (0, 0) and A2 = (l0, 0) = (0.132, 0) m.
  Every joint is revolute about +z; every link lies along its own frame's +x axis, with the
  frame origin at the link's proximal joint. Joint positions are RELATIVE angles:
    a1, a2 : angle of the proximal link from world +x (= theta_a1, theta_a2 of the paper);
    p1, p2 : angle of the distal link relative to its proximal link
             (absolute theta_pi = a_i + p_i).
  Inertial data: COM at r from the proximal joint on the link axis, izz about the COM;
  ixx ~ 0 and iyy = izz (thin rods along x; only izz matters for planar motion).
  Only the base joints a1, a2 are actuated (transmissions). The loop is closed at the
  end-effector E by a ball constraint between the tips of the two distal links, so a
  discrete (SAP) MultibodyPlant is required. The mechanism moves in the horizontal plane:
  gravity along -z does no work on these joints (G = 0 as in the paper).
  Joint friction is not modelled here (damping 0): it is applied by the JointFriction system.
-->
<robot name="fivebar">
  <material name="chain1_blue"><color rgba="0.15 0.35 0.85 1"/></material>
  <material name="chain2_orange"><color rgba="0.95 0.45 0.1 1"/></material>
  <material name="joint_grey"><color rgba="0.2 0.2 0.2 1"/></material>
  <link name="world"/>
  <link name="link11">
    <inertial>
      <origin xyz="0.055 0 0" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="1e-6" ixy="0" ixz="0" iyy="0.0033" iyz="0" izz="0.0033"/>
    </inertial>
    <visual>
      <origin xyz="0.051 0 0.0" rpy="0 0 0"/>
      <geometry><box size="0.102 0.008 0.004"/></geometry>
      <material name="chain1_blue"/>
    </visual>
    <visual>
      <origin xyz="0 0 0.0" rpy="0 0 0"/>
      <geometry><sphere radius="0.007"/></geometry>
      <material name="joint_grey"/>
    </visual>
  </link>
  <link name="link12">
    <inertial>
      <origin xyz="0.09 0 0" rpy="0 0 0"/>
      <mass value="1.2"/>
      <inertia ixx="1e-6" ixy="0" ixz="0" iyy="0.0072" iyz="0" izz="0.0072"/>
    </inertial>
    <visual>
      <origin xyz="0.09 0 0.008" rpy="0 0 0"/>
      <geometry><box size="0.18 0.008 0.004"/></geometry>
      <material name="chain1_blue"/>
    </visual>
    <visual>
      <origin xyz="0 0 0.008" rpy="0 0 0"/>
      <geometry><sphere radius="0.007"/></geometry>
      <material name="joint_grey"/>
    </visual>
    <visual>
      <origin xyz="0.18 0 0.008" rpy="0 0 0"/>
      <geometry><sphere radius="0.005"/></geometry>
      <material name="joint_grey"/>
    </visual>
  </link>
  <joint name="a1" type="continuous">
    <parent link="world"/>
    <child link="link11"/>
    <origin xyz="0.0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <dynamics damping="0"/>
  </joint>
  <joint name="p1" type="continuous">
    <parent link="link11"/>
    <child link="link12"/>
    <origin xyz="0.102 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <dynamics damping="0"/>
  </joint>
  <link name="link21">
    <inertial>
      <origin xyz="0.055 0 0" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="1e-6" ixy="0" ixz="0" iyy="0.0033" iyz="0" izz="0.0033"/>
    </inertial>
    <visual>
      <origin xyz="0.051 0 0.0" rpy="0 0 0"/>
      <geometry><box size="0.102 0.008 0.004"/></geometry>
      <material name="chain2_orange"/>
    </visual>
    <visual>
      <origin xyz="0 0 0.0" rpy="0 0 0"/>
      <geometry><sphere radius="0.007"/></geometry>
      <material name="joint_grey"/>
    </visual>
  </link>
  <link name="link22">
    <inertial>
      <origin xyz="0.09 0 0" rpy="0 0 0"/>
      <mass value="1.2"/>
      <inertia ixx="1e-6" ixy="0" ixz="0" iyy="0.0072" iyz="0" izz="0.0072"/>
    </inertial>
    <visual>
      <origin xyz="0.09 0 0.008" rpy="0 0 0"/>
      <geometry><box size="0.18 0.008 0.004"/></geometry>
      <material name="chain2_orange"/>
    </visual>
    <visual>
      <origin xyz="0 0 0.008" rpy="0 0 0"/>
      <geometry><sphere radius="0.007"/></geometry>
      <material name="joint_grey"/>
    </visual>
    <visual>
      <origin xyz="0.18 0 0.008" rpy="0 0 0"/>
      <geometry><sphere radius="0.005"/></geometry>
      <material name="joint_grey"/>
    </visual>
  </link>
  <joint name="a2" type="continuous">
    <parent link="world"/>
    <child link="link21"/>
    <origin xyz="0.132 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <dynamics damping="0"/>
  </joint>
  <joint name="p2" type="continuous">
    <parent link="link21"/>
    <child link="link22"/>
    <origin xyz="0.102 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <dynamics damping="0"/>
  </joint>
  <transmission name="a1_transmission" type="SimpleTransmission">
    <actuator name="a1_motor"/>
    <joint name="a1"/>
    <mechanicalReduction>1</mechanicalReduction>
  </transmission>
  <transmission name="a2_transmission" type="SimpleTransmission">
    <actuator name="a2_motor"/>
    <joint name="a2"/>
    <mechanicalReduction>1</mechanicalReduction>
  </transmission>
  <!-- Loop closure at the end-effector E: tip of link12 coincides with tip of link22. -->
  <drake:ball_constraint>
    <drake:ball_constraint_body_A name="link12"/>
    <drake:ball_constraint_body_B name="link22"/>
    <drake:ball_constraint_p_AP value="0.18 0 0"/>
    <drake:ball_constraint_p_BQ value="0.18 0 0"/>
  </drake:ball_constraint>
</robot>
