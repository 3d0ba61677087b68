"""The published Solo 12 and Bolt (config/robots/solo12.yaml, bolt.yaml) through the nodes.

The planner node and the simulator node both get ``robot_descriptions: [robots/solo12.yaml,
robots/bolt.yaml]`` (paths from the package's config). Each robot is asked to hold its
standing pose over a short horizon (6 knots, 0.1 s: cheap), the reference on the goal
topic and the distance ERM on the service; each answer equals the library's plan of the
same request and carries its contact diagnostics. The simulator node replays the topic's
plans, and its recording (a rosbag2 folder, read back by rosbags) draws each robot with its
own links: every leg's upper and lower link as long as the URDF's joint origins say
(Solo 12: 0.16 m, Bolt: 0.2 m), the legs hanging from the body. The full steps are planned
in test/robots/test_urdf_published.py (slow) and bench/published_robots.py.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from erm_planner.message_yaml import message_from_yaml
from erm_planner_msgs.msg import PlannedTrajectory, PlanRequest, ReplayReport
from rclpy.parameter import Parameter

from erm_planner.planner import Planner
from erm_planner.result import PlanResult
from erm_planner.ros import conversions as conv
from erm_planner.tools.client import PlanClient
from erm_planner.ros.qos import LATCHED
from erm_planner.ros.planner_node import PlannerNode
from erm_planner.ros.simulator_node import SimulatorNode
from erm_planner.scenario import load_scenario
from support.ros_harness import Inbox, PlannerCalls
from test_urdf_robot_nodes import _read_bag

pytestmark = pytest.mark.usefixtures("robot_registry_restored")

DESCRIPTIONS = ["robots/solo12.yaml", "robots/bolt.yaml"]
TIMEOUT = 180.0
# the upper and lower link lengths in the x-z plane, from the URDFs' KFE and ANKLE origins
LINKS = {"solo12": math.hypot(0.0, 0.16), "bolt": math.hypot(0.0, 0.2)}


def _standing(model: str, request_id: str, method: str) -> str:
    start = load_scenario(model).initial_state
    fields = f"initial_state: {start}, goal_state: {start}, knots: 6, duration: 0.1"
    if method == "erm":
        fields += ", method: erm, terrain: {height_sigma: 0.005}"
    return f"{{request_id: {request_id}, model: {model}, {fields}}}"


def _assert_is_library_plan(msg: PlannedTrajectory, yaml_text: str, model: str):
    assert msg.error_code == PlannedTrajectory.NONE, msg.error_msg
    assert msg.request.model == model
    library = Planner().plan(conv.request_from_msg(message_from_yaml(PlanRequest,
                                                                          yaml_text)))
    assert library.success
    arrays = conv.trajectory_arrays(msg)
    for name in PlanResult.ARRAYS:
        np.testing.assert_allclose(arrays[name], getattr(library, name), rtol=1e-9,
                                   atol=1e-9, err_msg=name)
    # the contact diagnostics travel with the plan
    assert msg.min_phi == pytest.approx(library.contact.min_phi, abs=1e-12)
    # (the distance ERM trades a little penetration, at most 0.1 mm here, for robustness)
    assert msg.min_phi > -1e-4 and msg.distance_impulse_fraction < 0.01


@pytest.mark.slow
def test_solo12_and_bolt_plan_through_the_nodes_and_are_drawn_with_their_links(harness,
                                                                              tmp_path):
    """Four solves of 6 knots and their replays: about 40 s."""
    planner = harness.add(PlannerNode(context=harness.context, parameter_overrides=[
        Parameter("robot_descriptions", value=DESCRIPTIONS)]))
    assert planner.robot_description_names == ["solo12", "bolt"]
    reports = Inbox(harness.client, ReplayReport, "/erm_simulator/replay", LATCHED)
    harness.add(SimulatorNode(context=harness.context, parameter_overrides=[
        Parameter("robot_descriptions", value=DESCRIPTIONS),
        Parameter("frictions", value="1.0"),
        Parameter("output_dir", value=str(tmp_path)),
        Parameter("bag_folder", value=True)]))
    client = PlanClient(harness.client)
    calls = PlannerCalls(harness, timeout=TIMEOUT)
    for model in ("solo12", "bolt"):
        topic_yaml = _standing(model, f"{model}-topic", "reference")
        answer = client.request(message_from_yaml(PlanRequest, topic_yaml),
                                via="topic", timeout=TIMEOUT)
        _assert_is_library_plan(answer, topic_yaml, model)
        service_yaml = _standing(model, f"{model}-erm", "erm")
        _assert_is_library_plan(calls.call(service_yaml), service_yaml, model)

    for model in ("solo12", "bolt"):
        (report,) = reports.wait_count(lambda r, m=model: r.request_id == f"{m}-topic", 1,
                                       TIMEOUT)
        assert not report.error_msg and report.lcp_failures == 0
        messages = _read_bag(Path(report.mcap_path).parent)
        names = list(messages["/erm_planner/trajectory"][0].coordinate_names)
        assert names[:3] == ["x", "z", "pitch"] and len(names) == (11 if model == "solo12"
                                                                  else 7)
        lines = [m for frame in messages["/erm_simulator/markers"] for m in frame.markers
                 if m.ns.endswith("robot") and len(m.points) > 2]
        assert lines
        for line in lines:
            points = np.array([[p.x, p.z] for p in line.points])
            steps = np.linalg.norm(np.diff(points, axis=0), axis=1)
            legs = 4 if model == "solo12" else 2
            # each leg's two links, drawn down and back up (the last leg only down)
            assert np.sum(np.abs(steps - LINKS[model]) < 1e-9) == 4 * legs - 2, steps
            # the feet on the ground, the body above them
            assert points[:, 1].min() == pytest.approx(0.0, abs=1e-3)
            assert points[0, 1] > 0.2
