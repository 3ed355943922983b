<?xml version="1.0"?>
<!-- Four-joint planar arm of Table 1 (crank rotation experiment).
     Joint axes are vertical (z); the arm moves in the horizontal x-y plane.
     Joint angles are relative: joint i turns link i about the tip of link i-1;
     joint 1 is measured from the world x-axis. Each link lies along its own x-axis.
     Inertial values: mass, centre of mass (distance from the proximal joint) and
     moment of inertia about the centre of mass (izz), as in Table 1. ixx and iyy
     play no part in planar motion; they are chosen so the tensor is physical.
     No collision geometry: the links of a planar arm overlap in the plane by design. -->
<robot name="planar4">
  <link name="base_link">
    <inertial><origin xyz="0 0 0"/><mass value="0"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial>
  </link>
  <joint name="joint1" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0.0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.2832" upper="6.2832" effort="100.0" velocity="20.0"/>
  </joint>
  <link name="link1">
    <inertial>
      <origin xyz="0.128 0 0" rpy="0 0 0"/>
      <mass value="3.392"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.29312" iyz="0" izz="0.29312"/>
    </inertial>
    <visual>
      <origin xyz="0.14 0 0" rpy="0 1.5708 0"/>
      <geometry><cylinder radius="0.02" length="0.28"/></geometry>
    </visual>
  </link>
  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0.28 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.2832" upper="6.2832" effort="100.0" velocity="20.0"/>
  </joint>
  <link name="link2">
    <inertial>
      <origin xyz="0.128 0 0" rpy="0 0 0"/>
      <mass value="3.392"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.29312" iyz="0" izz="0.29312"/>
    </inertial>
    <visual>
      <origin xyz="0.14 0 0" rpy="0 1.5708 0"/>
      <geometry><cylinder radius="0.02" length="0.28"/></geometry>
    </visual>
  </link>
  <joint name="joint3" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0.28 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.2832" upper="6.2832" effort="100.0" velocity="20.0"/>
  </joint>
  <link name="link3">
    <inertial>
      <origin xyz="0.128 0 0" rpy="0 0 0"/>
      <mass value="3.392"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.29312" iyz="0" izz="0.29312"/>
    </inertial>
    <visual>
      <origin xyz="0.14 0 0" rpy="0 1.5708 0"/>
      <geometry><cylinder radius="0.02" length="0.28"/></geometry>
    </visual>
  </link>
  <joint name="joint4" type="revolute">
    <parent link="link3"/>
    <child link="link4"/>
    <origin xyz="0.28 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.2832" upper="6.2832" effort="100.0" velocity="20.0"/>
  </joint>
  <link name="link4">
    <inertial>
      <origin xyz="0.1025 0 0" rpy="0 0 0"/>
      <mass value="1.92"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.011017" iyz="0" izz="0.011017"/>
    </inertial>
    <visual>
      <origin xyz="0.125 0 0" rpy="0 1.5708 0"/>
      <geometry><cylinder radius="0.02" length="0.25"/></geometry>
    </visual>
  </link>
  <joint name="ee_joint" type="fixed">
    <parent link="link4"/>
    <child link="ee"/>
    <origin xyz="0.25 0 0" rpy="0 0 0"/>
  </joint>
  <!-- End-effector frame at the tip of link 4 (massless). -->
  <link name="ee">
    <inertial>
      <origin xyz="0 0 0"/>
      <mass value="0.0"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
  </link>
</robot>
