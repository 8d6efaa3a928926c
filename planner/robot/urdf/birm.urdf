<?xml version="1.0"?>
<!--
  BIRM: 5-DOF bridge inspection robot manipulator of Zhang et al., "Kinetic-energy-optimal and
  Safety-guaranteed Trajectory Planning for Bridge Inspection Robot Manipulator".

  Source of each number:
  * Kinematics: Table I of the paper (PoE screw axes, L1..L5 = 0.614, 2.4585, 0.173, 4.03, 4.52885 m).
    Every joint frame is placed on its screw axis and is parallel to the base frame at q = 0, so the
    URDF at q = 0 reproduces the PoE home configuration exactly (tests/planner/test_model.py proves
    FK and J equal the PoE product to 1e-10).
      joint1: revolute about z through the base origin.              v = (0, 0, 0)
      joint2: revolute about x through (0, L2, L1).                  v = (0, L1, -L2)
      joint3: prismatic along -z (positive q3 lowers the mast).      v = (0, 0, -1)
      joint4: revolute about x through (0, L2+L3, L1-L4).            v = (0, L1-L4, -L2-L3)
      joint5: revolute about x through (0, L2+L3-L5, L1-L4+0.327).  v = (0, L1-L4+0.327, -L2-L3+L5)
  * Masses and inertia tensors: Table II of the paper, used as given (entries of the inertia matrix
    about the centre of mass; the table's signs are kept as matrix entries).
  * ASSUMPTION (paper silent): each link's inertia frame is parallel to its joint frame (and so to
    the base frame at q = 0).
  * ASSUMPTION (paper silent): centres of mass at the geometric middle of each link's structure
    (link1: base to joint2; link2: at joint2, the carriage; link3: middle of the mast, joint2 to
    joint4; link4: middle of the boom, joint4 to joint5; link5: on the joint5 axis).
  * ASSUMPTION (paper silent): the end effector "ee" (the detection platform's reference point) is
    0.3 m above the joint5 axis at q = 0: M = (0, L2+L3-L5, L1-L4+0.327+0.3).
  * ASSUMPTION (paper silent): joint position and velocity limits below. Acceleration limits are in
    the scenario (planner/world/scenarios/*.toml), not in the URDF, because URDF has no field for them.
  * ASSUMPTION: <collision> cylinders are read by the planner as capsules (segment along the
    cylinder's local z, same radius, hemispherical caps); spheres as spheres. They are the robot
    geometry the collision constraints measure distances from.
  effort limits are placeholders (URDF requires the attribute; the planner does not use them).
-->
<robot name="birm">
  <link name="base_link"/>

  <link name="link1">
    <inertial>
      <origin xyz="0 1.22925 0.307" rpy="0 0 0"/>
      <mass value="59.65"/>
      <inertia ixx="72.9794" iyy="73.7094" izz="1.9668" ixy="-0.1382" ixz="-2.6269" iyz="2.3639"/>
    </inertial>
    <collision name="turret">
      <origin xyz="0 1.22925 0.614" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.15" length="2.4585"/></geometry>
    </collision>
  </link>

  <link name="link2">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="30.30"/>
      <inertia ixx="34.0063" iyy="1.0416" izz="34.6787" ixy="0.1824" ixz="-0.0048" iyz="0.0621"/>
    </inertial>
  </link>

  <link name="link3">
    <inertial>
      <origin xyz="0 0.0865 -2.015" rpy="0 0 0"/>
      <mass value="23.62"/>
      <inertia ixx="52.9395" iyy="0.4909" izz="53.2322" ixy="0.5128" ixz="-0.0301" iyz="-0.6393"/>
    </inertial>
    <collision name="mast">
      <origin xyz="0 0.0865 -2.015" rpy="0.0429017 0 0"/>
      <geometry><cylinder radius="0.12" length="4.033712"/></geometry>
    </collision>
  </link>

  <link name="link4">
    <inertial>
      <origin xyz="0 -2.264425 0.1635" rpy="0 0 0"/>
      <mass value="6.28"/>
      <inertia ixx="16.6706" iyy="16.6349" izz="0.0833" ixy="0.0001" ixz="-0.0018" iyz="-0.4930"/>
    </inertial>
    <collision name="boom">
      <origin xyz="0 -2.264425 0.1635" rpy="1.4987177 0 0"/>
      <geometry><cylinder radius="0.08" length="4.540640"/></geometry>
    </collision>
  </link>

  <link name="link5">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.75"/>
      <inertia ixx="0.000768" iyy="0.002554" izz="0.0023" ixy="-0.000017" ixz="0.00005" iyz="0"/>
    </inertial>
    <collision name="platform">
      <origin xyz="0 0 0.3" rpy="0 0 0"/>
      <geometry><sphere radius="0.1"/></geometry>
    </collision>
  </link>

  <link name="ee"/>

  <joint name="joint1" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.5707963267948966" upper="1.5707963267948966" velocity="0.2" effort="2000"/>
  </joint>

  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0 2.4585 0.614" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.5235987755982988" upper="1.3962634015954636" velocity="0.2" effort="2000"/>
  </joint>

  <joint name="joint3" type="prismatic">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 -1"/>
    <limit lower="-1.5" upper="1.5" velocity="0.2" effort="2000"/>
  </joint>

  <joint name="joint4" type="revolute">
    <parent link="link3"/>
    <child link="link4"/>
    <origin xyz="0 0.173 -4.03" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-2.0943951023931953" upper="2.0943951023931953" velocity="0.3" effort="1000"/>
  </joint>

  <joint name="joint5" type="revolute">
    <parent link="link4"/>
    <child link="link5"/>
    <origin xyz="0 -4.52885 0.327" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-3.141592653589793" upper="3.141592653589793" velocity="0.6" effort="200"/>
  </joint>

  <joint name="ee_joint" type="fixed">
    <parent link="link5"/>
    <child link="ee"/>
    <origin xyz="0 0 0.3" rpy="0 0 0"/>
  </joint>
</robot>
