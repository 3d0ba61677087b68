<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>erm_planner</name>
  <version>0.1.0</version>
  <description>
    Contact-implicit trajectory planning under terrain uncertainty
    (reference, expected-residual-minimization and worst-case methods) for
    simple contact models (block, cart, hopper), with ROS 2 planner and
    simulator nodes and MCAP replay logs.
  </description>
  <maintainer email="erm_planner@example.com">erm_planner maintainers</maintainer>
  <license>Apache-2.0</license>

  <!-- every package the code imports (checked by test/test_package.py) -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>erm_planner_msgs</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <!-- rosdep keys of pip packages (ros/rosdistro rosdep/python.yaml): casadi (IPOPT NLP
       solver); mcap-ros2-support (MCAP replay logs; it installs mcap, imported too) -->
  <exec_depend>casadi-pip</exec_depend>
  <exec_depend>mcap-ros2-support</exec_depend>
  <!-- the simulator's live /tf and /tf_static; the ROS 2 wheels on PyPI have no tf2_msgs,
       so scripts/setup.sh builds its TFMessage (scripts/tf2_msgs/) into .venv there -->
  <exec_depend>tf2_msgs</exec_depend>
  <!-- pip-only dependencies (no rosdep key exists; pins in requirements.txt; the pip
       line of docs/colcon.md installs them):
         dask==2026.8.0, distributed==2026.8.0   (erm-plan study on a Dask cluster)
         foxglove-sdk==0.30.3   (the simulator's optional live view, live_view:=true)
         adam-robotics[casadi]==0.5.0   (robots from URDF, docs/robots.md) -->

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-rosbags-pip</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
