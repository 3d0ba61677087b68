<?xml version="1.0"?>
<!-- The contact-driven cart of config/cart.yaml (erm_planner/robots/cart.py) as a URDF:
     a 1 kg cart on a horizontal track 1.5 m above the terrain (prismatic joint x) carrying
     a double pendulum of two 1 kg, 1 m links (revolute joints theta1, theta2 about -y, so
     an angle is counterclockwise in the x-z plane, from the downward vertical). -->
<robot name="cart">
  <link name="world"/>  <!-- no inertia: the world -->
  <joint name="x" type="prismatic">
    <parent link="world"/>
    <child link="cart"/>
    <origin xyz="0 0 1.5" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <!-- lower == upper: no position limit (see docs/robots.md) -->
    <limit lower="0" upper="0" effort="0" velocity="100"/>
  </joint>
  <link name="cart">
    <inertial>
      <origin xyz="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
  </link>
  <joint name="theta1" type="continuous">
    <parent link="cart"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit effort="2500" velocity="100"/>
  </joint>
  <link name="link1">
    <inertial>
      <origin xyz="0 0 -0.5"/>
      <mass value="1.0"/>
      <inertia ixx="0.0833333333333333" ixy="0" ixz="0" iyy="0.0833333333333333" iyz="0" izz="0"/>
    </inertial>
  </link>
  <joint name="theta2" type="continuous">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0 0 -1" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit effort="2500" velocity="100"/>
  </joint>
  <link name="link2">
    <inertial>
      <origin xyz="0 0 -0.5"/>
      <mass value="1.0"/>
      <inertia ixx="0.0833333333333333" ixy="0" ixz="0" iyy="0.0833333333333333" iyz="0" izz="0"/>
    </inertial>
  </link>
</robot>
