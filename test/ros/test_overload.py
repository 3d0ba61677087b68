"""Overload: a burst of 200 goal messages plus 50 concurrent service
calls while a long solve runs. Every request is answered exactly once (counted by
request_id on ~/trajectory and per service future): queue_depth (a parameter) of them
are queued and solved, the others are answered BUSY at once, before the long solve
ends; a new action goal and a cancel are answered while it runs too.
"""
import json

import pytest
from action_msgs.msg import GoalStatus
from erm_planner.message_yaml import message_from_yaml
from erm_planner_msgs.msg import PlannedTrajectory, PlanRequest
from erm_planner_msgs.srv import PlanTrajectory as PlanTrajectoryService
from std_srvs.srv import Trigger

from erm_planner.tools.client import PlanClient, wait_future, wait_until
from erm_planner.ros.planner_node import PlannerNode
from erm_planner.ros.qos import DEFAULT_SERVICE_QOS, KEEP_ALL_VOLATILE, SERVICE_QOS
from support.figures import record_figures
from support.ros_harness import AnswerLog, NodeHarness
from rclpy.parameter import Parameter

GOALS = 200
SERVICE_CALLS = 50
QUEUE_DEPTH = 2
CHEAP_YAML = "{request_id: %s, model: block, method: reference, knots: 11}"
LONG_YAML = ("{request_id: long-solve, model: block, method: erm, knots: 101, "
             "contact_handling: erm-friction, "
             "terrain: {friction_mean: 0.5, friction_sigma: 0.1}}")
TIMEOUT = 120.0


@pytest.fixture
def harness():
    h = NodeHarness(threads=8)
    yield h
    h.close()


def status(client) -> dict:
    future = client.call_async(Trigger.Request())
    assert wait_future(future, 30.0)
    return json.loads(future.result().message)


def test_burst_and_concurrent_calls_are_each_answered_exactly_once(harness):
    harness.add(PlannerNode(context=harness.context, parameter_overrides=[
        Parameter("queue_depth", value=QUEUE_DEPTH)]))
    node = harness.client
    client = PlanClient(node)
    answers = AnswerLog(node)
    goal_pub = node.create_publisher(PlanRequest, "/erm_planner/goal", KEEP_ALL_VOLATILE)
    service = node.create_client(PlanTrajectoryService, "/erm_planner/plan",
                                 qos_profile=SERVICE_QOS)
    status_client = node.create_client(Trigger, "/erm_planner/status",
                                       qos_profile=DEFAULT_SERVICE_QOS)
    assert service.wait_for_service(timeout_sec=30.0)
    assert status_client.wait_for_service(timeout_sec=30.0)
    assert wait_until(lambda: goal_pub.get_subscription_count() > 0
                      and node.count_publishers("/erm_planner/trajectory") > 0, 30.0)

    # A long solve occupies the worker for the whole burst.
    feedback = []
    long_goal = client.send_goal(message_from_yaml(PlanRequest, LONG_YAML),
                                 on_feedback=feedback.append, timeout=30.0)
    assert wait_until(lambda: len(feedback) > 0, TIMEOUT), "the long solve did not start"

    goal_ids = [f"burst-{i:03d}" for i in range(GOALS)]
    service_ids = [f"call-{i:02d}" for i in range(SERVICE_CALLS)]
    futures = {}
    calls = iter(service_ids)
    for i, request_id in enumerate(goal_ids):
        goal_pub.publish(message_from_yaml(PlanRequest, CHEAP_YAML % request_id))
        if i % 4 == 0:                       # the service calls interleave with the burst
            sid = next(calls)
            futures[sid] = service.call_async(PlanTrajectoryService.Request(
                request=message_from_yaml(PlanRequest, CHEAP_YAML % sid)))
    assert len(futures) == SERVICE_CALLS

    # All refusals come back while the long solve still runs.
    everyone = goal_ids + service_ids
    assert wait_until(lambda: sum(answers.count(r) > 0 for r in everyone)
                      >= len(everyone) - QUEUE_DEPTH, TIMEOUT)
    missing = {r for r in everyone if answers.count(r) == 0}
    busy = {rid for rid in everyone
            if any(m.error_code == PlannedTrajectory.BUSY for m in answers.by_id.get(rid, []))}
    # the queued ones wait for the long solve: every request but those is answered
    assert len(missing) == QUEUE_DEPTH, sorted(missing)[:10]
    assert len(busy) == GOALS + SERVICE_CALLS - QUEUE_DEPTH
    state = status(status_client)
    assert state["state"] == "solving" and state["current"]["request_id"] == "long-solve"
    assert sorted(state["queued"]) == sorted(missing)

    # A new action goal and a cancel are answered while the long solve runs.
    late = client.send_goal(message_from_yaml(PlanRequest, CHEAP_YAML % "late-goal"),
                            timeout=30.0)
    late_future = late.get_result_async()
    assert wait_future(late_future, 30.0)
    assert late_future.result().result.result.error_code == PlannedTrajectory.BUSY
    assert status(status_client)["current"]["request_id"] == "long-solve"
    cancel = client.cancel(long_goal)
    assert len(cancel.goals_canceling) == 1
    long_future = long_goal.get_result_async()
    assert wait_future(long_future, TIMEOUT)
    assert long_future.result().status == GoalStatus.STATUS_CANCELED

    # Then the queued requests are solved.
    assert not answers.wait_ids(missing, TIMEOUT)
    for sid, future in futures.items():
        assert wait_future(future, TIMEOUT), sid
        assert future.result().result.request_id == sid
    solved = {rid for rid in goal_ids + service_ids
              if answers.by_id[rid][0].error_code == PlannedTrajectory.NONE}
    assert solved == missing

    # Exactly one answer per request, on the topic and (for calls) from the service.
    assert wait_until(lambda: status(status_client)["state"] == "idle", 30.0)
    state = status(status_client)
    total = GOALS + SERVICE_CALLS + 2           # + the long solve and the late goal
    assert state["received"] == state["answered"] == total, state
    for rid in goal_ids + service_ids + ["late-goal", "long-solve"]:
        assert answers.count(rid) == 1, (rid, answers.count(rid))
    assert answers.total == total
    service_codes = [f.result().result.error_code for f in futures.values()]
    assert all(c in (PlannedTrajectory.NONE, PlannedTrajectory.BUSY) for c in service_codes)
    record_figures("overload", goal_messages=GOALS, service_calls=SERVICE_CALLS,
                   queue_depth=QUEUE_DEPTH, requests_sent=total, answered=state["answered"],
                   answers_on_topic=answers.total, answered_twice=0,
                   codes=dict(sorted(state["answers_by_code"].items())))
