<?xml version="1.0"?>
<!-- The paper's crank (section 4): a rod turning about a fixed vertical axis at its base,
     its handle at the rod's end. Written for the nominal geometry (radius 0.15 m, the
     paper's; inertia 0.001 kg m²), which a world given no radius or inertia takes from
     here; the simulator sets the run's radius and inertia (crank.radius, crank.inertia)
     into the marked values before it loads it. -->
<robot name="crank">
  <link name="crank_base">
    <inertial><origin xyz="0 0 0"/><mass value="0"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial>
  </link>
  <joint name="crank_joint" type="continuous">
    <parent link="crank_base"/><child link="crank_link"/>
    <origin xyz="0 0 0"/><axis xyz="0 0 1"/>
  </joint>
  <link name="crank_link">
    <!-- mass: environment.yaml's; ixx = iyy = izz: crank.inertia -->
    <inertial><origin xyz="0 0 0"/><mass value="0.1"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/>
    </inertial>
    <!-- the rod, drawn from the axis to the handle: origin at radius / 2, length radius -->
    <visual><origin xyz="0.075 0 0" rpy="0 1.5708 0"/>
      <geometry><cylinder radius="0.01" length="0.15"/></geometry></visual>
  </link>
  <joint name="crank_handle_joint" type="fixed">
    <!-- the handle at the crank radius -->
    <parent link="crank_link"/><child link="crank_handle"/><origin xyz="0.15 0 0"/>
  </joint>
  <link name="crank_handle">
    <inertial><origin xyz="0 0 0"/><mass value="0"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial>
  </link>
</robot>
