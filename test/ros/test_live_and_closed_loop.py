"""The simulator node's closed-loop replays (parameter ``controller``) and its Foxglove
live view (parameter ``live_view``: a foxglove-sdk WebSocket server on 127.0.0.1),
checked by a minimal WebSocket client on loopback (test/support/ws_client.py)."""

from __future__ import annotations

import json
import struct

import numpy as np
import pytest
from erm_planner.message_yaml import message_from_yaml
from erm_planner_msgs.msg import PlannedTrajectory, PlanRequest, ReplayReport
from rclpy.parameter import Parameter
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState

from erm_planner.ros import conversions as conv
from erm_planner.replay.live import LiveView
from erm_planner.ros.qos import LATCHED, PLAN_QOS
from erm_planner.replay.engine import ReplayEngine, ReplaySettings
from erm_planner.ros.simulator_node import SimulatorNode
from support.ros_harness import Inbox
from support.ws_client import WsClient

TIMEOUT = 120.0


@pytest.fixture(scope="module")
def block_plan(planner):
    request = message_from_yaml(
        PlanRequest, "{request_id: live, model: block, method: reference}")
    result = planner.plan(conv.request_from_msg(request))
    return result, conv.trajectory_from_result(result, request)


def _advertised(client) -> dict:
    channels = {}
    while True:
        got = client.until(lambda op, p: op == 1 and json.loads(p).get("op") == "advertise",
                           timeout=5.0)
        if got is None:
            return channels
        for ch in json.loads(got[1])["channels"]:
            channels[ch["topic"]] = ch


def test_live_view_streams_joint_states_and_markers_on_loopback(block_plan, tmp_path):
    _, msg = block_plan
    live = LiveView(port=0, rate=0.0)
    try:
        assert live.server.port > 0
        client = WsClient("127.0.0.1", live.port)
        info = client.until(lambda op, p: op == 1 and json.loads(p)["op"] == "serverInfo")
        assert info is not None
        engine = ReplayEngine(ReplaySettings(frictions="0.4", output_dir=str(tmp_path),
                                             record_mcap=False, controller="both"), live=live)
        # first pass advertises the channels; subscribe, then replay again and receive
        engine.process(msg)
        channels = _advertised(client)
        assert {"/erm_simulator/replay_00/joint_states", "/erm_simulator/closed_00/joint_states",
                "/erm_simulator/markers", "/tf_static"} <= set(channels)
        js = channels["/erm_simulator/closed_00/joint_states"]
        assert js["encoding"] == "cdr" and js["schemaEncoding"] == "ros2msg"
        assert js["schemaName"] == "sensor_msgs/msg/JointState"
        client.send_json({"op": "subscribe",
                          "subscriptions": [{"id": 3, "channelId": js["id"]}]})
        # the server takes the subscription asynchronously: replay until data arrives
        got = None
        for _ in range(10):
            engine.process(msg)
            got = client.until(lambda op, p: op == 2 and p[0] == 1, timeout=2.0)
            if got is not None:
                break
        assert got is not None, "no message data on the subscribed channel"
        payload = got[1]
        subscription, _log_time = struct.unpack("<IQ", payload[1:13])
        assert subscription == 3
        state = deserialize_message(payload[13:], JointState)
        assert list(state.name) == ["x", "z"] and len(state.position) == 2
        client.close()
    finally:
        live.close()
    # nothing but loopback: the server refuses other hosts by binding 127.0.0.1
    from erm_planner.replay.live import HOST
    assert HOST == "127.0.0.1"


def test_node_replays_closed_loop_beside_open_loop(harness, block_plan, tmp_path):
    _, msg = block_plan
    reports = Inbox(harness.client, ReplayReport, "/erm_simulator/replay", LATCHED)
    harness.add(SimulatorNode(context=harness.context, parameter_overrides=[
        Parameter("frictions", value="0.3,0.7"), Parameter("controller", value="both"),
        Parameter("output_dir", value=str(tmp_path)),
        Parameter("live_view", value=True), Parameter("live_view_port", value=0),
        Parameter("live_view_rate", value=0.0)]))
    pub = harness.client.create_publisher(PlannedTrajectory, "/erm_planner/trajectory",
                                          PLAN_QOS)
    pub.publish(msg)
    got = reports.wait_count(lambda r: r.request_id == "live", 4, TIMEOUT)
    assert len(got) == 4
    by = {(r.controller, r.friction): r for r in got}
    for mu in (0.3, 0.7):
        o, c = by[("open-loop", mu)], by[("tvlqr", mu)]
        assert abs(c.final_position_error) < 0.5 * abs(o.final_position_error)
        assert c.tracking_rms < o.tracking_rms and np.isfinite(c.control_effort)
        assert 0.0 <= c.mode_mismatch <= 1.0


def test_plan_chooses_its_replay_controller(block_plan, tmp_path):
    """PlanRequest.replay_controller (echoed in the plan) overrides the node's
    controller parameter for that plan; an unknown value refuses the plan."""
    result, msg = block_plan
    request = message_from_yaml(
        PlanRequest, "{request_id: per-plan, model: block, replay_controller: tvlqr}")
    own = conv.trajectory_from_result(result, request)
    assert own.request.replay_controller == "tvlqr"
    engine = ReplayEngine(ReplaySettings(frictions="0.3,0.7", output_dir=str(tmp_path)))
    assert engine.settings.controller == "open-loop"
    batch = engine.process(own)
    assert [r.controller for r in batch.reports] == ["tvlqr", "tvlqr"]
    assert [r.controller for r in engine.process(msg).reports] == ["open-loop"] * 2
    own.request.replay_controller = "pid"
    with pytest.raises(ValueError, match="replay_controller"):
        engine.process(own)
