<?xml version="1.0"?>
<!-- Test robot: a 7-joint revolute arm, not the BIRM; made-up masses. -->
<robot name="arm7">
  <link name="base"/>
  <joint name="a1" type="revolute">
    <parent link="base"/>
    <child link="link1"/>
    <origin xyz="0 0 0.1"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9" upper="2.9" effort="100" velocity="1.2"/>
  </joint>
  <link name="link1">
    <inertial>
      <origin xyz="0 0 0.15"/>
      <mass value="3.0"/>
      <inertia ixx="0.023499999999999997" ixy="0" ixz="0" iyy="0.023499999999999997" iyz="0" izz="0.002"/>
    </inertial>
  </link>
  <joint name="a2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0 0 0.3"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.9" upper="2.9" effort="100" velocity="1.2"/>
  </joint>
  <link name="link2">
    <inertial>
      <origin xyz="0 0 0.13999999999999999"/>
      <mass value="2.65"/>
      <inertia ixx="0.01831333333333333" ixy="0" ixz="0" iyy="0.01831333333333333" iyz="0" izz="0.002"/>
    </inertial>
  </link>
  <joint name="a3" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0 0 0.27999999999999997"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9" upper="2.9" effort="100" velocity="1.2"/>
  </joint>
  <link name="link3">
    <inertial>
      <origin xyz="0 0 0.13"/>
      <mass value="2.3"/>
      <inertia ixx="0.013956666666666666" ixy="0" ixz="0" iyy="0.013956666666666666" iyz="0" izz="0.002"/>
    </inertial>
  </link>
  <joint name="a4" type="revolute">
    <parent link="link3"/>
    <child link="link4"/>
    <origin xyz="0 0 0.26"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.9" upper="2.9" effort="100" velocity="1.2"/>
  </joint>
  <link name="link4">
    <inertial>
      <origin xyz="0 0 0.12"/>
      <mass value="1.9500000000000002"/>
      <inertia ixx="0.010360000000000001" ixy="0" ixz="0" iyy="0.010360000000000001" iyz="0" izz="0.002"/>
    </inertial>
  </link>
  <joint name="a5" type="revolute">
    <parent link="link4"/>
    <child link="link5"/>
    <origin xyz="0 0 0.24"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9" upper="2.9" effort="100" velocity="1.2"/>
  </joint>
  <link name="link5">
    <inertial>
      <origin xyz="0 0 0.10999999999999999"/>
      <mass value="1.6"/>
      <inertia ixx="0.007453333333333332" ixy="0" ixz="0" iyy="0.007453333333333332" iyz="0" izz="0.002"/>
    </inertial>
  </link>
  <joint name="a6" type="revolute">
    <parent link="link5"/>
    <child link="link6"/>
    <origin xyz="0 0 0.21999999999999997"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.9" upper="2.9" effort="100" velocity="1.2"/>
  </joint>
  <link name="link6">
    <inertial>
      <origin xyz="0 0 0.09999999999999999"/>
      <mass value="1.25"/>
      <inertia ixx="0.005166666666666666" ixy="0" ixz="0" iyy="0.005166666666666666" iyz="0" izz="0.002"/>
    </inertial>
  </link>
  <joint name="a7" type="revolute">
    <parent link="link6"/>
    <child link="link7"/>
    <origin xyz="0 0 0.19999999999999998"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9" upper="2.9" effort="100" velocity="1.2"/>
  </joint>
  <link name="link7">
    <inertial>
      <origin xyz="0 0 0.09"/>
      <mass value="0.9000000000000004"/>
      <inertia ixx="0.0034300000000000008" ixy="0" ixz="0" iyy="0.0034300000000000008" iyz="0" izz="0.002"/>
    </inertial>
  </link>
  <joint name="ee_fixed" type="fixed">
    <parent link="link7"/>
    <child link="ee"/>
    <origin xyz="0 0 0.18"/>
  </joint>
  <link name="ee"/>
</robot>
