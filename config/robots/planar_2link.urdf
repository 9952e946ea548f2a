<?xml version="1.0"?>
<!--
  Planar two-link arm of the paper's 2-D example: both joints about z, links along x,
  moving in the world x-y plane. Link lengths 0.50 m and 0.40 m; tool frame `gripper` at the
  end of link 2. Use it with a position task in the plane (task axes x, y).
-->
<robot name="planar_2link">
  <material name="blue"><color rgba="0.3 0.4 0.8 1"/></material>
  <link name="base_link">
    <visual><geometry><cylinder radius="0.05" length="0.02"/></geometry><material name="blue"/></visual>
  </link>
  <link name="link_1">
    <visual><origin xyz="0.25 0 0" rpy="0 0 0"/><geometry><box size="0.50 0.03 0.02"/></geometry><material name="blue"/></visual>
    <inertial><mass value="1.0"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
  </link>
  <link name="link_2">
    <visual><origin xyz="0.20 0 0" rpy="0 0 0"/><geometry><box size="0.40 0.03 0.02"/></geometry><material name="blue"/></visual>
    <inertial><mass value="1.0"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
  </link>
  <link name="gripper"/>
  <joint name="joint_1" type="revolute">
    <parent link="base_link"/><child link="link_1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3.1415926536" upper="3.1415926536" velocity="3.0" effort="50"/>
  </joint>
  <joint name="joint_2" type="revolute">
    <parent link="link_1"/><child link="link_2"/>
    <origin xyz="0.50 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.9670597284" upper="2.9670597284" velocity="3.0" effort="50"/>
  </joint>
  <joint name="gripper_joint" type="fixed">
    <parent link="link_2"/><child link="gripper"/>
    <origin xyz="0.40 0 0" rpy="0 0 0"/>
  </joint>
</robot>
