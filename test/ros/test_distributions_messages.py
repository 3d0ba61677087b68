"""A distribution per uncertain quantity through the messages: a bad name answered with
the field, the names round-trip (empty: the scenario's), an oversized name refused before
it is echoed, and the simulator node's replay samples from the law its plan message names."""

import numpy as np
import pytest
from erm_planner_msgs.msg import PlannedTrajectory, PlanRequest as PlanRequestMsg

from erm_planner.message_yaml import message_from_yaml
from erm_planner.optimization.distributions import get_distribution
from erm_planner.planner import PlanRequest
from erm_planner.request import InvalidRequestError, resolve_request
from erm_planner.ros import conversions as conv


@pytest.mark.parametrize("field", ["height_distribution", "friction_distribution"])
def test_unknown_distribution_names_the_field_and_the_known_names(field):
    with pytest.raises(InvalidRequestError) as info:
        resolve_request(PlanRequest(model="block", **{field: "cauchy"}))
    assert info.value.field == field and info.value.code == "invalid_terrain"
    assert "'cauchy'" in str(info.value) and "['gaussian', 'logistic']" in str(info.value)
    # through a message: the answer names the field too
    msg = message_from_yaml(PlanRequestMsg, {"model": "block",
                                                  "terrain": {field: "cauchy"}})
    with pytest.raises(InvalidRequestError) as info:
        resolve_request(conv.request_from_msg(msg))
    answer = conv.error_from_exception(msg, info.value)
    assert answer.error_code == PlannedTrajectory.INVALID_TERRAIN and field in answer.error_msg


def test_message_round_trip_and_empty_means_the_scenarios():
    lib = PlanRequest(model="block", method="erm", friction_sigma=0.1,
                      friction_distribution="logistic")
    msg = conv.request_to_msg(lib)
    assert msg.terrain.friction_distribution == "logistic"
    assert msg.terrain.height_distribution == ""
    back = conv.request_from_msg(msg)
    assert back.friction_distribution == "logistic" and back.height_distribution is None
    # a resolved request (the echo a simulator resolves again) keeps both names
    resolved = resolve_request(back)
    echo = conv.request_from_msg(conv.request_to_msg(resolved))
    assert resolve_request(echo).friction_distribution == "logistic"
    assert resolve_request(echo).height_distribution == "gaussian"


def test_an_oversized_distribution_name_is_refused_before_it_is_echoed():
    msg = PlanRequestMsg(model="block")
    msg.terrain.height_distribution = "x" * 100_000
    with pytest.raises(InvalidRequestError) as info:
        conv.check_request_limits(msg)
    assert info.value.field == "terrain.height_distribution"
    assert len(conv.trimmed_request(msg).terrain.height_distribution) == conv.MAX_NAME_CHARS


def test_the_simulator_node_samples_from_the_law_its_plan_message_names():
    # a plan as the simulator node receives it (PlannedTrajectory, request echoed) -> the
    # replay engine's terrain set: drawn from the echoed request's friction law
    from erm_planner.replay.engine import ReplayEngine, ReplaySettings
    from erm_planner.result import PlanResult

    resolved = resolve_request(PlanRequest(model="block", method="erm", friction_sigma=0.1,
                                           friction_distribution="logistic"))
    plan = PlanResult(status="success", message="", request=resolved)
    received = conv.result_from_trajectory(conv.trajectory_from_result(plan))
    assert received.request.friction_distribution == "logistic"
    engine = ReplayEngine(ReplaySettings(frictions="", samples=200, seed=3))
    frictions = [t.friction for t in engine.terrains(received)]
    expected = get_distribution("logistic").sample(np.random.default_rng(3), 0.5, 0.1, 200)
    np.testing.assert_array_equal(frictions, np.maximum(expected, 0.0))
