# tf2_msgs/msg/TFMessage only, for environments without ROS's tf2_msgs (the PyPI wheels
# have none): what the simulator node publishes on /tf and /tf_static. Built into
# .venv by scripts/setup.sh only when `import tf2_msgs` fails; a ROS install has the
# real package (COLCON_IGNORE keeps colcon from building this one).
cmake_minimum_required(VERSION 3.8)
project(tf2_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(geometry_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/TFMessage.msg"
  DEPENDENCIES geometry_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
