"""The simulator node in-process: replaying an MCAP's plans (replay_mcap), refusing
failed and malformed plans with a log line while it keeps replaying good ones, and
the perturbation settings."""
import numpy as np
import pytest
from erm_planner.message_yaml import message_from_yaml
from erm_planner_msgs.msg import PlannedTrajectory, PlanRequest, ReplayReport
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter

from erm_planner.planner import Planner
from erm_planner.ros import conversions as conv
from erm_planner.tools.client import wait_future
from erm_planner.ros.qos import DEFAULT_SERVICE_QOS, LATCHED, PLAN_QOS
from erm_planner.replay.engine import ReplayEngine, ReplaySettings, safe_name
from erm_planner.ros.simulator_node import SimulatorNode, settings_from
from erm_planner.simulation.simulator import replay
from erm_planner.simulation.terrain import Terrain
from support.ros_harness import Inbox

TIMEOUT = 120.0


@pytest.fixture(scope="module")
def reference_plan():
    request = message_from_yaml(
        PlanRequest, "{request_id: sim-ref, model: block, method: reference}")
    result = Planner().plan(conv.request_from_msg(request))
    return result, conv.trajectory_from_result(result, request)


def test_replay_mcap_parameter_replays_recorded_plans(harness, reference_plan, tmp_path):
    result, msg = reference_plan
    recorded = ReplayEngine(ReplaySettings(frictions="0.5", output_dir=str(tmp_path / "a"))
                            ).process(msg)
    reports = Inbox(harness.client, ReplayReport, "/erm_simulator/replay", LATCHED)
    harness.add(SimulatorNode(context=harness.context, parameter_overrides=[
        Parameter("replay_mcap", value=recorded.mcap_path),
        Parameter("frictions", value="0.35,0.65"),
        Parameter("output_dir", value=str(tmp_path / "b"))]))
    got = reports.wait_count(lambda r: r.request_id == "sim-ref", 2, TIMEOUT)
    assert sorted(r.friction for r in got) == [0.35, 0.65]
    name = f"{safe_name('sim-ref')}.mcap"
    assert all(r.mcap_path == str((tmp_path / "b" / name).resolve()) for r in got)
    # the node's numbers are the simulator library's
    direct = replay(result, Terrain(friction=0.35))
    low = min(got, key=lambda r: r.friction)
    assert low.final_position_error == pytest.approx(direct.final_position_error, abs=1e-12)
    np.testing.assert_allclose(low.final_state, direct.final_state, atol=1e-12)
    # and so is its verdict on each replay
    assert low.outcome == direct.outcome and low.outcome in ("reached", "missed")
    assert low.goal_distance == pytest.approx(direct.goal_distance, abs=1e-12)
    assert low.goal_tolerance == direct.goal_tolerance


def test_failed_and_malformed_plans_are_logged_and_skipped(harness, reference_plan, tmp_path):
    _, good = reference_plan
    reports = Inbox(harness.client, ReplayReport, "/erm_simulator/replay", LATCHED)
    node = harness.add(SimulatorNode(context=harness.context, parameter_overrides=[
        Parameter("frictions", value="0.5"), Parameter("output_dir", value=str(tmp_path))]))
    pub = harness.client.create_publisher(PlannedTrajectory, "/erm_planner/trajectory",
                                          PLAN_QOS)
    failed = conv.error_trajectory(PlanRequest(request_id="failed"), "max_iterations",
                                   "max_iterations: solver stopped")
    failed.request_id = "failed"
    malformed = PlannedTrajectory(request_id="malformed", num_knots=101, nq=2, nu=1, nc=1,
                                  request=PlanRequest(model="block"))
    good_copy = PlannedTrajectory()
    for name in PlannedTrajectory.get_fields_and_field_types():
        setattr(good_copy, name, getattr(good, name))
    good_copy.request_id = "after-bad-ones"
    for message in (failed, malformed, good_copy):
        pub.publish(message)
    got = reports.wait_for(lambda r: r.request_id == "after-bad-ones", TIMEOUT)
    assert got is not None and got.friction == 0.5
    assert {r.request_id for r in reports.messages if not r.error_msg} == {"after-bad-ones"}
    # a malformed plan is refused with a report that says why; a failed plan
    # (not to be replayed: replay_failed_plans) is only logged
    refused = [r for r in reports.messages if r.error_msg]
    assert [r.request_id for r in refused] == ["malformed"] and "time" in refused[0].error_msg
    assert node.processed == 1


def test_perturbation_parameters(harness, reference_plan, tmp_path):
    _, msg = reference_plan
    node = harness.add(SimulatorNode(context=harness.context, parameter_overrides=[
        Parameter("output_dir", value=str(tmp_path))]))
    client = harness.client.create_client(SetParameters, "/erm_simulator/set_parameters",
                                          qos_profile=DEFAULT_SERVICE_QOS)
    assert client.wait_for_service(timeout_sec=30.0)

    def set_one(name, value):
        future = client.call_async(SetParameters.Request(
            parameters=[Parameter(name, value=value).to_parameter_msg()]))
        assert wait_future(future, 30.0)
        return future.result().results[0]

    assert node.get_parameter("frictions").value == "0.3:0.7:10"    # config/simulator.yaml
    assert not set_one("frictions", "0.3:0.7").successful
    # what `-p frictions:=0.5` and `-p frictions:=[0.4,0.6]` give: numbers, not text
    assert set_one("frictions", 0.5).successful
    assert set_one("frictions", [0.4, 0.6]).successful
    assert settings_from(node._p).frictions == "0.4,0.6"
    assert not set_one("samples", -1).successful
    assert set_one("frictions", "").successful and set_one("samples", 5).successful
    assert set_one("height_offsets", "0,0.1").successful      # frictions still sampled
    both = set_one("frictions", "0.5")           # both listed: nothing left to sample
    assert not both.successful and "samples" in both.reason
    assert node.get_parameter("frictions").value == ""
    # the joint limits as stops: a boolean with a descriptor, off by default
    assert node.get_parameter("joint_stops").value is False
    assert "stops" in node.describe_parameters(["joint_stops"])[0].description
    assert set_one("joint_stops", True).successful
    assert settings_from(node._p).joint_stops is True
    # the start on the replayed ground: a boolean with a descriptor, off by default
    assert node.get_parameter("start_on_terrain").value is False
    assert "ground" in node.describe_parameters(["start_on_terrain"])[0].description
    assert set_one("start_on_terrain", True).successful
    assert settings_from(node._p).start_on_terrain is True

    plan = conv.result_from_trajectory(msg)
    plan.request.friction_sigma = 0.1
    settings = ReplaySettings(frictions="", samples=5, seed=7)
    first = ReplayEngine(settings).terrains(plan)
    again = ReplayEngine(ReplaySettings(frictions="", samples=5, seed=7)).terrains(plan)
    assert first == again and len(first) == 5
    assert len({t.friction for t in first}) == 5
    default = ReplayEngine(ReplaySettings()).terrains(plan)
    np.testing.assert_allclose([t.friction for t in default], np.linspace(0.3, 0.7, 10))
