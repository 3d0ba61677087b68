cmake_minimum_required(VERSION 3.8)
project(erm_planner_msgs)

if(CMAKE_COMPILER_IS_GNUCXX OR CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  add_compile_options(-Wall -Wextra -Wpedantic)
endif()

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(std_msgs REQUIRED)
find_package(action_msgs REQUIRED)
find_package(unique_identifier_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/TerrainUncertainty.msg"
  "msg/TerrainProfile.msg"
  "msg/PlanRequest.msg"
  "msg/PlannedTrajectory.msg"
  "msg/ReplayReport.msg"
  "msg/FeedbackGains.msg"
  "msg/ContactForceTrajectory.msg"
  "srv/PlanTrajectory.srv"
  "action/PlanTrajectory.action"
  DEPENDENCIES builtin_interfaces std_msgs action_msgs unique_identifier_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
