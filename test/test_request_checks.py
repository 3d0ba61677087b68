"""The start, goal and size checks of a request before it is solved
(erm_planner/request.py: check_states_and_sizes): penetration at the start or the goal
(flat terrain and a terrain profile, with the uncertain height's allowance), coordinates
beyond their joint limits, speeds beyond the velocity limits, weight vectors of the wrong
length with the expected count. Each is INVALID_STATE / INVALID_REQUEST naming the field;
the planner answers them without solving."""

from __future__ import annotations

import math

import numpy as np
import pytest
import yaml

from erm_planner.planner import Planner, PlanRequest
from erm_planner.request import (PENETRATION_TOLERANCE, InvalidRequestError,
                                 resolve_request)
from erm_planner.robots import get_robot
from erm_planner.scenario import config_dir

pytestmark = pytest.mark.usefixtures("robot_registry_restored")

LEG = config_dir() / "robots" / "leg.yaml"
# the leg's start and goal (config/robots/leg.yaml): the foot on the ground
LEG_START = [0.8, 0.4345443493571061, -1.2397845987056018, 0.0, 0.0, 0.0]
LEG_GOAL = [0.8, 0.8052402493484956, -1.2397845987056018, 0.0, 0.0, 0.0]


def _refused(**fields) -> InvalidRequestError:
    with pytest.raises(InvalidRequestError) as raised:
        resolve_request(PlanRequest(**fields))
    return raised.value


def _foot_depth(q) -> float:
    """How far the leg's foot is below z = 0, by hand: hip height minus two 0.5 m links
    at absolute angles hip and hip + knee from the downward vertical."""
    z, hip, knee = q[:3]
    return -(z - 0.5 * math.cos(hip) - 0.5 * math.cos(hip + knee))


def test_a_start_inside_the_ground_is_refused_naming_the_contact():
    start = [0.722] + LEG_START[1:]             # the hip 7.8 cm lower: the foot inside
    depth = _foot_depth(start)
    assert depth == pytest.approx(0.078, abs=1e-9)
    error = _refused(model=str(LEG), initial_state=start)
    assert error.code.value == "invalid_state" and error.field == "initial_state"
    assert "contact 'foot' is 0.078 m inside the terrain" in str(error)
    assert "raise the state's contacts" in str(error)
    # the goal too, and a state just within the tolerance is accepted
    error = _refused(model=str(LEG), goal_state=[0.75] + LEG_GOAL[1:])
    assert error.field == "goal_state" and "'foot'" in str(error)
    shallow = [0.8 - 0.8 * PENETRATION_TOLERANCE] + LEG_START[1:]
    assert resolve_request(PlanRequest(model=str(LEG), initial_state=shallow))


def test_penetration_is_measured_against_the_requested_terrain():
    # the block's bottom 0.5 m below its centre: at z = 0.5 it rests on flat ground at 0
    error = _refused(model="block", height_mean=0.1)
    assert error.field == "initial_state" and "'bottom' is 0.1 m inside" in str(error)
    assert resolve_request(PlanRequest(model="block", height_mean=0.1,
                                       initial_state=[0.0, 0.6, 0.0, 0.0],
                                       goal_state=[5.0, 0.6, 0.0, 0.0]))
    # within 3 sigma_phi of an uncertain height the start is one of the terrains it means
    assert resolve_request(PlanRequest(model="block", method="erm", height_mean=0.1,
                                       height_sigma=0.04))
    # a terrain profile: the block starts at x = 0 where the ground is 0.1 m up
    profile = {"x": [-1.0, 1.0, 6.0], "height_mean": [0.1, 0.1, 0.0],
               "height_sigma": [0.0, 0.0, 0.0], "friction_mean": [0.5] * 3,
               "friction_sigma": [0.0] * 3}
    error = _refused(model="block", terrain_profile=profile)
    assert error.field == "initial_state" and "'bottom' is 0.1 m inside" in str(error)
    assert "the terrain's height there 0.1 m" in str(error)


def test_states_beyond_joint_and_speed_limits_are_refused():
    model = get_robot(str(LEG)).model()
    assert (model.q_lower[2], model.q_upper[2]) == (-2.5, 0.0)     # leg.urdf's knee limit
    error = _refused(model=str(LEG), goal_state=LEG_GOAL[:2] + [-2.7] + LEG_GOAL[3:])
    assert error.code.value == "invalid_state" and error.field == "goal_state"
    assert "coordinate 2 (knee_pitch) = -2.7 is outside its joint limits [-2.5, 0]" \
        in str(error)
    cart = resolve_request(PlanRequest(model="cart"))
    limit = cart.velocity_limits[1]
    state = list(cart.initial_state)
    state[3 + 1] = limit * 1.5
    error = _refused(model="cart", initial_state=state)
    assert error.field == "initial_state" and "velocity_limits[1]" in str(error)


@pytest.mark.heavy
def test_weights_of_the_wrong_length_name_the_expected_count(tmp_path):
    data = yaml.safe_load(LEG.read_text())
    data["name"] = "leg_pushed"
    data["urdf"] = str(LEG.parent / "leg.urdf")
    # an extra actuated coordinate: the scenario's two control weights are one short
    data["actuated"] = data["actuated"] + [{"joint": "z", "control": "lift", "effort": 50}]
    path = tmp_path / "leg_pushed.yaml"
    path.write_text(yaml.safe_dump(data))
    error = _refused(model=str(path))
    assert error.code.value == "invalid_request" and error.field == "control_weights"
    assert "expected 3 values (one per control input ['tau_hip', 'tau_knee', 'lift']), " \
           "got 2" in str(error)
    data["actuated"] = data["actuated"][:2]
    data["name"] = "leg_short_weights"
    data["scenario"]["state_weights"] = [1.0] * 5
    path = tmp_path / "leg_short_weights.yaml"
    path.write_text(yaml.safe_dump(data))
    error = _refused(model=str(path))
    assert error.field == "state_weights"
    assert "expected 6 values (one per state: q then v of the 3 coordinates " \
           "['slider_z', 'hip_pitch', 'knee_pitch']), got 5" in str(error)


def test_the_planner_refuses_them_before_solving():
    planner = Planner()
    with pytest.raises(InvalidRequestError) as raised:
        planner.plan(PlanRequest(model=str(LEG), initial_state=[0.722] + LEG_START[1:]))
    assert raised.value.field == "initial_state"
    assert not planner.solvers._solvers                 # no NLP was built
    assert np.isfinite(_foot_depth(LEG_START))
