"""A robot that exists only as a URDF (config/robots/leg.yaml) through the nodes.

The planner node and the simulator node both get ``robot_descriptions: [leg.yaml]``. The
leg's step is asked for on the goal topic, the service and the action (each answer equals
the library's plan of the same request), the simulator node replays the plan, and its
recording (a rosbag2 bag folder) is read back by rosbags, which shares nothing with the
writer: the markers draw the leg's own links (hip, knee, foot from its URDF link frames:
two 0.5 m links) and its joint states name the leg's coordinates. Then the choices about
paths in requests: refused by default (INVALID_REQUEST naming the parameter); with
``load_descriptions_from_requests`` a bad description is answered INVALID_REQUEST naming
the item and the node keeps serving; a bad ``robot_descriptions`` entry stops a node
from starting, naming it. About 20 s in all.
"""

from __future__ import annotations

import gc
import tempfile
from pathlib import Path

import numpy as np
import pytest
from action_msgs.msg import GoalStatus
from erm_planner.message_yaml import message_from_yaml
from erm_planner_msgs.msg import PlannedTrajectory, PlanRequest, ReplayReport
from rcl_interfaces.msg import Log
from rclpy.parameter import Parameter
from rclpy.qos import QoSDurabilityPolicy, QoSHistoryPolicy, QoSProfile, QoSReliabilityPolicy

import erm_planner.robots as robots
from erm_planner.planner import Planner
from erm_planner.result import PlanResult
from erm_planner.ros import conversions as conv
from erm_planner.tools.client import PlanClient, wait_future
from erm_planner.ros.planner_node import PlannerNode
from erm_planner.ros.qos import LATCHED
from erm_planner.ros.simulator_node import SimulatorNode
from erm_planner.scenario import config_dir
from support.ros_harness import Inbox, PlannerCalls

# robots a test registers (descriptions loaded by the nodes it runs in this process) are
# gone after it: conftest.robot_registry_restored
pytestmark = pytest.mark.usefixtures("robot_registry_restored")
ROSOUT_QOS = QoSProfile(depth=1000, history=QoSHistoryPolicy.KEEP_LAST,
                        reliability=QoSReliabilityPolicy.RELIABLE,
                        durability=QoSDurabilityPolicy.VOLATILE)

LEG = str(config_dir() / "robots" / "leg.yaml")
TIMEOUT = 120.0




def _library_plan(yaml_text: str) -> PlanResult:
    return Planner().plan(conv.request_from_msg(message_from_yaml(PlanRequest, yaml_text)))


def _assert_is_library_plan(msg: PlannedTrajectory, result: PlanResult):
    assert msg.error_code == PlannedTrajectory.NONE, msg.error_msg
    assert list(msg.coordinate_names) == ["slider_z", "hip_pitch", "knee_pitch"]
    assert msg.request.model == "leg"
    arrays = conv.trajectory_arrays(msg)
    for name in PlanResult.ARRAYS:
        np.testing.assert_allclose(arrays[name], getattr(result, name), rtol=1e-9, atol=1e-9,
                                   err_msg=name)


def _read_bag(folder: Path) -> dict[str, list]:
    """Every message of the bag folder, decoded by rosbags from the file's schema text."""
    from mcap.reader import make_reader
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore, get_types_from_msg

    (mcap_file,) = folder.glob("*.mcap")
    with open(mcap_file, "rb") as f:
        summary = make_reader(f).get_summary()
    typestore = get_typestore(Stores.EMPTY)
    for schema in summary.schemas.values():
        sections = schema.data.decode().split("\n" + "=" * 80 + "\n")
        types = get_types_from_msg(sections[0], schema.name)
        for section in sections[1:]:
            header, _, body = section.partition("\n")
            package, _, short = header.removeprefix("MSG: ").strip().partition("/")
            types.update(get_types_from_msg(body, f"{package}/msg/{short}"))
        typestore.register(types)
    out: dict[str, list] = {}
    with Reader(folder) as reader:
        for connection, _t, raw in reader.messages():
            out.setdefault(connection.topic, []).append(
                typestore.deserialize_cdr(raw, connection.msgtype))
    return out


def test_the_leg_plans_on_topic_service_action_and_is_replayed_and_recorded(harness,
                                                                             tmp_path):
    # no plan library: each channel's answer is the cold plan a Planner of its own gives
    planner = harness.add(PlannerNode(context=harness.context, parameter_overrides=[
        Parameter("robot_descriptions", value=[LEG]), Parameter("plan_library", value=False)]))
    assert planner.robot_description_names == ["leg"]
    reports = Inbox(harness.client, ReplayReport, "/erm_simulator/replay", LATCHED)
    harness.add(SimulatorNode(context=harness.context, parameter_overrides=[
        Parameter("robot_descriptions", value=[LEG]),
        Parameter("frictions", value="0.8,1.0"),
        Parameter("output_dir", value=str(tmp_path)),
        Parameter("bag_folder", value=True)]))
    client = PlanClient(harness.client)
    calls = PlannerCalls(harness)

    topic_yaml = "{request_id: leg-topic, model: leg}"
    library = _library_plan(topic_yaml)
    assert library.success
    answer = client.request(message_from_yaml(PlanRequest, topic_yaml), via="topic",
                            timeout=TIMEOUT)
    _assert_is_library_plan(answer, library)

    service_yaml = "{request_id: leg-service, model: leg, terrain: {friction_mean: 0.9}}"
    _assert_is_library_plan(calls.call(service_yaml), _library_plan(service_yaml))

    action_yaml = "{request_id: leg-action, model: leg, knots: 13}"
    handle = client.send_goal(message_from_yaml(PlanRequest, action_yaml), timeout=30.0)
    future = handle.get_result_async()
    assert wait_future(future, TIMEOUT)
    assert future.result().status == GoalStatus.STATUS_SUCCEEDED
    _assert_is_library_plan(future.result().result.result, _library_plan(action_yaml))

    # the simulator node replays the topic's plan on both frictions and records it
    got = reports.wait_count(lambda r: r.request_id == "leg-topic", 2, TIMEOUT)
    assert sorted(r.friction for r in got) == [0.8, 1.0]
    assert all(not r.error_msg and r.lcp_failures == 0 for r in got)
    folder = Path(got[0].mcap_path).parent
    messages = _read_bag(folder)
    plan = messages["/erm_planner/trajectory"][0]
    assert plan.request_id == "leg-topic" and plan.request.model == "leg"
    joint_states = [m for topic, ms in messages.items() if topic.endswith("/joint_states")
                    for m in ms]
    assert joint_states and all(list(m.name) == ["slider_z", "hip_pitch", "knee_pitch"]
                                for m in joint_states)
    drawn = [m for frame in messages["/erm_simulator/markers"] for m in frame.markers
             if m.ns.endswith("robot") or m.ns == "robot"]
    lines = [m for m in drawn if len(m.points) == 3]
    assert lines, sorted({m.ns for f in messages["/erm_simulator/markers"] for m in f.markers})
    for line in lines:
        hip, knee, foot = (np.array([p.x, p.z]) for p in line.points)
        assert hip[0] == pytest.approx(0.0, abs=1e-12)        # on its vertical slider
        assert np.linalg.norm(knee - hip) == pytest.approx(0.5, abs=1e-9)
        assert np.linalg.norm(foot - knee) == pytest.approx(0.5, abs=1e-9)


def _short_dir() -> Path:
    # a request's model may hold 64 characters: a short directory for the paths
    return Path(tempfile.mkdtemp(prefix="urdf", dir="/tmp"))


def test_a_description_path_in_a_request_is_refused_by_default(harness):
    harness.add(PlannerNode(context=harness.context, parameter_overrides=[
        Parameter("solver_isolation", value="thread")]))
    calls = PlannerCalls(harness)
    answer = calls.call("{request_id: by-path, model: robots/leg.yaml}")
    assert answer.error_code == PlannedTrajectory.INVALID_REQUEST
    assert "robot_descriptions" in answer.error_msg and "leg" not in robots.ROBOTS
    assert calls.call("{request_id: unknown, model: walker}").error_code == \
        PlannedTrajectory.UNKNOWN_MODEL


def test_with_loading_allowed_a_bad_description_is_invalid_and_the_node_serves(harness):
    directory = _short_dir()
    bad = directory / "bad.yaml"
    bad.write_text(Path(LEG).read_text().replace("link: foot,", "link: toe,")
                   .replace("urdf: leg.urdf", f"urdf: {Path(LEG).parent}/leg.urdf"))
    good = directory / "leg.yaml"
    good.write_text(Path(LEG).read_text().replace("urdf: leg.urdf",
                                                  f"urdf: {Path(LEG).parent}/leg.urdf"))
    harness.add(PlannerNode(context=harness.context, parameter_overrides=[
        Parameter("load_descriptions_from_requests", value=True)]))
    calls = PlannerCalls(harness)
    answer = calls.call(f"{{request_id: bad-leg, model: '{bad}'}}")
    assert answer.error_code == PlannedTrajectory.INVALID_REQUEST
    assert "contacts[0] (foot)" in answer.error_msg and "'toe'" in answer.error_msg
    answer = calls.call(f"{{request_id: good-leg, model: '{good}', knots: 11}}")
    assert answer.error_code == PlannedTrajectory.NONE, answer.error_msg
    assert answer.request.model == "leg" and answer.num_knots == 11


@pytest.mark.parametrize("node_type", [PlannerNode, SimulatorNode])
def test_a_bad_robot_descriptions_entry_stops_the_node_naming_it(harness, node_type):
    directory = _short_dir()
    bad = directory / "tilted.yaml"
    (directory / "tilted.urdf").write_text((Path(LEG).parent / "leg.urdf").read_text()
                                           .replace('<axis xyz="0 -1 0"/>',
                                                    '<axis xyz="0 0 1"/>', 1))
    bad.write_text(Path(LEG).read_text().replace("urdf: leg.urdf", "urdf: tilted.urdf")
                   .replace("name: leg", "name: tilted"))
    with pytest.raises(ValueError) as err:
        node_type(context=harness.context, parameter_overrides=[
            Parameter("robot_descriptions", value=[LEG, str(bad)])])
    text = str(err.value)
    assert "robot_descriptions[1]" in text and "joint 'hip_pitch'" in text
    assert "not in the x-z plane" in text


@pytest.mark.parametrize("node_type", [PlannerNode, SimulatorNode])
def test_a_node_that_cannot_start_leaves_the_next_ones_log_on_rosout(harness, node_type):
    """rcl keeps one /rosout publisher per logger name. A node whose start failed, were it
    left to the garbage collector, would unregister that publisher when collected, and a
    later node of its name would log nothing more on /rosout. It is released as its start
    fails: the next node's lines still reach /rosout after the failed one is collected."""
    logs = Inbox(harness.client, Log, "/rosout", ROSOUT_QOS)
    with pytest.raises(ValueError) as failed:
        node_type(context=harness.context, parameter_overrides=[
            Parameter("robot_descriptions", value=[str(_short_dir() / "missing.yaml")])])
    assert "robot_descriptions[0]" in str(failed.value)
    node = harness.add(node_type(context=harness.context))
    del failed                      # the failed node's last references (its traceback)
    gc.collect()
    line = f"{node_type.__name__} started after a failed start"
    node.get_logger().info(line)
    assert logs.wait_for(lambda m: m.name == node.get_name() and m.msg == line, 10.0), \
        f"{node.get_name()}'s line did not reach /rosout"
