"""The receding horizon's terrain belief (simulation/mpc.py ``terrain``): with "contacts"
each re-solve plans on the plan's terrain moved to the ground the feet in contact stand on.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from erm_planner.planner import Planner
from erm_planner.robots import get_robot
from erm_planner.simulation.mpc import (
    RecedingHorizon, ground_offset, in_contact, vertical_coordinate)
from erm_planner.simulation.simulator import ContactReport, replay
from erm_planner.simulation.terrain import Terrain

# the true ground this far below the plan's: the block lands on it before the first
# re-solve after knot 0, its contact then 3 times the start check's 5 mm inside the
# terrain the plan models
DROP = 0.015
EVERY = 30


class RecordingPlanner(Planner):
    """A planner that keeps each request it solves."""

    def __init__(self):
        super().__init__()
        self.requests: list = []

    def plan(self, request, **kwargs):
        self.requests.append(request)
        return super().plan(request, **kwargs)


def _lowered(plan) -> Terrain:
    return Terrain(friction=plan.request.friction_mean,
                   height=plan.request.height_mean - DROP)


def test_plan_terrain_refuses_the_resolves_from_the_lowered_ground(block_reference):
    plan = block_reference[0]
    horizon = RecedingHorizon(plan, planner=Planner(), replan_every=EVERY)
    replay(plan, _lowered(plan), controller=horizon)
    later = horizon.solves[1:]
    assert later and all(s.status == "invalid_state" for s in later)
    assert all("inside the terrain" in s.message for s in later)
    assert horizon.failures == len(later)
    summary = horizon.summary()
    assert summary["terrain"] == "plan"
    assert all(s["status"] != "success" and s["terrain_offset"] == 0.0
               for s in summary["per_solve"][1:])


def test_contacts_terrain_resolves_on_the_measured_ground(block_reference):
    plan = block_reference[0]
    nq = plan.q.shape[1]
    planner = RecordingPlanner()
    horizon = RecedingHorizon(plan, planner=planner, replan_every=EVERY, terrain="contacts")
    result = replay(plan, _lowered(plan), controller=horizon)
    assert horizon.summary()["terrain"] == "contacts"
    # knot 0: no step yet, no measurement: the plan itself
    assert horizon.solves[0].start == "plan" and horizon.solves[0].terrain_offset == 0.0
    assert len(planner.requests) == len(horizon.solves) - 1 >= 2
    # the block's half height: its plan starts standing on the plan's ground
    half = float(plan.q[0][1]) - plan.request.height_mean
    for request, solve in zip(planner.requests, horizon.solves[1:]):
        q = np.asarray(request.initial_state[:nq])
        # the simulated contact point's height (the bottom centre, half below the centre)
        contact_height = float(q[1]) - half
        assert request.height_mean == pytest.approx(contact_height, abs=1e-12)
        # ... which is the true ground's (the simulator's contact resolves to ~0 gap)
        assert request.height_mean == pytest.approx(plan.request.height_mean - DROP, abs=1e-3)
        assert request.height_sigma == plan.request.height_sigma
        # the goal stands on the measured ground as the plan's stands on its own
        assert request.goal_state[1] == pytest.approx(plan.request.goal_state[1]
                                                      + solve.terrain_offset, abs=1e-12)
        assert solve.terrain_offset == pytest.approx(-DROP, abs=1e-3)
        assert solve.status == "success", solve.message
    assert horizon.failures == 0
    assert result.outcome == "reached"


def test_ground_offset_measures_only_contacts_in_contact(block_reference):
    plan = block_reference[0]
    model = get_robot("block").model()
    q = np.array([1.0, 0.5 - 0.02])           # the bottom 2 cm below the plan's ground
    assert in_contact(None) is None
    assert ground_offset(model, plan.request, q, None) is None
    assert ground_offset(model, plan.request, q, in_contact(ContactReport(3, np.zeros(1)))) \
        is None
    touching = in_contact(ContactReport(3, np.array([9.8])))
    measured = ground_offset(model, plan.request, q, touching)
    assert measured == pytest.approx(-0.02, abs=1e-12)
    # on a terrain profile: the offset from the profile's height mean under the contact
    profile = {"x": [0.0, 2.0], "height_mean": [0.0, 0.1], "height_sigma": [0.0, 0.0],
               "friction_mean": [0.5, 0.5], "friction_sigma": [0.0, 0.0],
               "interpolation": "linear"}
    sloped = dataclasses.replace(plan.request, terrain_profile=profile)
    surface = float(sloped.profile.evaluate("height_mean", np.array([1.0]))[0])
    measured = ground_offset(model, sloped, q, touching)
    assert measured == pytest.approx(0.5 - 0.02 - 0.5 - surface, abs=1e-12)
    # the block's height coordinate moves its contact straight up
    assert vertical_coordinate(model, q) == 1


def test_terrain_setting_is_checked(block_reference):
    with pytest.raises(ValueError, match="terrain: expected one of"):
        RecedingHorizon(block_reference[0], planner=Planner(), terrain="true")


def test_replay_command_mpc_terrain(block_reference, tmp_path, capsys):
    from erm_planner.cli import main
    from erm_planner.simulation.simulator import read_replays

    plan, path = block_reference
    out = tmp_path / "r.json"
    assert main(["replay", "--plan", str(path), "--frictions", str(plan.request.friction_mean),
                 "--height-offsets", str(-DROP), "--closed-loop", "mpc", "--replan-every",
                 str(EVERY), "--mpc-terrain", "contacts", "--output", str(out)]) == 0
    replays, _ = read_replays(out)
    mpc = replays[0].mpc
    assert mpc["terrain"] == "contacts" and mpc["failures"] == 0
    assert mpc["per_solve"][-1]["terrain_offset"] == pytest.approx(-DROP, abs=1e-3)
    capsys.readouterr()
    assert main(["replay", "--plan", str(path), "--mpc-terrain", "contacts",
                 "--output", str(out)]) == 2
    assert "--mpc-terrain: a setting of the MPC's re-solves; use it with --closed-loop mpc" \
        in capsys.readouterr().out


def test_a_touchdown_step_alone_is_no_measurement(block_reference):
    """A contact in contact only in the step before may still be closing its gap (the
    contact model's first-order prediction): the ground is measured by contacts in contact
    in the two steps before a re-solve."""
    plan = block_reference[0]
    nq = plan.q.shape[1]
    q = np.array(plan.q[EVERY], dtype=float)
    q[1] -= DROP                              # standing on the lowered ground
    v = np.zeros(nq)
    t = float(plan.time[EVERY])
    offsets = {}
    for before in (0.0, 9.8):
        horizon = RecedingHorizon(plan, planner=Planner(), replan_every=EVERY,
                                  terrain="contacts")
        horizon.control(0, 0.0, plan.q[0], plan.v[0], None)
        horizon.control(EVERY - 1, t, q, v, ContactReport(EVERY - 2, np.array([before])))
        horizon.control(EVERY, t, q, v, ContactReport(EVERY - 1, np.array([9.8])))
        offsets[before] = horizon.solves[-1]
    assert offsets[0.0].terrain_offset == 0.0 and offsets[0.0].status == "invalid_state"
    assert offsets[9.8].terrain_offset == pytest.approx(-DROP, abs=1e-6)
    assert offsets[9.8].status == "success"


def test_the_legs_slider_is_its_vertical_coordinate(robot_registry_restored):
    """The leg (config/robots/leg.yaml): its slider moves the foot straight up, its hip
    and knee do not; the block's x moves its contact along the ground."""
    from pathlib import Path

    description = Path(__file__).resolve().parents[2] / "config" / "robots" / "leg.yaml"
    leg = get_robot(str(description)).model()
    q = np.array([0.8, 0.3, -0.6])[:leg.nq]
    assert leg.coordinate_names[vertical_coordinate(leg, q)] == "slider_z"
    block = get_robot("block").model()
    assert vertical_coordinate(block, np.array([1.0, 0.5])) != 0
