"""A replay that starts on the ground it replays (simulation/start.py, ``replay(...,
start_on_terrain=True)``): the leg's standing foot on raised and lowered ground, checked
with the leg's kinematics written here by hand from its URDF (config/robots/leg.urdf)."""

import math
from pathlib import Path

import numpy as np
import pytest

from erm_planner.planner import PlanRequest
from erm_planner.robots import get_robot
from erm_planner.scenario import load_scenario
from erm_planner.simulation.simulator import Simulator, replay
from erm_planner.simulation.start import (TOUCH_TOLERANCE, terrain_start,
                                          vertical_coordinate)
from erm_planner.simulation.terrain import Terrain
from erm_planner.terrain_profile import TerrainProfile
from support.robot_registry import registry_restored

LEG = str(Path(__file__).resolve().parents[2] / "config" / "robots" / "leg.yaml")
LINK = 0.5          # the leg's thigh and shank (m)


def foot_height(q) -> float:
    """The leg's foot z at q = (slider_z, hip, knee): each link at absolute angle a hangs
    along (sin a, -cos a) from the hip on the slider."""
    z, hip, knee = q[:3]
    return z - LINK * math.cos(hip) - LINK * math.cos(hip + knee)


@pytest.fixture(scope="module")
def leg_plan(planner):
    """The leg's reference step (its scenario's 16 knots); the leg is unregistered after
    the module."""
    with registry_restored():
        plan = planner.plan(PlanRequest(model=LEG, method="reference"))
        assert plan.success
        yield plan


@pytest.mark.heavy
@pytest.mark.parametrize("offset", [0.01, -0.01])
def test_leg_starts_with_its_foot_on_the_replayed_ground(leg_plan, offset):
    """Ground 1 cm up (or down): with the option the replay's first state has the foot on
    that ground (the plan's own gap of ~0), the slider moved by the offset and the goal
    alike; without it the foot starts 1 cm inside it (or above it)."""
    plan = leg_plan
    planned_gap = foot_height(plan.q[0])
    assert abs(planned_gap) < TOUCH_TOLERANCE           # the plan starts standing
    terrain = Terrain(friction=1.0, height=offset)
    on = replay(plan, terrain, start_on_terrain=True)
    off = replay(plan, terrain)
    assert foot_height(on.q[0]) - offset == pytest.approx(planned_gap, abs=1e-12)
    assert foot_height(off.q[0]) - offset == pytest.approx(planned_gap - offset, abs=1e-12)
    # only the slider moved, by the offset; the velocities are the plan's
    assert on.q[0] - plan.q[0] == pytest.approx([offset, 0.0, 0.0], abs=1e-12)
    assert on.v[0] == pytest.approx(plan.v[0], abs=0.0)
    move = on.terrain_start["start"]
    assert move["shift"] == pytest.approx(offset, abs=1e-12)
    assert move["coordinate"] == "slider_z" and move["contacts"] == ["foot"]
    assert move["note"] == ""
    goal = np.asarray(plan.request.goal_state)
    assert on.goal_state[:3] - goal[:3] == pytest.approx([offset, 0.0, 0.0], abs=1e-12)
    assert foot_height(on.goal_state) - offset == pytest.approx(foot_height(goal), abs=1e-12)
    assert off.terrain_start == {}


@pytest.mark.heavy
def test_nominal_ground_is_unchanged_by_the_option(leg_plan):
    """On the plan's own ground the option moves nothing: the same replay exactly."""
    terrain = Terrain(friction=1.0, height=0.0)
    on = replay(leg_plan, terrain, start_on_terrain=True)
    off = replay(leg_plan, terrain)
    assert on.terrain_start["start"]["shift"] == 0.0
    np.testing.assert_array_equal(on.q, off.q)
    np.testing.assert_array_equal(on.v, off.v)
    assert on.outcome == off.outcome and on.goal_distance == off.goal_distance


@pytest.mark.heavy
def test_leg_on_a_profile_starts_on_the_ground_under_its_foot(leg_plan):
    """A terrain profile 2 cm up under the standing foot (x = -0.15) and flat at 0 at
    the landing place: the move is the height under the foot, not the mean height."""
    profile = TerrainProfile.from_dict({
        "x": [-0.5, -0.1, 0.0, 0.5], "height_mean": [0.02, 0.02, 0.0, 0.0],
        "height_sigma": 0.0, "friction_mean": 1.0, "friction_sigma": 0.0,
        "interpolation": "linear"})
    terrain = Terrain.from_profile(profile)
    on = replay(leg_plan, terrain, start_on_terrain=True)
    _, hip, knee = leg_plan.q[0]
    x_foot = LINK * math.sin(hip) + LINK * math.sin(hip + knee)
    assert x_foot == pytest.approx(-0.15, abs=1e-6)
    ground = float(profile.evaluate("height_mean", [x_foot])[0])
    assert ground == pytest.approx(0.02, abs=1e-12)
    assert foot_height(on.q[0]) - ground == pytest.approx(foot_height(leg_plan.q[0]),
                                                          abs=1e-9)
    # the goal stands at x = +0.15, where the profile is at 0: the goal is not moved
    assert on.terrain_start["goal"]["shift"] == pytest.approx(0.0, abs=1e-6)


def test_vertical_base_coordinate_of_the_built_in_robots():
    """The block's z and the hopper's y translate the whole robot upwards; the cart's
    coordinates do not (a cart on its rail): it is not moved, and says so."""
    block, hopper, cart = (get_robot(name).model() for name in ("block", "hopper", "cart"))
    assert vertical_coordinate(block, np.array([0.0, 0.5])) == 1
    q_hop = np.asarray(load_scenario("hopper").initial_state, dtype=float)[:hopper.nq]
    assert hopper.coordinate_names[vertical_coordinate(hopper, q_hop)] == "y"
    q_cart = np.asarray(load_scenario("cart").initial_state, dtype=float)[:cart.nq]
    assert vertical_coordinate(cart, q_cart) is None
    flat, up = Terrain(height=0.0), Terrain(height=0.01)
    gap = Simulator("hopper").contact_distance(q_hop, 0.0)
    move = terrain_start(hopper, q_hop, gap, flat, up)
    assert move.coordinate == "y" and move.shift == pytest.approx(0.01, abs=1e-15)
    moved = move.apply(hopper, q_hop)
    assert np.asarray(hopper.phi(moved, 0.01)).ravel() == pytest.approx(gap, abs=1e-12)
    cart_move = terrain_start(cart, q_cart, np.zeros(cart.nc), flat, up)
    assert cart_move.shift == 0.0 and "no vertical base coordinate" in cart_move.note


def test_a_robot_in_the_air_is_not_moved():
    """No contact touches the planned ground (the block 10 cm up): not moved, and the
    note says why."""
    block = get_robot("block").model()
    q = np.array([0.0, 0.6])
    move = terrain_start(block, q, Simulator("block").contact_distance(q, 0.0),
                         Terrain(height=0.0), Terrain(height=0.05))
    assert move.shift == 0.0 and move.coordinate == "" and "no contact" in move.note
    np.testing.assert_array_equal(move.apply(block, q), q)


@pytest.mark.heavy
def test_the_option_reaches_the_study_and_the_replay_command(leg_plan, tmp_path):
    """``StudyConfig.start_on_terrain`` (the study's replays and its recorded command
    line, ``erm-plan study --start-on-terrain``) and ``erm-plan replay
    --start-on-terrain`` start the replays on their ground."""
    import argparse

    from erm_planner.cli import main
    from erm_planner.simulation.simulator import read_replays
    from erm_planner.study import commands as study_commands
    from erm_planner.study.core import StudyConfig, replay_task, study_command

    terrain = Terrain(friction=1.0, height=0.01).to_dict()
    moved, = replay_task(leg_plan.to_dict(), [terrain], None, start_on_terrain=True)
    assert moved["terrain_start"]["start"]["shift"] == pytest.approx(0.01, abs=1e-12)
    assert foot_height(moved["q"][0]) == pytest.approx(0.01 + foot_height(leg_plan.q[0]),
                                                       abs=1e-12)
    parser = argparse.ArgumentParser()
    study_commands.register(parser.add_subparsers())
    args = parser.parse_args(["study", "--model", LEG, "--start-on-terrain", "--output", "x"])
    assert args.start_on_terrain
    config = StudyConfig(model=LEG, sigmas=[0.1], start_on_terrain=True)
    assert "--start-on-terrain" in study_command(config, "x").split()

    plan_file, out = tmp_path / "plan.json", tmp_path / "replays.json"
    leg_plan.to_json(plan_file)
    assert main(["replay", "--plan", str(plan_file), "--frictions", "1.0",
                 "--height-offsets=-0.01,0.01", "--start-on-terrain",
                 "--output", str(out)]) == 0
    replays, data = read_replays(out)
    assert data["start_on_terrain"] is True
    for r in replays:
        assert foot_height(r.q[0]) - r.terrain.height == pytest.approx(
            foot_height(leg_plan.q[0]), abs=1e-12)
