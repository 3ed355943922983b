<?xml version="1.0"?>
<!-- A small 5-joint desk arm (base yaw, three pitch joints, wrist roll; 0.55 m of reach, 1.5 kg): solid cylinders, inertias computed for them. A test arm of ric scenario new for a position task (test/test_scenario_new.py, docs/scenarios.md). -->
<robot name="arm5_desk">
  <link name="base_link">
    <inertial><origin xyz="0 0 0.04"/><mass value="1"/>
      <inertia ixx="0.00143333" ixy="0" ixz="0" iyy="0.00143333" iyz="0" izz="0.0018"/></inertial>
    <visual><origin xyz="0 0 0.04"/><geometry><cylinder radius="0.06" length="0.08"/></geometry>
      <material name="m_base_link"><color rgba="0.3 0.3 0.3 1"/></material></visual>
    <collision><origin xyz="0 0 0.04"/><geometry><cylinder radius="0.06" length="0.08"/></geometry></collision>
  </link>
  <link name="link1">
    <inertial><origin xyz="0 0 0.025"/><mass value="0.5"/>
      <inertia ixx="0.000304167" ixy="0" ixz="0" iyy="0.000304167" iyz="0" izz="0.0004"/></inertial>
    <visual><origin xyz="0 0 0.025"/><geometry><cylinder radius="0.04" length="0.05"/></geometry>
      <material name="m_link1"><color rgba="0.9 0.5 0.1 1"/></material></visual>
    <collision><origin xyz="0 0 0.025"/><geometry><cylinder radius="0.04" length="0.05"/></geometry></collision>
  </link>
  <joint name="joint1" type="revolute">
    <parent link="base_link"/><child link="link1"/>
    <origin xyz="0 0 0.08" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.967060" upper="2.967060" effort="10" velocity="3.0"/>
  </joint>
  <link name="link2">
    <inertial><origin xyz="0 0 0.1"/><mass value="0.4"/>
      <inertia ixx="0.00139583" ixy="0" ixz="0" iyy="0.00139583" iyz="0" izz="0.000125"/></inertial>
    <visual><origin xyz="0 0 0.1"/><geometry><cylinder radius="0.025" length="0.2"/></geometry>
      <material name="m_link2"><color rgba="0.8 0.8 0.8 1"/></material></visual>
    <collision><origin xyz="0 0 0.1"/><geometry><cylinder radius="0.025" length="0.2"/></geometry></collision>
  </link>
  <joint name="joint2" type="revolute">
    <parent link="link1"/><child link="link2"/>
    <origin xyz="0 0 0.05" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-1.919862" upper="1.919862" effort="10" velocity="3.0"/>
  </joint>
  <link name="link3">
    <inertial><origin xyz="0 0 0.09"/><mass value="0.3"/>
      <inertia ixx="0.00084" ixy="0" ixz="0" iyy="0.00084" iyz="0" izz="6e-05"/></inertial>
    <visual><origin xyz="0 0 0.09"/><geometry><cylinder radius="0.02" length="0.18"/></geometry>
      <material name="m_link3"><color rgba="0.9 0.5 0.1 1"/></material></visual>
    <collision><origin xyz="0 0 0.09"/><geometry><cylinder radius="0.02" length="0.18"/></geometry></collision>
  </link>
  <joint name="joint3" type="revolute">
    <parent link="link2"/><child link="link3"/>
    <origin xyz="0 0 0.2" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-2.268928" upper="2.268928" effort="5" velocity="3.0"/>
  </joint>
  <link name="link4">
    <inertial><origin xyz="0 0 0.03"/><mass value="0.15"/>
      <inertia ixx="6e-05" ixy="0" ixz="0" iyy="6e-05" iyz="0" izz="3e-05"/></inertial>
    <visual><origin xyz="0 0 0.03"/><geometry><cylinder radius="0.02" length="0.06"/></geometry>
      <material name="m_link4"><color rgba="0.8 0.8 0.8 1"/></material></visual>
    <collision><origin xyz="0 0 0.03"/><geometry><cylinder radius="0.02" length="0.06"/></geometry></collision>
  </link>
  <joint name="joint4" type="revolute">
    <parent link="link3"/><child link="link4"/>
    <origin xyz="0 0 0.18" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-1.919862" upper="1.919862" effort="2" velocity="3.0"/>
  </joint>
  <link name="link5">
    <inertial><origin xyz="0 0 0.02"/><mass value="0.08"/>
      <inertia ixx="1.86667e-05" ixy="0" ixz="0" iyy="1.86667e-05" iyz="0" izz="1.6e-05"/></inertial>
    <visual><origin xyz="0 0 0.02"/><geometry><cylinder radius="0.02" length="0.04"/></geometry>
      <material name="m_link5"><color rgba="0.9 0.5 0.1 1"/></material></visual>
    <collision><origin xyz="0 0 0.02"/><geometry><cylinder radius="0.02" length="0.04"/></geometry></collision>
  </link>
  <joint name="joint5" type="revolute">
    <parent link="link4"/><child link="link5"/>
    <origin xyz="0 0 0.06" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.967060" upper="2.967060" effort="1" velocity="3.0"/>
  </joint>
  <link name="tool0">
    <inertial><origin xyz="0 0 0"/><mass value="0.01"/>
      <inertia ixx="1e-06" ixy="0" ixz="0" iyy="1e-06" iyz="0" izz="1e-06"/></inertial>
  </link>
  <joint name="tool0_joint" type="fixed">
    <parent link="link5"/><child link="tool0"/><origin xyz="0 0 0.05" rpy="0 0 0"/>
  </joint>
</robot>
