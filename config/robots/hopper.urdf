<?xml version="1.0"?>
<!-- The footed hopper of config/hopper.yaml (erm_planner/robots/hopper.py) as a URDF:
     a 10 kg point-mass base (its planar base x, z without pitch is given in hopper.yaml),
     1 kg, 1 m thigh and shank, a 1/3 kg, 1/3 m foot whose middle is the ankle. Revolute
     joints about -y: angles counterclockwise in the x-z plane, from the downward vertical. -->
<robot name="hopper">
  <link name="base">
    <inertial>
      <origin xyz="0 0 0"/>
      <mass value="10.0"/>
      <inertia ixx="0.0" ixy="0" ixz="0" iyy="0.0" iyz="0" izz="0"/>
    </inertial>
  </link>
  <joint name="hip" type="revolute">
    <parent link="base"/>
    <child link="thigh"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-1.5707963267948966" upper="1.5707963267948966" effort="1000" velocity="100"/>
  </joint>
  <link name="thigh">
    <inertial>
      <origin xyz="0 0 -0.5"/>
      <mass value="1.0"/>
      <inertia ixx="0.08333333333333333" ixy="0" ixz="0" iyy="0.08333333333333333" iyz="0" izz="0"/>
    </inertial>
  </link>
  <joint name="knee" type="revolute">
    <parent link="thigh"/>
    <child link="shank"/>
    <origin xyz="0 0 -1" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-2.0943951023931953" upper="1.0471975511965976" effort="1000" velocity="100"/>
  </joint>
  <link name="shank">
    <inertial>
      <origin xyz="0 0 -0.5"/>
      <mass value="1.0"/>
      <inertia ixx="0.08333333333333333" ixy="0" ixz="0" iyy="0.08333333333333333" iyz="0" izz="0"/>
    </inertial>
  </link>
  <joint name="ankle" type="revolute">
    <parent link="shank"/>
    <child link="foot"/>
    <origin xyz="0 0 -1" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="0.5235987755982988" upper="2.6179938779914944" effort="1000" velocity="100"/>
  </joint>
  <link name="foot">
    <inertial>
      <origin xyz="0 0 0"/>
      <mass value="0.3333333333333333"/>
      <inertia ixx="0.0030864197530864196" ixy="0" ixz="0" iyy="0.0030864197530864196" iyz="0" izz="0"/>
    </inertial>
  </link>
</robot>
