"""The plan library through the planner node (real DDS, its solver worker process):
the worker keeps the library across requests, every answer names its start, a
``start: cold`` request equals a planner without a library, and a library directory
outlives the node.
"""
import json

import numpy as np
import pytest
from erm_planner.message_yaml import message_from_yaml
from erm_planner_msgs.action import PlanTrajectory as PlanTrajectoryAction
from erm_planner_msgs.msg import PlannedTrajectory, PlanRequest
from rclpy.action import ActionClient
from rclpy.exceptions import InvalidParameterValueException

from erm_planner.library import PlanLibrary
from erm_planner.planner import Planner
from erm_planner.ros import conversions as conv
from erm_planner.tools.client import wait_future
from support.ros_harness import PlannerCalls, add_planner

NEAR = "{request_id: %s, model: block, knots: 41, goal_state: [%s, 0.5, 0.0, 0.0]%s}"


def test_the_worker_keeps_its_library_and_every_answer_names_its_start(harness, tmp_path):
    add_planner(harness, plan_library_dir=str(tmp_path))
    calls = PlannerCalls(harness)
    first = calls.call(NEAR % ("first", 5.0, ""))
    assert first.error_code == PlannedTrajectory.NONE, first.error_msg
    assert first.start_source == "cold" and np.isnan(first.start_distance)
    assert "no library plan" in first.start_note
    near = calls.call(NEAR % ("near", 4.6, ""))
    assert near.error_code == PlannedTrajectory.NONE, near.error_msg
    assert near.start_source == "library" and near.start_entry
    assert near.start_distance == pytest.approx(0.4)
    # the entries are the worker's, in the directory
    assert (tmp_path / f"{near.start_entry}.json").exists()
    worker = calls.status()["worker"]
    assert worker["cache"]["library"]["entries"] == 2
    # a cold request answers what a planner without a library answers
    cold = calls.call(NEAR % ("cold", 4.6, ", start: cold"))
    alone = Planner().plan(conv.request_from_msg(message_from_yaml(
        PlanRequest, NEAR % ("alone", 4.6, ""))))
    assert cold.start_source == "cold" and cold.iterations == alone.iterations
    np.testing.assert_allclose(conv.trajectory_arrays(cold)["q"], alone.q, atol=1e-12)
    # the action result carries the start too
    action = ActionClient(harness.client, PlanTrajectoryAction, "/erm_planner/plan_trajectory")
    assert action.wait_for_server(timeout_sec=30.0)
    goal = PlanTrajectoryAction.Goal(request=message_from_yaml(
        PlanRequest, NEAR % ("by-action", 4.8, "")))
    sent = action.send_goal_async(goal)
    assert wait_future(sent, 60.0)
    result = sent.result().get_result_async()
    assert wait_future(result, 120.0)
    answer = result.result().result.result
    assert answer.error_code == PlannedTrajectory.NONE and answer.start_source == "library"
    # the directory outlives the node: a library opened on it finds the plans
    library = PlanLibrary(tmp_path)
    assert len(library) >= 3
    doc = json.loads((tmp_path / f"{near.start_entry}.json").read_text())
    assert doc["plan"]["start"]["source"] == "cold"


def test_the_node_solves_each_request_from_its_library_candidates(harness):
    """plan_library_candidates K: the worker's library solves a request from its K nearest
    plans and answers the cheapest; K < 1 is refused at start-up, naming it."""
    with pytest.raises(InvalidParameterValueException, match="plan_library_candidates"):
        add_planner(harness, plan_library_candidates=0)
    add_planner(harness, plan_library_candidates=2)
    calls = PlannerCalls(harness)
    for x in (5.0, 4.0):
        assert calls.call(NEAR % (f"seed-{x:g}", x, "")).error_code == PlannedTrajectory.NONE
    between = calls.call(NEAR % ("between", 4.6, ""))
    assert between.error_code == PlannedTrajectory.NONE, between.error_msg
    assert between.start_source == "library"
    assert "cheapest of 2 library starts" in between.start_note
    assert calls.status()["worker"]["cache"]["library"]["candidates"] == 2


def test_an_unknown_start_is_answered_invalid_naming_the_field(harness):
    add_planner(harness)
    calls = PlannerCalls(harness)
    answer = calls.call(NEAR % ("bad-start", 5.0, ", start: warmest"))
    assert answer.error_code == PlannedTrajectory.INVALID_REQUEST
    assert answer.error_msg.startswith("start:") or "start:" in answer.error_msg
    assert calls.call(NEAR % ("after", 5.0, "")).error_code == PlannedTrajectory.NONE
