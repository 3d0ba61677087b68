"""What the planner node publishes, taken as the standard ROS 2 tools take it: the
plans' JointTrajectory as the stock Jazzy joint_trajectory_controller would (its QoS,
its acceptance rules: conversions.joint_trajectory_problems) and the gains as a
controller of those joints reads them. Through the real node (in-process, DDS)."""
import time

import numpy as np
import pytest
from erm_planner.message_yaml import message_from_yaml
from erm_planner_msgs.msg import FeedbackGains, PlanRequest
from erm_planner_msgs.srv import PlanTrajectory as PlanTrajectoryService
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_system_default
from trajectory_msgs.msg import JointTrajectory

from erm_planner.planner import Planner
from erm_planner.ros import conversions as conv
from erm_planner.tools.client import wait_future, wait_until
from erm_planner.ros.planner_node import PlannerNode
from erm_planner.ros.qos import DEFAULT_SERVICE_QOS, KEEP_ALL_LATCHED, LATCHED
from support.ros_harness import Inbox

TIMEOUT = 120.0
BLOCK_TOPIC = "/erm_planner/block/joint_trajectory"
# what the stock controller takes for one command interface, and the usual combination
CONTROLLERS = [["position"], ["velocity"], ["effort"], ["position", "velocity"]]


def _plan(harness, request_id: str):
    service = harness.client.create_client(PlanTrajectoryService, "/erm_planner/plan",
                                           qos_profile=DEFAULT_SERVICE_QOS)
    assert service.wait_for_service(timeout_sec=30.0)
    request = message_from_yaml(
        PlanRequest, f"{{request_id: {request_id}, model: block, method: reference}}")
    future = service.call_async(PlanTrajectoryService.Request(request=request))
    assert wait_future(future, TIMEOUT), "no answer"
    answer = future.result().result
    assert answer.error_code == 0, answer.error_msg
    return answer


def test_published_joint_trajectory_is_what_the_stock_controller_accepts(harness):
    node = harness.add(PlannerNode(context=harness.context, planner=Planner(),
                                   parameter_overrides=[Parameter("solver_isolation",
                                                                  value="thread")]))
    # the controller's own subscription: ~/joint_trajectory, rclcpp::SystemDefaultsQoS
    controller = Inbox(harness.client, JointTrajectory, BLOCK_TOPIC, qos_profile_system_default)
    gains_inbox = Inbox(harness.client, FeedbackGains, "/erm_planner/feedback_gains", LATCHED)
    answer = _plan(harness, "jt-default")
    jt = controller.wait_for(lambda m: len(m.points) == answer.num_knots, TIMEOUT)
    assert jt is not None, f"no JointTrajectory on {BLOCK_TOPIC}"
    now = node.get_clock().now().nanoseconds
    for interfaces in CONTROLLERS:
        assert conv.joint_trajectory_problems(jt, ["x"], command_interfaces=interfaces,
                                              now_ns=now) == [], interfaces
    assert conv.stamp_to_ns(jt.header.stamp) == 0            # start on receipt
    assert list(jt.points[-1].velocities) == [0.0]           # ends at rest, exactly
    assert all(len(p.effort) == 0 for p in jt.points)
    plan = conv.result_from_trajectory(answer)
    np.testing.assert_allclose([p.positions[0] for p in jt.points], plan.q[:, 0], atol=1e-12)
    np.testing.assert_allclose([p.velocities[0] for p in jt.points[:-1]], plan.v[:-1, 0],
                               atol=1e-12)

    # the gains: one row per joint of the JointTrajectory, columns the whole state
    gains = gains_inbox.wait_for(lambda m: m.request_id == "jt-default", TIMEOUT)
    assert gains is not None
    assert list(gains.control_names) == list(jt.joint_names)
    assert list(gains.state_names) == ["x", "z", "x_dot", "z_dot"]

    # a controller that starts now is sent no plan answered before it (volatile)
    late = Inbox(harness.client, JointTrajectory, BLOCK_TOPIC, KEEP_ALL_LATCHED)
    assert wait_until(lambda: harness.client.count_publishers(BLOCK_TOPIC) >= 1, 30.0)
    deadline = time.monotonic() + 2.0
    while time.monotonic() < deadline and not late.messages:
        time.sleep(0.05)
    assert late.messages == [], "an old plan was replayed to a controller that joined late"

    # every field, and a chosen start time: for an effort controller, in the future
    result = node.set_parameters([
        Parameter("joint_trajectory_interfaces", value=["position", "velocity",
                                                        "acceleration", "effort"]),
        Parameter("joint_trajectory_start_delay", value=2.5)])
    assert all(r.successful for r in result)
    answer = _plan(harness, "jt-effort")
    jt = controller.wait_for(lambda m: conv.stamp_to_ns(m.header.stamp) != 0, TIMEOUT)
    assert jt is not None
    start = conv.stamp_to_ns(answer.header.stamp) + 2_500_000_000    # answer time + delay
    assert conv.stamp_to_ns(jt.header.stamp) == start
    assert list(jt.points[-1].accelerations) == [0.0]
    now = node.get_clock().now().nanoseconds
    assert conv.joint_trajectory_problems(jt, ["x"], command_interfaces=["effort"],
                                          now_ns=now) == []
    assert any("effort" in p for p in conv.joint_trajectory_problems(
        jt, ["x"], command_interfaces=["position"], now_ns=now))
    # a bad field list is refused, naming the parameter
    result = node.set_parameters([Parameter("joint_trajectory_interfaces",
                                            value=["velocity"])])
    assert not result[0].successful and "joint_trajectory_interfaces" in result[0].reason


def _thread_planner(harness, **overrides):
    params = [Parameter("solver_isolation", value="thread")]
    params += [Parameter(k, value=v) for k, v in overrides.items()]
    return harness.add(PlannerNode(context=harness.context, planner=Planner(),
                                   parameter_overrides=params))


def test_action_feedback_is_throttled_to_the_configured_period(harness):
    """One feedback per IPOPT iteration was ~30 Hz; by default at most one per 0.1 s
    (feedback_min_period), the first iteration of each relaxation stage always."""
    from erm_planner.tools.client import PlanClient

    node = _thread_planner(harness)
    period = node.get_parameter("feedback_min_period").value
    assert period == pytest.approx(0.1)
    feedback = []
    request = message_from_yaml(
        PlanRequest, "{request_id: throttled, model: block, method: reference}")
    answer = PlanClient(harness.client).request(request, via="action", timeout=TIMEOUT,
                                                on_feedback=feedback.append)
    assert answer.error_code == 0, answer.error_msg
    assert wait_until(lambda: len(feedback) >= 1, 10.0)
    assert len(feedback) < answer.iterations
    for a, b in zip(feedback, feedback[1:]):
        if b.iteration > 0 and b.relaxation_stage == a.relaxation_stage:
            assert b.elapsed_time - a.elapsed_time >= period - 1e-3, (a, b)


def test_erm_plan_request_takes_stamp_now_as_ros2_topic_pub_does(harness, capsys, tmp_path):
    """`header: {stamp: now}` is the current time (ros2 topic pub's expansion); the
    answer echoes it. Through the real node and the erm-plan command line."""
    import json

    from erm_planner import cli

    _thread_planner(harness)
    before = time.time_ns()
    status = cli.main(["request", "--via", "service", "--timeout", str(TIMEOUT), "--yaml",
                       "{request_id: stamped, model: block, knots: 11, header: {stamp: now}}",
                       "--output", str(tmp_path / "answer.json")])
    after = time.time_ns()
    out = capsys.readouterr().out
    assert status == 0, out
    assert "stamped: success" in out                  # success reads as success
    echoed = json.loads((tmp_path / "answer.json").read_text())["request"]["header"]["stamp"]
    assert before <= echoed["sec"] * 10 ** 9 + echoed["nanosec"] <= after
    msg = message_from_yaml(PlanRequest, "{header: auto}")
    assert before <= conv.stamp_to_ns(msg.header.stamp) <= time.time_ns()
    stamped = message_from_yaml(PlanRequest, "{header: {stamp: now, frame_id: map}}")
    assert before <= conv.stamp_to_ns(stamped.header.stamp) <= time.time_ns()
    assert stamped.header.frame_id == "map"
    with pytest.raises(ValueError, match="header.stamp"):
        message_from_yaml(PlanRequest, "{header: {stamp: later}}")


def test_simulator_publishes_its_replays_live_for_rviz_and_foxglove(harness, tmp_path):
    """While it replays, the simulator node publishes each lane's joint states, the
    markers (one namespace per lane), /tf (each lane's robot base) and /tf_static
    latched, which a viewer that starts after the replay still receives; the Foxglove
    WebSocket view is up from the node's start, before any plan."""
    import json

    from erm_planner_msgs.msg import PlannedTrajectory, ReplayReport
    from sensor_msgs.msg import JointState
    from tf2_msgs.msg import TFMessage
    from visualization_msgs.msg import MarkerArray

    from erm_planner.ros.qos import PLAN_QOS, STREAM_QOS, TF_STATIC_QOS
    from erm_planner.ros.simulator_node import SimulatorNode
    from support.ws_client import WsClient

    request = message_from_yaml(
        PlanRequest, "{request_id: live-topics, model: block, knots: 21}")
    plan = conv.trajectory_from_result(Planner().plan(conv.request_from_msg(request)),
                                       request)
    assert plan.error_code == 0
    node = harness.add(SimulatorNode(context=harness.context, parameter_overrides=[
        Parameter("frictions", value="0.4,0.6"), Parameter("output_dir", value=str(tmp_path)),
        Parameter("live_view", value=True), Parameter("live_view_port", value=0),
        Parameter("live_view_rate", value=0.0)]))
    ws = WsClient("127.0.0.1", node.live.port)       # before any plan
    try:
        info = ws.until(lambda op, p: op == 1 and json.loads(p)["op"] == "serverInfo")
        assert info is not None
    finally:
        ws.close()

    joint_states = Inbox(harness.client, JointState, "/erm_simulator/replay_01/joint_states",
                         STREAM_QOS)
    markers = Inbox(harness.client, MarkerArray, "/erm_simulator/markers", STREAM_QOS)
    tf = Inbox(harness.client, TFMessage, "/tf", STREAM_QOS)
    reports = Inbox(harness.client, ReplayReport, "/erm_simulator/replay", LATCHED)
    assert wait_until(node.live_topics.wanted, 30.0)
    pub = harness.client.create_publisher(PlannedTrajectory, "/erm_planner/trajectory",
                                          PLAN_QOS)
    pub.publish(plan)
    assert len(reports.wait_count(lambda r: r.request_id == "live-topics", 2, TIMEOUT)) == 2

    js = joint_states.wait_for(lambda m: True, 30.0)
    assert js is not None and list(js.name) == ["x", "z"] and js.header.frame_id == "replay_01"
    frame = markers.wait_for(lambda m: True, 30.0)
    assert frame is not None
    keys = [(m.ns, m.id) for m in frame.markers]
    assert len(set(keys)) == len(keys)
    assert {m.header.frame_id for m in frame.markers} == {"plan", "replay_00", "replay_01"}
    bases = tf.wait_for(lambda m: m.transforms[0].child_frame_id == "replay_01/base", 30.0)
    assert bases is not None and bases.transforms[0].header.frame_id == "replay_01"
    stamped = {conv.stamp_to_ns(m.header.stamp): m for m in joint_states.messages}
    t = bases.transforms[0]
    if conv.stamp_to_ns(t.header.stamp) in stamped:      # the block's base point is (x, z)
        q = stamped[conv.stamp_to_ns(t.header.stamp)].position
        assert (t.transform.translation.x, t.transform.translation.z) == \
            pytest.approx((q[0], q[1]), abs=1e-12)

    # a viewer that starts now still places the lanes (latched, as tf2's static broadcaster)
    late = Inbox(harness.client, TFMessage, "/tf_static", TF_STATIC_QOS)
    static = late.wait_for(lambda m: True, 30.0)
    assert static is not None
    assert {t.child_frame_id for t in static.transforms} == {"plan", "replay_00", "replay_01"}
    assert {t.header.frame_id for t in static.transforms} == {"world"}
