<?xml version="1.0"?>
<!-- A planar two-link leg on a vertical slider: a 2 kg hip body that moves only up and
     down (the description's planar base with the single coordinate z), a 0.5 kg, 0.5 m
     thigh and shank, a point foot at the end of the shank. Exists only as this URDF
     (no hand-derived model): config/robots/leg.yaml, docs/robots.md. -->
<robot name="leg">
  <link name="hip">
    <inertial>
      <origin xyz="0 0 0"/>
      <mass value="2.0"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/>
    </inertial>
    <visual><geometry><box size="0.2 0.1 0.1"/></geometry></visual>
  </link>
  <joint name="hip_pitch" type="revolute">
    <parent link="hip"/>
    <child link="thigh"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-1.5" upper="1.5" effort="60" velocity="20"/>
  </joint>
  <link name="thigh">
    <inertial>
      <origin xyz="0 0 -0.25"/>
      <mass value="0.5"/>
      <inertia ixx="0.0104166666666667" ixy="0" ixz="0" iyy="0.0104166666666667" iyz="0" izz="0.0001"/>
    </inertial>
  </link>
  <joint name="knee_pitch" type="revolute">
    <parent link="thigh"/>
    <child link="shank"/>
    <origin xyz="0 0 -0.5" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-2.5" upper="0.0" effort="60" velocity="20"/>
  </joint>
  <link name="shank">
    <inertial>
      <origin xyz="0 0 -0.25"/>
      <mass value="0.5"/>
      <inertia ixx="0.0104166666666667" ixy="0" ixz="0" iyy="0.0104166666666667" iyz="0" izz="0.0001"/>
    </inertial>
  </link>
  <joint name="foot_fixed" type="fixed">
    <parent link="shank"/>
    <child link="foot"/>
    <origin xyz="0 0 -0.5" rpy="0 0 0"/>
  </joint>
  <link name="foot"/>
</robot>
