"""Both nodes of erm_planner with their parameter files (for colcon / ROS 2 installs).

    ros2 launch erm_planner erm_planner.launch.py
    ros2 launch erm_planner erm_planner.launch.py \\
        simulator_params:=/path/my_simulator.yaml output_dir:=/tmp/erm_out

Arguments: ``planner_params`` / ``simulator_params`` (default: the installed
``share/erm_planner/config/planner.yaml`` and ``simulator.yaml``), ``output_dir``
(the simulator's MCAP directory, default ``out``) and ``controller`` (the simulator's
replay controller: open-loop, tvlqr or both). Not needed for ``make demo`` /
``make test``, which start the nodes from the venv without ROS's launch package
(docs/colcon.md).
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

PACKAGE = "erm_planner"
PLANNER_EXECUTABLE = "planner_node"
SIMULATOR_EXECUTABLE = "simulator_node"
PLANNER_PARAMS = "planner.yaml"
SIMULATOR_PARAMS = "simulator.yaml"


def generate_launch_description():
    config = os.path.join(get_package_share_directory(PACKAGE), "config")
    planner_params = LaunchConfiguration("planner_params")
    simulator_params = LaunchConfiguration("simulator_params")
    return LaunchDescription([
        DeclareLaunchArgument("planner_params",
                              default_value=os.path.join(config, PLANNER_PARAMS),
                              description="parameter file of the planner node"),
        DeclareLaunchArgument("simulator_params",
                              default_value=os.path.join(config, SIMULATOR_PARAMS),
                              description="parameter file of the simulator node"),
        DeclareLaunchArgument("output_dir", default_value="out",
                              description="directory of the simulator's MCAP recordings"),
        DeclareLaunchArgument("controller", default_value="open-loop",
                              description="replay controller: open-loop, tvlqr or both"),
        Node(package=PACKAGE, executable=PLANNER_EXECUTABLE, name="erm_planner",
             parameters=[planner_params], output="screen"),
        Node(package=PACKAGE, executable=SIMULATOR_EXECUTABLE, name="erm_simulator",
             parameters=[simulator_params,
                         {"output_dir": LaunchConfiguration("output_dir"),
                          "controller": LaunchConfiguration("controller")}],
             output="screen"),
    ])
