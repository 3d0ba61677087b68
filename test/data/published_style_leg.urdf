<?xml version="1.0"?>
<!-- The two-link leg of config/robots/leg.urdf written the way published URDFs are:
     joints and inertials without <origin> (the spec's identity), mesh geometry behind
     package:// URIs that do not exist on this machine, a continuous hip, a hip pitch
     axis of +y (the leg's is -y, so its hip angle has the other sign), an abduction joint
     about x (locked at 0 by the description), massless links without <inertial>,
     <transmission>, <gazebo> and simulator tags. Used by test/robots/test_urdf.py. -->
<robot name="published_style_leg" xmlns:xacro="http://www.ros.org/wiki/xacro">
  <material name="grey"><color rgba="0.8 0.8 0.8 1.0"/></material>
  <link name="hip">
    <inertial>
      <mass value="2.0"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/>
    </inertial>
    <visual>
      <geometry><mesh filename="package://missing_description/meshes/hip.stl" scale="0.001 0.001 0.001"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <geometry><mesh filename="package://missing_description/meshes/hip_collision.stl"/></geometry>
    </collision>
    <contact><lateral_friction value="1.0"/></contact>
  </link>
  <joint name="hip_abduction" type="revolute">
    <parent link="hip"/>
    <child link="hip_abduction_link"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.5" upper="0.5" effort="30" velocity="10"/>
    <dynamics damping="0.1" friction="0.0"/>
  </joint>
  <link name="hip_abduction_link">
    <visual><geometry><mesh filename="package://missing_description/meshes/shoulder.dae"/></geometry></visual>
  </link>
  <joint name="hip_pitch" type="continuous">
    <parent link="hip_abduction_link"/>
    <child link="thigh"/>
    <axis xyz="0 1 0"/>
  </joint>
  <link name="thigh">
    <inertial>
      <origin xyz="0 0 -0.25"/>
      <mass value="0.5"/>
      <inertia ixx="0.0104166666666667" ixy="0" ixz="0" iyy="0.0104166666666667" iyz="0" izz="0.0001"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.25"/>
      <geometry><mesh filename="package://missing_description/meshes/thigh.obj"/></geometry>
    </visual>
  </link>
  <joint name="knee_pitch" type="revolute">
    <parent link="thigh"/>
    <child link="shank"/>
    <origin xyz="0 0 -0.5"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-2.5" upper="0.0" effort="60" velocity="20"/>
    <safety_controller soft_lower_limit="-2.4" soft_upper_limit="-0.1" k_position="10" k_velocity="1"/>
  </joint>
  <link name="shank">
    <inertial>
      <origin xyz="0 0 -0.25"/>
      <mass value="0.5"/>
      <inertia ixx="0.0104166666666667" ixy="0" ixz="0" iyy="0.0104166666666667" iyz="0" izz="0.0001"/>
    </inertial>
    <collision>
      <origin xyz="0 0 -0.25" rpy="0 0 0"/>
      <geometry><cylinder radius="0.02" length="0.5"/></geometry>
    </collision>
  </link>
  <joint name="foot_fixed" type="fixed">
    <parent link="shank"/>
    <child link="foot"/>
    <origin xyz="0 0 -0.5"/>
  </joint>
  <link name="foot">
    <collision><geometry><sphere radius="0.02"/></geometry></collision>
  </link>
  <transmission name="knee_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="knee_pitch"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface></joint>
    <actuator name="knee_motor"><mechanicalReduction>9</mechanicalReduction></actuator>
  </transmission>
  <gazebo reference="foot"><mu1>1.0</mu1><mu2>1.0</mu2></gazebo>
</robot>
