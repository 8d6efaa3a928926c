<?xml version="1.0"?>
<!-- Test robot: 3 joints (revolute, prismatic, revolute), not the BIRM; made-up masses. -->
<robot name="arm3">
  <link name="base"/>
  <joint name="turret" type="revolute">
    <parent link="base"/>
    <child link="link1"/>
    <origin xyz="0 0 0.1"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.0" upper="3.0" effort="100" velocity="1.0"/>
  </joint>
  <link name="link1">
    <inertial>
      <origin xyz="0 0 0.15"/>
      <mass value="4.0"/>
      <inertia ixx="0.031" ixy="0" ixz="0" iyy="0.031" iyz="0" izz="0.002"/>
    </inertial>
  </link>
  <joint name="lift" type="prismatic">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0 0 0.3"/>
    <axis xyz="0 0 1"/>
    <limit lower="0.0" upper="0.5" effort="100" velocity="0.2"/>
  </joint>
  <link name="link2">
    <inertial>
      <origin xyz="0 0 0.2"/>
      <mass value="2.0"/>
      <inertia ixx="0.027666666666666673" ixy="0" ixz="0" iyy="0.027666666666666673" iyz="0" izz="0.002"/>
    </inertial>
  </link>
  <joint name="wrist" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0 0 0.4"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.0" upper="2.0" effort="100" velocity="1.5"/>
  </joint>
  <link name="link3">
    <inertial>
      <origin xyz="0 0 0.075"/>
      <mass value="0.5"/>
      <inertia ixx="0.0019375" ixy="0" ixz="0" iyy="0.0019375" iyz="0" izz="0.002"/>
    </inertial>
  </link>
  <joint name="ee_fixed" type="fixed">
    <parent link="link3"/>
    <child link="ee"/>
    <origin xyz="0 0 0.15"/>
  </joint>
  <link name="ee"/>
</robot>
