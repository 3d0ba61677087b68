"""The planner node in-process: topic, service and action, bad input, BUSY, cancel.

Each test has its own rclpy Context and executor (NodeHarness) on this run's
ROS_DOMAIN_ID; waits are on futures, conditions and graph counts with timeouts.
The block reference problem (about 1 s) is the workhorse; the block ERM problem
with sigma 0.1 (tens of seconds) is the slow solve that gets canceled.
"""
import json
import threading

import numpy as np
import pytest
from action_msgs.msg import GoalStatus
from erm_planner.message_yaml import message_from_yaml
from erm_planner_msgs.msg import PlannedTrajectory, PlanRequest
from erm_planner_msgs.srv import PlanTrajectory as PlanTrajectoryService
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

from erm_planner.planner import Planner
from erm_planner.result import PlanResult
from erm_planner.ros import conversions as conv
from erm_planner.tools.client import PlanClient, wait_future, wait_until
from erm_planner.ros.planner_node import PlannerNode
from erm_planner.ros.qos import DEFAULT_SERVICE_QOS, JOINT_TRAJECTORY_QOS, LATCHED
from support.ros_harness import Inbox

REFERENCE_YAML = "{request_id: block-reference, model: block, method: reference}"
# Slow on purpose (tens of seconds; 201 knots for a margin should the solver get faster):
# it runs until the test cancels it.
SLOW_YAML = ("{request_id: %s, model: block, method: erm, knots: 201, "
             "contact_handling: erm-friction, "
             "terrain: {friction_mean: 0.5, friction_sigma: 0.1}}")
TIMEOUT = 120.0


@pytest.fixture(scope="module")
def shared_planner():
    """One Planner for the module's nodes: its solver cache spares rebuilding the NLPs."""
    return Planner()


@pytest.fixture(scope="module")
def library_reference() -> PlanResult:
    """The library's own answer to REFERENCE_YAML (a Planner of its own)."""
    msg = message_from_yaml(PlanRequest, REFERENCE_YAML)
    return Planner().plan(conv.request_from_msg(msg))


def make_planner(harness, planner, **overrides) -> PlannerNode:
    params = [Parameter(k, value=v) for k, v in overrides.items()]
    return harness.add(PlannerNode(context=harness.context, planner=planner,
                                   parameter_overrides=params))


def assert_equals_library(msg: PlannedTrajectory, result: PlanResult):
    assert msg.error_code == PlannedTrajectory.NONE, msg.error_msg
    assert msg.request_id == result.request_id or result.request_id == ""
    assert msg.solver_status == result.solver_status
    assert msg.iterations == result.iterations
    arrays = conv.trajectory_arrays(msg)
    for name in PlanResult.ARRAYS:
        np.testing.assert_allclose(arrays[name], getattr(result, name), rtol=1e-9, atol=1e-9,
                                   err_msg=name)
    assert msg.cost == pytest.approx(result.cost, rel=1e-9)
    assert msg.coordinate_names == result.coordinate_names
    assert msg.force_units == result.force_units       # self-describing: the units travel


def call(client, request, timeout=TIMEOUT):
    future = client.call_async(request)
    assert wait_future(future, timeout), "no service answer"
    return future.result()


def test_readme_request_on_goal_topic_equals_library(harness, shared_planner,
                                                     library_reference):
    node = make_planner(harness, shared_planner)
    client = PlanClient(harness.client)
    joints = Inbox(harness.client, JointTrajectory, "/erm_planner/block/joint_trajectory",
                   JOINT_TRAJECTORY_QOS)
    from erm_planner_msgs.msg import ContactForceTrajectory, FeedbackGains
    gains_inbox = Inbox(harness.client, FeedbackGains, "/erm_planner/feedback_gains", LATCHED)
    forces_inbox = Inbox(harness.client, ContactForceTrajectory, "/erm_planner/contact_forces",
                         LATCHED)
    request = message_from_yaml(PlanRequest, REFERENCE_YAML)
    answer = client.request(request, via="topic", timeout=TIMEOUT)
    assert_equals_library(answer, library_reference)
    assert answer.request.knots == 101 and answer.request.contact_handling == "strict"
    assert answer.request.header.stamp == request.header.stamp

    jt = joints.wait_for(lambda m: len(m.points) == 101, TIMEOUT)
    # the actuated joint only (the block's z is not driven): what ros2_control accepts
    assert jt is not None and jt.joint_names == ["x"]
    assert conv.joint_trajectory_problems(jt, ["x"]) == []
    np.testing.assert_allclose([p.positions for p in jt.points], library_reference.q[:, :1],
                               atol=1e-9)
    np.testing.assert_allclose([p.velocities[0] for p in jt.points[:-1]],
                               library_reference.v[:-1, 0], atol=1e-9)
    gains = gains_inbox.wait_for(lambda m: m.request_id == "block-reference", TIMEOUT)
    assert gains is not None and (gains.num_intervals, gains.control_dim,
                                  gains.state_dim) == (100, 1, 4)
    # computed in the solver worker: the TVLQR of the plan the node answered, which a
    # replay rebuilds from the planner's resolved request the answer carries
    from erm_planner.request import ResolvedRequest
    from erm_planner.simulation.tracking import tvlqr
    carried = ResolvedRequest.from_json(answer.resolved_request_json)
    assert carried.plan == library_reference.request.plan
    replayed = conv.result_from_trajectory(answer)
    assert replayed.request == carried
    expected = tvlqr(replayed, shared_planner.model("block"))
    np.testing.assert_allclose(conv.gains_from_msg(gains), expected.K, rtol=1e-9, atol=1e-12)
    forces = forces_inbox.wait_for(lambda m: m.request_id == "block-reference", TIMEOUT)
    assert forces is not None and len(forces.normal_force) == 100

    # A subscriber that starts after the answer still gets it (transient_local).
    late = Inbox(harness.client, PlannedTrajectory, "/erm_planner/trajectory", LATCHED)
    assert late.wait_for(lambda m: m.request_id == "block-reference", 30.0) is not None
    assert node.solver_builds >= 1


def test_the_answer_does_not_wait_for_the_feedback_gains(harness, shared_planner,
                                                        library_reference, monkeypatch):
    """With the solver's TVLQR held (the real one, run once the test lets it; the node
    solves on a thread here, so the hold reaches it), the plan is answered by the service
    and on ~/trajectory all the same; let go, ~/feedback_gains carries that plan's gains,
    stamped with the answer's stamp."""
    from erm_planner.simulation import tracking

    held, release = threading.Event(), threading.Event()
    real_tvlqr = tracking.tvlqr

    def held_tvlqr(*args, **kwargs):
        held.set()
        release.wait(TIMEOUT)
        return real_tvlqr(*args, **kwargs)

    monkeypatch.setattr(tracking, "tvlqr", held_tvlqr)
    make_planner(harness, shared_planner, solver_isolation="thread")
    from erm_planner_msgs.msg import FeedbackGains
    gains_inbox = Inbox(harness.client, FeedbackGains, "/erm_planner/feedback_gains", LATCHED)
    answers = Inbox(harness.client, PlannedTrajectory, "/erm_planner/trajectory", LATCHED)
    joints = Inbox(harness.client, JointTrajectory, "/erm_planner/block/joint_trajectory",
                   JOINT_TRAJECTORY_QOS)
    service = harness.client.create_client(PlanTrajectoryService, "/erm_planner/plan",
                                           qos_profile=DEFAULT_SERVICE_QOS)
    assert service.wait_for_service(timeout_sec=30.0)
    request = message_from_yaml(PlanRequest, REFERENCE_YAML)
    try:
        future = service.call_async(PlanTrajectoryService.Request(request=request))
        assert wait_future(future, TIMEOUT / 2), "the answer waited for the feedback gains"
        answer = future.result().result
        assert_equals_library(answer, library_reference)
        assert answers.wait_for(lambda m: m.request_id == "block-reference", TIMEOUT)
        jt = joints.wait_for(lambda m: len(m.points) == 101, TIMEOUT)
        assert jt is not None and conv.stamp_to_ns(jt.header.stamp) == 0   # on receipt
        assert wait_until(held.is_set, TIMEOUT)     # the gains are being computed, held
        assert gains_inbox.messages == []
    finally:
        release.set()
    gains = gains_inbox.wait_for(lambda m: m.request_id == "block-reference", TIMEOUT)
    assert gains is not None and gains.header.stamp == answer.header.stamp
    expected = real_tvlqr(conv.result_from_trajectory(answer), shared_planner.model("block"))
    np.testing.assert_allclose(conv.gains_from_msg(gains), expected.K, rtol=1e-9, atol=1e-12)


def test_service_answers_bad_input_then_a_valid_request(harness, shared_planner,
                                                        library_reference):
    make_planner(harness, shared_planner)
    service = harness.client.create_client(PlanTrajectoryService, "/erm_planner/plan",
                                           qos_profile=DEFAULT_SERVICE_QOS)
    assert service.wait_for_service(timeout_sec=30.0)
    trajectories = Inbox(harness.client, PlannedTrajectory, "/erm_planner/trajectory", LATCHED)
    cases = [
        ("{request_id: bad-model, model: blok}", PlannedTrajectory.UNKNOWN_MODEL, "model"),
        ("{request_id: bad-method, model: block, method: robust}",
         PlannedTrajectory.UNKNOWN_METHOD, "method"),
        ("{request_id: nan-duration, model: block, duration: .nan}",
         PlannedTrajectory.INVALID_HORIZON, "duration"),
        ("{request_id: nan-state, model: block, initial_state: [0, .nan, 0, 0]}",
         PlannedTrajectory.INVALID_STATE, "initial_state"),
        ("{request_id: short-state, model: block, goal_state: [5, 0.5]}",
         PlannedTrajectory.INVALID_STATE, "goal_state"),
        ("{request_id: nan-sigma, model: block, terrain: {friction_sigma: .nan}}",
         PlannedTrajectory.INVALID_TERRAIN, "friction_sigma"),
        ("{request_id: one-knot, model: block, knots: 1}",
         PlannedTrajectory.INVALID_HORIZON, "knots"),
    ]
    for text, code, field in cases:
        msg = message_from_yaml(PlanRequest, text)
        answer = call(service, PlanTrajectoryService.Request(request=msg)).result
        assert answer.error_code == code, (text, answer.error_msg)
        assert field in answer.error_msg, (text, answer.error_msg)
        assert answer.request_id == msg.request_id and answer.num_knots == 0
    # every answer also went out on ~/trajectory
    ids = {m.request_id for m in trajectories.wait_count(
        lambda m: m.error_code != PlannedTrajectory.NONE, len(cases), 30.0)}
    assert ids == {message_from_yaml(PlanRequest, c[0]).request_id for c in cases}
    # the node still serves a valid request, with the library's answer
    msg = message_from_yaml(PlanRequest, REFERENCE_YAML)
    answer = call(service, PlanTrajectoryService.Request(request=msg)).result
    assert_equals_library(answer, library_reference)


def test_bad_input_on_the_goal_topic_is_answered_on_trajectory(harness, shared_planner):
    make_planner(harness, shared_planner)
    client = PlanClient(harness.client)
    answer = client.request(message_from_yaml(
        PlanRequest, "{request_id: topic-nan, model: block, terrain: {friction_mean: .nan}}"),
        via="topic", timeout=30.0)
    assert answer.error_code == PlannedTrajectory.INVALID_TERRAIN
    assert "friction_mean" in answer.error_msg
    answer = client.request(message_from_yaml(PlanRequest, "{model: hoper}"),
                            via="topic", timeout=30.0)
    assert answer.error_code == PlannedTrajectory.UNKNOWN_MODEL
    assert answer.request_id.startswith("client-")       # the client gave it an id


def test_action_feedback_then_the_library_result(harness, shared_planner, library_reference):
    make_planner(harness, shared_planner, feedback_min_period=0.0)   # every iteration
    client = PlanClient(harness.client)
    feedback, events = [], []

    def on_feedback(fb):
        feedback.append(fb)
        events.append("feedback")

    handle = client.send_goal(message_from_yaml(PlanRequest, REFERENCE_YAML),
                              on_feedback=on_feedback, timeout=30.0)
    future = handle.get_result_async()
    future.add_done_callback(lambda _f: events.append("result"))
    assert wait_future(future, TIMEOUT)
    assert wait_until(lambda: "result" in events, 10.0)
    assert events[0] == "feedback" and events.index("result") > 0
    assert future.result().status == GoalStatus.STATUS_SUCCEEDED
    result = future.result().result.result
    assert_equals_library(result, library_reference)
    assert len(feedback) >= 1
    assert feedback[0].relaxation_stages == 1 and feedback[0].stage_label.startswith("reference")
    iterations = [f.iteration for f in feedback]
    assert iterations == sorted(iterations) and iterations[0] == 0
    # IPOPT reports iteration 0 (the starting point) as well as each iteration
    assert abs(len(feedback) - result.iterations) <= 2


def test_cancel_busy_duplicate_and_status_while_solving(harness, shared_planner):
    node = make_planner(harness, shared_planner, queue_depth=1)
    client = PlanClient(harness.client)
    status = harness.client.create_client(Trigger, "/erm_planner/status",
                                          qos_profile=DEFAULT_SERVICE_QOS)
    first_feedback = []
    running = client.send_goal(message_from_yaml(PlanRequest, SLOW_YAML % "slow-a"),
                               on_feedback=first_feedback.append, timeout=30.0)
    assert wait_until(lambda: len(first_feedback) > 0, TIMEOUT), "no feedback from the solve"

    # While it solves: a second goal waits in the queue, a third is refused BUSY ...
    queued = client.send_goal(message_from_yaml(PlanRequest, SLOW_YAML % "slow-b"),
                              timeout=30.0)
    assert wait_until(lambda: len(node.broker.queued) == 1, 30.0)
    busy = client.request(message_from_yaml(PlanRequest, REFERENCE_YAML), via="action",
                          timeout=30.0)
    assert busy.error_code == PlannedTrajectory.BUSY and "queue" in busy.error_msg
    # ... a request with the running one's id is a duplicate ...
    dup = client.request(message_from_yaml(PlanRequest, SLOW_YAML % "slow-a"),
                         via="topic", timeout=30.0)
    assert dup.error_code == PlannedTrajectory.DUPLICATE_REQUEST and "slow-a" in dup.error_msg
    # ... and status queries are answered.
    state = json.loads(call(status, Trigger.Request(), 30.0).message)
    assert state["state"] == "solving" and state["current"]["request_id"] == "slow-a"
    assert state["queued"] == ["slow-b"]

    # Cancel the running solve once its ERM stage iterates: it ends with a canceled
    # result that carries the last iterate. (A cancel that lands while a stage's solver
    # is being built is answered at once, without a trajectory: the worker's contract.)
    assert wait_until(lambda: any(f.stage_label.startswith("erm-friction")
                                  for f in first_feedback), TIMEOUT), \
        "no feedback from the ERM stage"
    cancel = client.cancel(running)
    assert len(cancel.goals_canceling) == 1
    future = running.get_result_async()
    assert wait_future(future, 60.0), "the canceled solve did not end"
    assert future.result().status == GoalStatus.STATUS_CANCELED
    result = future.result().result.result
    assert result.error_code == PlannedTrajectory.CANCELED
    assert result.request_id == "slow-a" and result.num_knots == 201

    # Cancel the queued one too (whether or not it has started by now).
    client.cancel(queued)
    future = queued.get_result_async()
    assert wait_future(future, 60.0)
    assert future.result().result.result.error_code == PlannedTrajectory.CANCELED
    assert future.result().status == GoalStatus.STATUS_CANCELED
    assert wait_until(node.broker.idle, 30.0)


def test_parameters_are_declared_with_ranges_and_validated(harness, shared_planner):
    node = make_planner(harness, shared_planner, max_solve_time=5.0)
    assert node.get_parameter("max_solve_time").value == 5.0
    assert node.get_parameter("queue_depth").value == 4          # from config/planner.yaml
    descriptor = node.describe_parameter("max_solve_time")
    assert descriptor.floating_point_range[0].to_value == 86400.0
    client = harness.client.create_client(SetParameters, "/erm_planner/set_parameters",
                                          qos_profile=DEFAULT_SERVICE_QOS)
    assert client.wait_for_service(timeout_sec=30.0)

    def set_one(name, value):
        request = SetParameters.Request(
            parameters=[Parameter(name, value=value).to_parameter_msg()])
        return call(client, request, 30.0).results[0]

    assert not set_one("max_solve_time", -1.0).successful
    assert not set_one("queue_depth", 8).successful                # read-only
    bad_yaml = set_one("solver.extra_options", "[1, 2")
    assert not bad_yaml.successful and "solver.extra_options" in bad_yaml.reason
    assert set_one("solver.extra_options", "{mu_init: 0.1}").successful
    assert node._solver_options() == {"mu_init": 0.1}
    assert set_one("max_solve_time", 10.0).successful
    assert node.get_parameter("max_solve_time").value == 10.0


def test_destroying_the_node_twice_is_harmless(harness):
    """A session that destroys the nodes it was given after their owner did (RosSession
    of erm_planner.tools.client) must not fail on the second call."""
    node = PlannerNode(context=harness.context)
    node.destroy_node()
    node.destroy_node()
