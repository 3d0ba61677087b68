<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>erm_planner_msgs</name>
  <version>0.1.0</version>
  <description>
    Messages, services and actions of erm_planner: planning requests for
    contact-implicit trajectory optimization under terrain uncertainty
    (reference / ERM / worst-case), planned trajectories and replay reports.
  </description>
  <maintainer email="erm_planner@example.com">erm_planner maintainers</maintainer>
  <license>Apache-2.0</license>

  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>

  <depend>builtin_interfaces</depend>
  <depend>std_msgs</depend>
  <!-- Needed by rosidl for the generated action types (goal id, goal status). -->
  <depend>action_msgs</depend>
  <depend>unique_identifier_msgs</depend>

  <exec_depend>rosidl_default_runtime</exec_depend>

  <member_of_group>rosidl_interface_packages</member_of_group>

  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>
