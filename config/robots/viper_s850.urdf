<?xml version="1.0"?>
<!--
  Adept Viper s850 with a parallel pneumatic gripper, built from its DH parameters (metres):
  a1 = 0.075, d1 = 0.335, a2 = 0.365, a3 = 0.090, d4 = 0.405, d6 = 0.080 (flange).
  Zero-angle convention of the closed-form model (all joints at 0: arm upright, flange at
  (0.35, 0, 0.82) pointing up): joint 1 about base z; joints 2 and 3 about y (positive q2
  lowers the upper arm); joint 4 about the forearm axis; joint 5 about y; joint 6 about the
  approach axis. Joints 4, 5 and 6 intersect at the wrist centre.
  Tool frame `gripper`: 0.130 m beyond the flange along the approach axis (z), the point
  between the fingertips; same orientation as the flange (z = approach).
  Collision model: each link's <collision> is its <visual> primitive (cylinders, boxes, a
  sphere at the wrist), sized from the DH lengths above, so that what is drawn is what the
  collision cost measures (docs/design.md §10).
  Joint limits are the manufacturer's (deg): q1 +-170, q2 -190..45, q3 -29..256, q4 +-190,
  q5 +-120, q6 +-360. Velocity limits are nominal; masses are placeholders (kinematics only).
-->
<robot name="viper_s850">
  <material name="grey"><color rgba="0.7 0.7 0.72 1"/></material>
  <link name="base_link">
    <visual>
      <origin xyz="0 0 0.1" rpy="0 0 0"/>
      <geometry><cylinder radius="0.09" length="0.2"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.1" rpy="0 0 0"/>
      <geometry><cylinder radius="0.09" length="0.2"/></geometry>
    </collision>
    <inertial>
      <mass value="5.0"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/>
    </inertial>
  </link>
  <link name="link_1">
    <visual>
      <origin xyz="0 0 0.1675" rpy="0 0 0"/>
      <geometry><cylinder radius="0.07" length="0.335"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.1675" rpy="0 0 0"/>
      <geometry><cylinder radius="0.07" length="0.335"/></geometry>
    </collision>
    <inertial>
      <mass value="1.0"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/>
    </inertial>
  </link>
  <joint name="joint_1" type="revolute">
    <parent link="base_link"/>
    <child link="link_1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9670597284" upper="2.9670597284" velocity="4.36" effort="100"/>
  </joint>
  <link name="link_2">
    <visual>
      <origin xyz="0.1825 0 0" rpy="0 0 0"/>
      <geometry><box size="0.365 0.08 0.08"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0.1825 0 0" rpy="0 0 0"/>
      <geometry><box size="0.365 0.08 0.08"/></geometry>
    </collision>
    <inertial>
      <mass value="1.0"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/>
    </inertial>
  </link>
  <joint name="joint_2" type="revolute">
    <parent link="link_1"/>
    <child link="link_2"/>
    <origin xyz="0.075 0 0.335" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.3161255788" upper="0.7853981634" velocity="4.36" effort="100"/>
  </joint>
  <link name="link_3">
    <visual>
      <origin xyz="-0.045 0 0" rpy="0 0 0"/>
      <geometry><box size="0.09 0.07 0.07"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="-0.045 0 0" rpy="0 0 0"/>
      <geometry><box size="0.09 0.07 0.07"/></geometry>
    </collision>
    <inertial>
      <mass value="1.0"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/>
    </inertial>
  </link>
  <joint name="joint_3" type="revolute">
    <parent link="link_2"/>
    <child link="link_3"/>
    <origin xyz="0.365 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.5061454831" upper="4.4680428851" velocity="4.36" effort="100"/>
  </joint>
  <link name="link_4">
    <visual>
      <origin xyz="0 0 -0.2025" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.405"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 -0.2025" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.405"/></geometry>
    </collision>
    <inertial>
      <mass value="1.0"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/>
    </inertial>
  </link>
  <joint name="joint_4" type="revolute">
    <parent link="link_3"/>
    <child link="link_4"/>
    <origin xyz="-0.09 0 0.405" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.3161255788" upper="3.3161255788" velocity="6.54" effort="100"/>
  </joint>
  <link name="link_5">
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.045"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.045"/></geometry>
    </collision>
    <inertial>
      <mass value="1.0"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/>
    </inertial>
  </link>
  <joint name="joint_5" type="revolute">
    <parent link="link_4"/>
    <child link="link_5"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.0943951024" upper="2.0943951024" velocity="6.54" effort="100"/>
  </joint>
  <link name="link_6">
    <visual>
      <origin xyz="0 0 0.04" rpy="0 0 0"/>
      <geometry><cylinder radius="0.03" length="0.08"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.04" rpy="0 0 0"/>
      <geometry><cylinder radius="0.03" length="0.08"/></geometry>
    </collision>
    <inertial>
      <mass value="1.0"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/>
    </inertial>
  </link>
  <joint name="joint_6" type="revolute">
    <parent link="link_5"/>
    <child link="link_6"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.2831853072" upper="6.2831853072" velocity="10.47" effort="100"/>
  </joint>
  <link name="flange">
    <visual>
      <origin xyz="0 0 0.065" rpy="0 0 0"/>
      <geometry><box size="0.03 0.12 0.13"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.065" rpy="0 0 0"/>
      <geometry><box size="0.03 0.12 0.13"/></geometry>
    </collision>
    <inertial>
      <mass value="0.2"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/>
    </inertial>
  </link>
  <joint name="flange_joint" type="fixed">
    <parent link="link_6"/>
    <child link="flange"/>
    <origin xyz="0 0 0.080" rpy="0 0 0"/>
  </joint>
  <link name="gripper"/>
  <joint name="gripper_joint" type="fixed">
    <parent link="flange"/>
    <child link="gripper"/>
    <origin xyz="0 0 0.130" rpy="0 0 0"/>
  </joint>
</robot>
