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
  q5 +-120, q6 +-360. Velocity limits are nominal.
  Inertials and effort limits are estimates, not manufacturer data (used by the effort cost):
  - Masses: the published arm weight (29 kg) split over the links by their size: base 5.5
    (fixed), link_1 8, link_2 7, link_3 4, link_4 3, link_5 1.2, link_6 0.3 kg; the flange link
    carries the gripper (1 kg, not part of the 29 kg). Each link's CoM and inertia are those
    of its visual primitive as a uniform solid of that mass.
  - Effort limits: 1.5 x the largest static torque with the rated maximum payload (5 kg) at
    the tool point over 20000 random configurations within the joint limits (joint 2: 113.5,
    joint 3: 49.2, joints 4 and 5: 11.8 N m), rounded up; joint 1 (vertical axis, no gravity
    torque) takes joint 2's; joint 6 (the load on its axis) 1.5 x the torque of 5 kg held
    5 cm off its axis. So: 175, 175, 75, 18, 18, 4 N m.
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
      <origin xyz="0 0 0.1" rpy="0 0 0"/>
      <mass value="5.5"/>
      <inertia ixx="0.029471" ixy="0" ixz="0" iyy="0.029471" iyz="0" izz="0.022275"/>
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
      <origin xyz="0 0 0.1675" rpy="0 0 0"/>
      <mass value="8.0"/>
      <inertia ixx="0.084617" ixy="0" ixz="0" iyy="0.084617" iyz="0" izz="0.019600"/>
    </inertial>
  </link>
  <joint name="joint_1" type="revolute">
    <parent link="base_link"/>
    <child link="link_1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9670597284" upper="2.9670597284" velocity="4.36" effort="175"/>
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
      <origin xyz="0.1825 0 0" rpy="0 0 0"/>
      <mass value="7.0"/>
      <inertia ixx="0.007467" ixy="0" ixz="0" iyy="0.081448" iyz="0" izz="0.081448"/>
    </inertial>
  </link>
  <joint name="joint_2" type="revolute">
    <parent link="link_1"/>
    <child link="link_2"/>
    <origin xyz="0.075 0 0.335" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.3161255788" upper="0.7853981634" velocity="4.36" effort="175"/>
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
      <origin xyz="-0.045 0 0" rpy="0 0 0"/>
      <mass value="4.0"/>
      <inertia ixx="0.003267" ixy="0" ixz="0" iyy="0.004333" iyz="0" izz="0.004333"/>
    </inertial>
  </link>
  <joint name="joint_3" type="revolute">
    <parent link="link_2"/>
    <child link="link_3"/>
    <origin xyz="0.365 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.5061454831" upper="4.4680428851" velocity="4.36" effort="75"/>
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
      <origin xyz="0 0 -0.2025" rpy="0 0 0"/>
      <mass value="3.0"/>
      <inertia ixx="0.042206" ixy="0" ixz="0" iyy="0.042206" iyz="0" izz="0.002400"/>
    </inertial>
  </link>
  <joint name="joint_4" type="revolute">
    <parent link="link_3"/>
    <child link="link_4"/>
    <origin xyz="-0.09 0 0.405" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.3161255788" upper="3.3161255788" velocity="6.54" effort="18"/>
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
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="1.2"/>
      <inertia ixx="0.000972" ixy="0" ixz="0" iyy="0.000972" iyz="0" izz="0.000972"/>
    </inertial>
  </link>
  <joint name="joint_5" type="revolute">
    <parent link="link_4"/>
    <child link="link_5"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.0943951024" upper="2.0943951024" velocity="6.54" effort="18"/>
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
      <origin xyz="0 0 0.04" rpy="0 0 0"/>
      <mass value="0.3"/>
      <inertia ixx="0.000228" ixy="0" ixz="0" iyy="0.000228" iyz="0" izz="0.000135"/>
    </inertial>
  </link>
  <joint name="joint_6" type="revolute">
    <parent link="link_5"/>
    <child link="link_6"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.2831853072" upper="6.2831853072" velocity="10.47" effort="4"/>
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
      <origin xyz="0 0 0.065" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="0.002608" ixy="0" ixz="0" iyy="0.001483" iyz="0" izz="0.001275"/>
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
