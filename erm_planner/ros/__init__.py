"""The ROS 2 layer: nodes and message adapters. Everything here needs rclpy.

Nodes (thin: they wire ROS channels to the library and to the service)
  * :mod:`.planner_node` (``erm_planner``): topic, service and action in front of the
    ROS-free request broker, :mod:`erm_planner.service.broker` (queue, BUSY,
    duplicates, cancel, exactly-once answers) and its solver worker,
    :mod:`erm_planner.service.solver_worker`.
  * :mod:`.simulator_node` (``erm_simulator``): replays plans and records them with
    :mod:`erm_planner.replay.engine` (the replay engine over messages).

Adapters and profiles
  * :mod:`.conversions`: messages <-> library types, ``OUTCOME_ERROR_CODES`` (the one
    Outcome -> PlannedTrajectory error code table).
  * :mod:`.qos`: every QoS profile of the nodes, the client and the tests.
  * :mod:`.params`: parameter declaration with descriptors and ranges, defaults from
    ``config/<node>.yaml``.
  * :mod:`.plan_check`: the simulator's checks of a plan it is sent.
  * :mod:`.visualization`: marker frames for Foxglove's 3D panel.

Outside this package: the replay engine and live views (:mod:`erm_planner.replay`),
MCAP and rosbag2 recording (:mod:`erm_planner.recording`), YAML -> message
(:mod:`erm_planner.message_yaml`), the launcher, the client and the ``erm-plan``
sub-commands of the ROS side (:mod:`erm_planner.tools`). Test support is in
``test/support/ros_harness.py``.
"""
