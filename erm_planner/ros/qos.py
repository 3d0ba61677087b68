"""Every QoS profile of the ROS layer, in one place.

The nodes, the client (``erm-plan request``, ``PlanClient``), the MCAP recordings
(``offered_qos_profiles``) and the tests take their profiles from here, so a publisher
and its subscribers cannot drift apart.

Planner node
  * ``GOAL_QOS`` (``~/goal``, subscription): reliable KEEP_ALL, so a burst of goals waits
    in DDS (back-pressure on the publisher) and each gets its answer (BUSY or a plan).
  * ``SERVICE_QOS`` (``~/plan`` and the action's goal / cancel / result services): keeps
    1000 requests (the rmw default, 10, drops requests of a larger burst).
  * ``ACTION_FEEDBACK_QOS`` / ``ACTION_STATUS_QOS``: the action's feedback and status
    topics (rclpy's defaults), on the server and in the clients.
  * :func:`latched_qos` (``~/trajectory``, ``~/contact_forces``, ``~/feedback_gains``):
    reliable + transient-local with the node's ``trajectory_history_depth``.
  * ``JOINT_TRAJECTORY_QOS`` (``~/<robot>/joint_trajectory``): reliable + volatile, as
    the joint_trajectory_controller subscribes (rclcpp's SystemDefaultsQoS): a
    controller is sent the plans answered while it listens, never an old one.
  * ``DEFAULT_SERVICE_QOS`` (``~/status`` of both nodes and every client of a service or
    action that needs no deep queue): the rmw default for services.

Clients and subscribers
  * ``LATCHED`` (subscriptions to latched topics: answers, replay reports).
  * ``REQUEST_QOS`` (a client's ``~/goal`` publisher); ``SERVICE_QOS`` for a client
    that sends a burst of service calls.
  * ``KEEP_ALL_VOLATILE`` / ``KEEP_ALL_LATCHED``: queues that never drop, for counting
    every message of a burst (the robustness tests).

Simulator node and its recordings
  * ``PLAN_QOS`` (its subscription to the planner's ``~/trajectory``, and that channel in
    the MCAP file), ``REPORT_QOS`` (``~/replay``), ``STREAM_QOS`` (joint states,
    wrenches, markers, the request), ``TF_STATIC_QOS`` (``/tf_static``).
"""

from __future__ import annotations

from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy,
                       qos_profile_action_status_default, qos_profile_services_default)


def _reliable(depth: int | None, durability: DurabilityPolicy) -> QoSProfile:
    if depth is None:
        return QoSProfile(history=HistoryPolicy.KEEP_ALL,
                          reliability=ReliabilityPolicy.RELIABLE, durability=durability)
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE, durability=durability)


def latched_qos(depth: int) -> QoSProfile:
    """Reliable + transient-local, keeping the last ``depth`` messages for late joiners."""
    return _reliable(int(depth), DurabilityPolicy.TRANSIENT_LOCAL)


# ---------------------------------------------------------------- planner node
GOAL_QOS = _reliable(None, DurabilityPolicy.VOLATILE)
SERVICE_QOS = _reliable(1000, DurabilityPolicy.VOLATILE)
DEFAULT_SERVICE_QOS = qos_profile_services_default
# ~/plan_trajectory's feedback and status topics (server and clients): rclpy's defaults.
ACTION_FEEDBACK_QOS = QoSProfile(depth=10)
ACTION_STATUS_QOS = qos_profile_action_status_default
DEFAULT_TRAJECTORY_HISTORY_DEPTH = 10
JOINT_TRAJECTORY_QOS = _reliable(10, DurabilityPolicy.VOLATILE)

# ---------------------------------------------------------------- clients
LATCHED = latched_qos(100)
REQUEST_QOS = _reliable(10, DurabilityPolicy.VOLATILE)
KEEP_ALL_VOLATILE = _reliable(None, DurabilityPolicy.VOLATILE)
KEEP_ALL_LATCHED = _reliable(None, DurabilityPolicy.TRANSIENT_LOCAL)

# ---------------------------------------------------------------- simulator + MCAP
PLAN_QOS = latched_qos(10)
REPORT_QOS = latched_qos(100)
STREAM_QOS = _reliable(10, DurabilityPolicy.VOLATILE)
TF_STATIC_QOS = latched_qos(1)
