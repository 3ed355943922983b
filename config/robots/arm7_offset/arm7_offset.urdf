<?xml version="1.0"?>
<!-- A 7-joint arm with offset joints (shoulder and elbow offsets, as on arms without a spherical shoulder): solid cylinders, inertias computed for them. A test arm of ric scenario new (test/test_scenario_new.py, docs/scenarios.md). -->
<robot name="arm7_offset">
  <link name="base_link">
    <inertial><origin xyz="0 0 0.05"/><mass value="3"/>
      <inertia ixx="0.0073" ixy="0" ixz="0" iyy="0.0073" iyz="0" izz="0.0096"/></inertial>
    <visual><origin xyz="0 0 0.05"/><geometry><cylinder radius="0.08" length="0.1"/></geometry>
      <material name="m_base_link"><color rgba="0.3 0.3 0.3 1"/></material></visual>
    <collision><origin xyz="0 0 0.05"/><geometry><cylinder radius="0.08" length="0.1"/></geometry></collision>
  </link>
  <link name="link1">
    <inertial><origin xyz="0 0 0.125"/><mass value="4"/>
      <inertia ixx="0.0257333" ixy="0" ixz="0" iyy="0.0257333" iyz="0" izz="0.0098"/></inertial>
    <visual><origin xyz="0 0 0.125"/><geometry><cylinder radius="0.07" length="0.25"/></geometry>
      <material name="m_link1"><color rgba="0.9 0.5 0.1 1"/></material></visual>
    <collision><origin xyz="0 0 0.125"/><geometry><cylinder radius="0.07" length="0.25"/></geometry></collision>
  </link>
  <joint name="joint1" type="revolute">
    <parent link="base_link"/><child link="link1"/>
    <origin xyz="0 0 0.1" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.967060" upper="2.967060" effort="150" velocity="3.0"/>
  </joint>
  <link name="link2">
    <inertial><origin xyz="0 0 0.15"/><mass value="3.5"/>
      <inertia ixx="0.0294" ixy="0" ixz="0" iyy="0.0294" iyz="0" izz="0.0063"/></inertial>
    <visual><origin xyz="0 0 0.15"/><geometry><cylinder radius="0.06" length="0.3"/></geometry>
      <material name="m_link2"><color rgba="0.8 0.8 0.8 1"/></material></visual>
    <collision><origin xyz="0 0 0.15"/><geometry><cylinder radius="0.06" length="0.3"/></geometry></collision>
  </link>
  <joint name="joint2" type="revolute">
    <parent link="link1"/><child link="link2"/>
    <origin xyz="0.08 0 0.25" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-2.094395" upper="2.094395" effort="150" velocity="3.0"/>
  </joint>
  <link name="link3">
    <inertial><origin xyz="0 0 0.1"/><mass value="2.5"/>
      <inertia ixx="0.00989583" ixy="0" ixz="0" iyy="0.00989583" iyz="0" izz="0.003125"/></inertial>
    <visual><origin xyz="0 0 0.1"/><geometry><cylinder radius="0.05" length="0.2"/></geometry>
      <material name="m_link3"><color rgba="0.9 0.5 0.1 1"/></material></visual>
    <collision><origin xyz="0 0 0.1"/><geometry><cylinder radius="0.05" length="0.2"/></geometry></collision>
  </link>
  <joint name="joint3" type="revolute">
    <parent link="link2"/><child link="link3"/>
    <origin xyz="0 -0.05 0.3" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.967060" upper="2.967060" effort="80" velocity="3.0"/>
  </joint>
  <link name="link4">
    <inertial><origin xyz="0 0 0.125"/><mass value="2"/>
      <inertia ixx="0.0116667" ixy="0" ixz="0" iyy="0.0116667" iyz="0" izz="0.0025"/></inertial>
    <visual><origin xyz="0 0 0.125"/><geometry><cylinder radius="0.05" length="0.25"/></geometry>
      <material name="m_link4"><color rgba="0.8 0.8 0.8 1"/></material></visual>
    <collision><origin xyz="0 0 0.125"/><geometry><cylinder radius="0.05" length="0.25"/></geometry></collision>
  </link>
  <joint name="joint4" type="revolute">
    <parent link="link3"/><child link="link4"/>
    <origin xyz="0 0 0.2" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-2.094395" upper="2.094395" effort="80" velocity="3.0"/>
  </joint>
  <link name="link5">
    <inertial><origin xyz="0 0 0.1"/><mass value="1.5"/>
      <inertia ixx="0.0056" ixy="0" ixz="0" iyy="0.0056" iyz="0" izz="0.0012"/></inertial>
    <visual><origin xyz="0 0 0.1"/><geometry><cylinder radius="0.04" length="0.2"/></geometry>
      <material name="m_link5"><color rgba="0.9 0.5 0.1 1"/></material></visual>
    <collision><origin xyz="0 0 0.1"/><geometry><cylinder radius="0.04" length="0.2"/></geometry></collision>
  </link>
  <joint name="joint5" type="revolute">
    <parent link="link4"/><child link="link5"/>
    <origin xyz="0 0.04 0.25" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.967060" upper="2.967060" effort="30" velocity="3.0"/>
  </joint>
  <link name="link6">
    <inertial><origin xyz="0 0 0.05"/><mass value="1"/>
      <inertia ixx="0.00123333" ixy="0" ixz="0" iyy="0.00123333" iyz="0" izz="0.0008"/></inertial>
    <visual><origin xyz="0 0 0.05"/><geometry><cylinder radius="0.04" length="0.1"/></geometry>
      <material name="m_link6"><color rgba="0.8 0.8 0.8 1"/></material></visual>
    <collision><origin xyz="0 0 0.05"/><geometry><cylinder radius="0.04" length="0.1"/></geometry></collision>
  </link>
  <joint name="joint6" type="revolute">
    <parent link="link5"/><child link="link6"/>
    <origin xyz="0 0 0.2" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-2.094395" upper="2.094395" effort="30" velocity="3.0"/>
  </joint>
  <link name="link7">
    <inertial><origin xyz="0 0 0.025"/><mass value="0.3"/>
      <inertia ixx="0.000154375" ixy="0" ixz="0" iyy="0.000154375" iyz="0" izz="0.00018375"/></inertial>
    <visual><origin xyz="0 0 0.025"/><geometry><cylinder radius="0.035" length="0.05"/></geometry>
      <material name="m_link7"><color rgba="0.9 0.5 0.1 1"/></material></visual>
    <collision><origin xyz="0 0 0.025"/><geometry><cylinder radius="0.035" length="0.05"/></geometry></collision>
  </link>
  <joint name="joint7" type="revolute">
    <parent link="link6"/><child link="link7"/>
    <origin xyz="0 0 0.1" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3.054326" upper="3.054326" effort="15" velocity="3.0"/>
  </joint>
  <link name="tool0">
    <inertial><origin xyz="0 0 0"/><mass value="0.01"/>
      <inertia ixx="1e-06" ixy="0" ixz="0" iyy="1e-06" iyz="0" izz="1e-06"/></inertial>
  </link>
  <joint name="tool0_joint" type="fixed">
    <parent link="link7"/><child link="tool0"/><origin xyz="0 0 0.08" rpy="0 0 0"/>
  </joint>
</robot>
