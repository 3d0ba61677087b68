"""Bad input: the corpus of hostile requests (test/data/
hostile_requests.yaml) sent to the planner node through its ~/goal topic, its ~/plan
service and its ~/plan_trajectory action.

Every case gets exactly one PlannedTrajectory with the case's error code and an
error_msg naming the field; a refused request carries no trajectory and an oversized
one is not echoed back at full size; the valid-but-infeasible case gets the solver's
failure code; and after the whole corpus the node answers a valid request with the
library's own plan. Each test has its own context, node and worker process.
"""
import json
from pathlib import Path

import numpy as np
import pytest
from action_msgs.msg import GoalStatus
from erm_planner.message_yaml import message_from_yaml
from erm_planner_msgs.action import PlanTrajectory as PlanTrajectoryAction
from erm_planner_msgs.msg import PlannedTrajectory, PlanRequest
from erm_planner_msgs.srv import PlanTrajectory as PlanTrajectoryService
from std_srvs.srv import Trigger

from erm_planner.planner import Planner
from erm_planner.result import PlanResult
from erm_planner.ros import conversions as conv
from erm_planner.tools.client import PlanClient, wait_future, wait_until
from erm_planner.ros.planner_node import PlannerNode
from erm_planner.ros.qos import DEFAULT_SERVICE_QOS, KEEP_ALL_VOLATILE, SERVICE_QOS
from support.figures import record_figures
from support.ros_harness import AnswerLog, load_request_corpus

CORPUS_FILE = Path(__file__).resolve().parents[1] / "data" / "hostile_requests.yaml"
CORPUS = load_request_corpus(CORPUS_FILE)
VALID_YAML = "{request_id: %s, model: block, method: reference, knots: 21}"
# A solve that runs for many seconds (it is canceled once the duplicate is answered).
INFLIGHT_YAML = ("{request_id: %s, model: block, method: erm, knots: 101, "
                 "contact_handling: erm-friction, "
                 "terrain: {friction_mean: 0.5, friction_sigma: 0.1}}")
TIMEOUT = 60.0


def code(name: str) -> int:
    return getattr(PlannedTrajectory, name)


def test_the_corpus_is_large_and_covers_every_kind_of_bad_input():
    names = {c["name"] for c in CORPUS}
    assert len(CORPUS) >= 30
    for needed in ("unknown-model", "unknown-method", "negative-friction-sigma",
                   "absurd-height-sigma", "negative-friction-mean", "initial-state-too-short",
                   "one-knot", "a-million-knots", "negative-duration", "huge-duration",
                   "unreachable-goal", "empty-request-id", "duplicate-request-id",
                   "oversized-initial-state", "zero-means-default"):
        assert needed in names, needed
    # NaN and both infinities in every float field of the message
    floats = ["duration", "erm_weight", "max_solve_time", "terrain-height_mean",
              "terrain-height_sigma", "terrain-friction_mean", "terrain-friction_sigma",
              "initial_state", "goal_state", "worst_case_frictions"]
    for field in floats:
        for label in ("nan", "inf", "minus-inf"):
            assert f"{label}-{field}" in names


def build(case: dict, via: str, harness) -> PlanRequest:
    msg = message_from_yaml(PlanRequest, case["request"])
    if "request_id" in case:
        msg.request_id = case["request_id"]
    else:
        msg.request_id = f"{via}-{case['name']}" + case.get("request_id_suffix", "")
    msg.header.stamp = harness.client.get_clock().now().to_msg()
    return msg


class Channels:
    """Sends one request on one channel and returns its answer (and action status)."""

    def __init__(self, harness):
        self.client = PlanClient(harness.client)
        self.answers = AnswerLog(harness.client)
        self.goal_pub = harness.client.create_publisher(PlanRequest, "/erm_planner/goal",
                                                        KEEP_ALL_VOLATILE)
        self.service = harness.client.create_client(PlanTrajectoryService, "/erm_planner/plan",
                                                    qos_profile=SERVICE_QOS)
        self.status = harness.client.create_client(Trigger, "/erm_planner/status",
                                                   qos_profile=DEFAULT_SERVICE_QOS)
        node = harness.client
        assert self.service.wait_for_service(timeout_sec=30.0)
        assert self.client.action.wait_for_server(timeout_sec=30.0)
        assert self.status.wait_for_service(timeout_sec=30.0)
        assert wait_until(lambda: self.goal_pub.get_subscription_count() > 0
                          and node.count_publishers("/erm_planner/trajectory") > 0, 30.0)

    def send(self, via: str, msg: PlanRequest):
        if via == "topic":
            self.goal_pub.publish(msg)
            answer = self.answers.wait_stamp(msg.header.stamp, TIMEOUT,
                                             request_id=conv.answer_id(msg.request_id)
                                             or None)
            assert answer is not None, f"no answer on ~/trajectory to {msg.request_id[:80]!r}"
            return answer, None
        if via == "service":
            future = self.service.call_async(PlanTrajectoryService.Request(request=msg))
            assert wait_future(future, TIMEOUT), "no service answer"
            return future.result().result, None
        future = self.client.action.send_goal_async(PlanTrajectoryAction.Goal(request=msg))
        assert wait_future(future, TIMEOUT), "no goal response"
        handle = future.result()
        assert handle.accepted
        result = handle.get_result_async()
        assert wait_future(result, TIMEOUT), "no action result"
        return result.result().result.result, result.result().status

    def node_status(self) -> dict:
        future = self.status.call_async(Trigger.Request())
        assert wait_future(future, 30.0)
        return json.loads(future.result().message)


def check(case: dict, msg: PlanRequest, answer: PlannedTrajectory, status, via: str):
    name = case["name"]
    expected = code(case["code"])
    got = conv.error_code_name(answer.error_code)
    assert answer.error_code == expected, (via, name, got, answer.error_msg[:300])
    if case["field"]:
        assert case["field"] in answer.error_msg, (via, name, answer.error_msg[:300])
    if msg.request_id:
        # the id in full, or (an oversized id, refused) its bounded form
        assert answer.request_id == conv.answer_id(msg.request_id), (via, name)
        assert len(answer.request_id) <= conv.MAX_ID_CHARS
    else:   # an empty id: the node assigned one, and the answer carries it
        assert answer.request_id.startswith("req-"), (via, name, answer.request_id)
        assert answer.request.request_id == answer.request_id
    # an answer never echoes an oversized request back
    assert len(answer.request.initial_state) <= conv.MAX_REQUEST_VALUES
    assert len(answer.request.worst_case_frictions) <= conv.MAX_REQUEST_VALUES
    assert len(answer.error_msg) < 2000
    if expected == PlannedTrajectory.NONE:
        assert answer.num_knots == (msg.knots or 101)
        assert np.all(np.isfinite(answer.q)) and np.all(np.isfinite(answer.u))
    elif expected in (PlannedTrajectory.INFEASIBLE, PlannedTrajectory.SOLVER_FAILED,
                      PlannedTrajectory.MAX_ITERATIONS):
        assert answer.solver_status and answer.solver_status != "Solve_Succeeded"
    else:                            # refused before any solve: no trajectory
        assert answer.num_knots == 0 and len(answer.q) == 0, (via, name)
    if status is not None:
        wanted = (GoalStatus.STATUS_SUCCEEDED if expected == PlannedTrajectory.NONE
                  else GoalStatus.STATUS_ABORTED)
        assert status == wanted, (via, name, status)


@pytest.mark.parametrize("via", ["topic", "service", "action"])
def test_every_hostile_request_gets_its_error_code(harness, via):
    harness.add(PlannerNode(context=harness.context))
    ch = Channels(harness)

    # The duplicate: a request with the id of one being solved.
    feedback = []
    inflight_id = f"{via}-inflight"
    inflight = ch.client.send_goal(message_from_yaml(PlanRequest,
                                                          INFLIGHT_YAML % inflight_id),
                                   on_feedback=feedback.append, timeout=30.0)
    assert wait_until(lambda: len(feedback) > 0, TIMEOUT), "the in-flight solve did not start"
    sent = 0
    for case in [c for c in CORPUS if c.get("inflight_duplicate")]:
        msg = build(case, via, harness)
        msg.request_id = inflight_id
        answer, status = ch.send(via, msg)
        sent += 1
        check(case, msg, answer, status, via)
    ch.client.cancel(inflight)
    future = inflight.get_result_async()
    assert wait_future(future, TIMEOUT)
    assert future.result().result.result.error_code == PlannedTrajectory.CANCELED

    answered = {}
    for case in [c for c in CORPUS if not c.get("inflight_duplicate")]:
        msg = build(case, via, harness)
        answer, status = ch.send(via, msg)
        sent += 1
        check(case, msg, answer, status, via)
        answered[answer.request_id] = case["name"]

    # every answer went out on ~/trajectory exactly once too
    assert not ch.answers.wait_ids(answered, 30.0)
    for request_id in answered:
        assert ch.answers.count(request_id) == 1, request_id

    # ... and the node still serves a valid request, with the library's own plan
    msg = message_from_yaml(PlanRequest, VALID_YAML % f"{via}-valid-after-corpus")
    msg.start = "cold"        # as a planner without a plan library answers it
    answer, _ = ch.send(via, msg)
    expected = Planner().plan(conv.request_from_msg(msg))
    assert answer.error_code == PlannedTrajectory.NONE, answer.error_msg
    arrays = conv.trajectory_arrays(answer)
    for name in PlanResult.ARRAYS:
        np.testing.assert_allclose(arrays[name], getattr(expected, name), rtol=1e-9,
                                   atol=1e-9, err_msg=name)

    state = ch.node_status()
    # nothing lost inside the node: every request it received was answered once
    assert state["received"] == state["answered"] == sent + 2, state
    assert state["worker"]["crashes"] == 0 and state["worker"]["kills"] == 0
    record_figures(f"input_{via}", cases=len(CORPUS), requests_sent=sent + 2,
                   answered=state["answered"],
                   codes=dict(sorted(state["answers_by_code"].items())))
