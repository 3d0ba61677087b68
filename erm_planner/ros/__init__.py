"""The ROS 2 layer: nodes, message adapters, QoS, MCAP. Everything here needs rclpy.

Nodes (thin: they wire ROS channels to the library and to the service)
  * :mod:`.planner_node` (``erm_planner``): topic, service and action in front of the
    ROS-free request broker, :mod:`erm_planner.service.broker` (queue, BUSY,
    duplicates, cancel, exactly-once answers) and its solver worker,
    :mod:`erm_planner.service.solver_worker`.
  * :mod:`.simulator_node` (``erm_simulator``): replays plans and records them with
    :mod:`.replay` (the replay engine over messages) and :mod:`.mcap_io`.

Adapters and profiles
  * :mod:`.conversions`: messages <-> library types, ``OUTCOME_ERROR_CODES`` (the one
    Outcome -> PlannedTrajectory error code table), YAML -> message (what
    ``ros2 topic pub`` does).
  * :mod:`.qos`: every QoS profile of the nodes, the client and the tests.
  * :mod:`.mcap_io`: ROS 2 MCAP files (rosbag2 conventions) written and read.

Node-side support (ROS code used by the nodes and the command line)
  * :mod:`.params`: parameter declaration with descriptors and ranges, defaults from
    ``config/<node>.yaml``.
  * :mod:`.launch`: start / stop the nodes as processes (what ``ros2 launch`` would do).
  * :mod:`.client` (``PlanClient``, ``RosSession``) and :mod:`.commands` (the
    ``erm-plan request`` / ``replay-mcap`` / ``demo`` sub-commands).
  * :mod:`.visualization`: marker frames for Foxglove's 3D panel.

Test support is not here: it is in ``test/support/ros_harness.py``.
"""
