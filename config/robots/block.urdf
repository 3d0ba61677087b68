<?xml version="1.0"?>
<!-- The sliding block of config/block.yaml (erm_planner/robots/block.py) as a URDF:
     a 1 kg, 1 m cube; its planar base (x, z, no pitch) is given in block.yaml. -->
<robot name="block">
  <link name="block">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="0.1666666667" ixy="0" ixz="0" iyy="0.1666666667" iyz="0" izz="0.1666666667"/>
    </inertial>
    <visual><geometry><box size="1 1 1"/></geometry></visual>
  </link>
</robot>
