"""planner_node and simulator_node as separate processes (their console scripts, the
way a user starts them), talked to over DDS; the MCAP the simulator wrote is read
back with mcap-ros2-support's reader and decoder, not with this package's code."""
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from erm_planner.message_yaml import message_from_yaml
from erm_planner_msgs.msg import PlannedTrajectory, PlanRequest, ReplayReport
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from std_srvs.srv import Trigger

from erm_planner.tools.client import PlanClient, wait_future, wait_until
from erm_planner.tools.launch import STOP_TIMEOUT, start_node, stop_node
from erm_planner.ros.qos import DEFAULT_SERVICE_QOS, LATCHED
from erm_planner.replay.engine import safe_name
from support.ros_harness import Inbox, NodeHarness, test_domain_id

ROOT = Path(__file__).resolve().parents[2]
BIN = Path(sys.executable).parent
README_YAML = "{request_id: block-reference, model: block, method: reference}"
FRICTIONS = "0.3:0.7:4"
TIMEOUT = 120.0


def _env():
    test_domain_id()
    env = dict(os.environ)
    env["PYTHONUNBUFFERED"] = "1"
    return env


@pytest.fixture
def nodes(tmp_path):
    """planner_node (with a --params-file) and simulator_node (with -p overrides)."""
    for script in ("planner_node", "simulator_node", "erm-plan"):
        assert (BIN / script).exists(), f"console script {script} missing: run scripts/setup.sh"
    env = _env()
    out = tmp_path / "out"
    params = tmp_path / "planner_params.yaml"
    params.write_text("erm_planner:\n  ros__parameters:\n    queue_depth: 3\n")
    procs = {
        "planner_node": start_node("planner_node", ["--params-file", str(params)],
                                   tmp_path / "planner_node.log", env),
        "simulator_node": start_node(
            # no live topics: these tests stop the node with SIGINT while it may still be
            # streaming to a subscriber an earlier test in the process left on the domain
            "simulator_node", ["-p", f"output_dir:={out}", "-p", f"frictions:={FRICTIONS}",
                               "-p", "live_topics:=false"],
            tmp_path / "simulator_node.log", env),
    }
    yield procs, out, tmp_path, env
    codes = {name: stop_node(proc) for name, proc in procs.items()}
    for name, code in codes.items():
        log = (tmp_path / f"{name}.log").read_text()
        assert code == 0, f"{name} exited {code} on SIGINT:\n{log[-3000:]}"


def _fields(decoded, msg_type) -> dict:
    return {name: getattr(decoded, name) for name in msg_type.get_fields_and_field_types()}


def test_nodes_as_processes_plan_replay_and_record(nodes):
    procs, out, tmp_path, env = nodes
    harness = NodeHarness()
    try:
        client = PlanClient(harness.client)
        reports = Inbox(harness.client, ReplayReport, "/erm_simulator/replay", LATCHED)

        def simulator_listening():
            infos = harness.client.get_subscriptions_info_by_topic("/erm_planner/trajectory")
            return any(i.node_name == "erm_simulator" for i in infos)

        assert wait_until(lambda: client.wait_for_planner("topic", 0.0) and simulator_listening()
                          or any(p.poll() is not None for p in procs.values()), 60.0)
        assert all(p.poll() is None for p in procs.values()), \
            {n: (tmp_path / f"{n}.log").read_text()[-2000:] for n in procs}

        # the params file reached the node (its status service reports queue_depth)
        status = harness.client.create_client(Trigger, "/erm_planner/status",
                                              qos_profile=DEFAULT_SERVICE_QOS)
        assert status.wait_for_service(timeout_sec=30.0)
        future = status.call_async(Trigger.Request())
        assert wait_future(future, 30.0)
        assert json.loads(future.result().message)["queue_depth"] == 3

        request = message_from_yaml(PlanRequest, README_YAML)
        plan = client.request(request, via="topic", timeout=TIMEOUT)
        assert plan.error_code == PlannedTrajectory.NONE, plan.error_msg
        got = reports.wait_count(lambda r: r.request_id == "block-reference", 4, TIMEOUT)
        assert len(got) == 4
        assert sorted(r.replay_index for r in got) == [0, 1, 2, 3]
        np.testing.assert_allclose(sorted(r.friction for r in got), np.linspace(0.3, 0.7, 4))
        errors = [r.final_position_error for r in sorted(got, key=lambda r: r.friction)]
        assert errors == sorted(errors, reverse=True)    # more friction, shorter slide
        path = Path(got[0].mcap_path)
        assert path.parent == out.resolve() and \
            path.name == f"{safe_name('block-reference')}.mcap"

        check_mcap(path, plan, got)

        # erm-plan request through the service, against the same planner process
        answer_json = tmp_path / "answer.json"
        done = subprocess.run(
            [str(BIN / "erm-plan"), "request", "--via", "service", "--timeout", "120",
             "--yaml", "{request_id: cli-service, model: block, method: reference}",
             "--output", str(answer_json)], env=env, capture_output=True, text=True,
            timeout=180)
        assert done.returncode == 0, done.stdout + done.stderr
        assert "cli-service: success" in done.stdout
        data = json.loads(answer_json.read_text())
        # the same request again: the worker's plan library starts it from the first
        # answer (distance 0), and it lands on the same plan to the solver's tolerance
        assert data["start_source"] == "library" and data["start_distance"] == 0.0
        np.testing.assert_allclose(data["q"], list(plan.q), atol=1e-6)

        # ... and the CLI's YAML errors are clear and happen before any DDS traffic
        bad = subprocess.run([str(BIN / "erm-plan"), "request", "--yaml", "{knots: -3}"],
                             env=env, capture_output=True, text=True, timeout=60)
        assert bad.returncode == 2 and "knots" in bad.stderr

        # erm-plan replay-mcap on the recorded file, other perturbations
        replay_dir = tmp_path / "replayed"
        done = subprocess.run(
            [str(BIN / "erm-plan"), "replay-mcap", str(path), "--frictions", "0.45,0.55",
             "--output-dir", str(replay_dir)], env=env, capture_output=True, text=True,
            timeout=180)
        assert done.returncode == 0, done.stdout + done.stderr
        with open(replay_dir / f"{safe_name('block-reference')}.mcap", "rb") as f:
            reader = make_reader(f, decoder_factories=[DecoderFactory()])
            frictions = sorted(d.friction for _, _, _, d in reader.iter_decoded_messages(
                topics=["/erm_simulator/replay"]))
        assert frictions == [0.45, 0.55]
    finally:
        harness.close()


def check_mcap(path: Path, plan: PlannedTrajectory, reports: list):
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        header = reader.get_header()
        summary = reader.get_summary()
        assert header.profile == "ros2"
        schemas, channels = summary.schemas, summary.channels
        assert channels, "no channels"
        for channel in channels.values():
            schema = schemas[channel.schema_id]
            assert channel.message_encoding == "cdr"
            assert schema.encoding == "ros2msg" and schema.data, channel.topic
            assert schema.name.count("/") == 2            # pkg/msg/Type
            qos = yaml.safe_load(channel.metadata["offered_qos_profiles"])
            assert qos[0]["reliability"] in ("reliable", "best_effort")
        by_topic = {}
        for schema, channel, message, decoded in reader.iter_decoded_messages(
                log_time_order=True):
            by_topic.setdefault(channel.topic, []).append((message, decoded, schema.name))

    assert by_topic["/tf_static"][0][2] == "tf2_msgs/msg/TFMessage"
    frames = {t.child_frame_id for t in by_topic["/tf_static"][0][1].transforms}
    assert frames == {"plan", "replay_00", "replay_01", "replay_02", "replay_03"}

    # the planned trajectory and the request, equal to what the planner published
    [(_, recorded, _)] = by_topic["/erm_planner/trajectory"]
    for name in ("request_id", "error_code", "solver_status", "iterations", "num_knots",
                 "nq", "nu", "nc", "coordinate_names"):
        assert getattr(recorded, name) == getattr(plan, name), name
    for name in ("time", "q", "v", "u", "lambda_normal", "lambda_tangent", "gamma"):
        np.testing.assert_array_equal(recorded.__getattribute__(name), list(getattr(plan, name)))
    assert recorded.cost == plan.cost
    [(_, goal, _)] = by_topic["/erm_planner/goal"]
    assert goal.request_id == "block-reference" and goal.knots == 101

    # the reports, equal to those published on /erm_simulator/replay
    recorded_reports = sorted((d for _, d, _ in by_topic["/erm_simulator/replay"]),
                              key=lambda r: r.replay_index)
    published = sorted(reports, key=lambda r: r.replay_index)
    assert len(recorded_reports) == len(published) == 4
    for rec, pub in zip(recorded_reports, published):
        for name, value in _fields(rec, ReplayReport).items():
            if name == "header":
                assert (value.stamp.sec, value.stamp.nanosec, value.frame_id) == \
                    (pub.header.stamp.sec, pub.header.stamp.nanosec, pub.header.frame_id)
            elif name in ("final_state", "lcp_failure_times"):
                assert list(value) == list(getattr(pub, name)), name
            else:
                assert value == getattr(pub, name), name

    # replayed states and contact forces over time, per replay
    states = by_topic["/erm_simulator/replay_00/joint_states"]
    assert len(states) == 101 and states[0][1].name == ["x", "z"]
    np.testing.assert_allclose(states[-1][1].position,
                               recorded_reports[0].final_state[:2], atol=1e-12)
    forces = by_topic["/erm_simulator/replay_00/contact/bottom"]
    assert len(forces) == 100
    assert np.median([f.wrench.force.z for _, f, _ in forces]) == pytest.approx(9.81, rel=1e-3)

    # marker frames: a fixed frame per lane, stamped in increasing order
    markers = by_topic["/erm_simulator/markers"]
    stamps = [m.markers[0].header.stamp.sec * 10 ** 9 + m.markers[0].header.stamp.nanosec
              for _, m, _ in markers]
    assert len(markers) >= 50 and all(a < b for a, b in zip(stamps, stamps[1:]))
    assert [msg.log_time for msg, _, _ in markers] == stamps
    lanes = {mk.header.frame_id for _, m, _ in markers for mk in m.markers}
    assert lanes == {"plan", "replay_00", "replay_01", "replay_02", "replay_03"}
    assert any(mk.type == 1 and mk.ns == "replay_00/robot"
               for mk in markers[0][1].markers)  # CUBE
    # RViz and Foxglove key markers by (ns, id): every lane's are its own, so the lanes
    # draw side by side
    for _, frame, _ in markers[:3]:
        keys = [(mk.ns, mk.id) for mk in frame.markers]
        assert len(set(keys)) == len(keys)
        assert all(mk.ns.startswith(f"{mk.header.frame_id}/") for mk in frame.markers)


def test_a_bad_parameter_stops_the_node_with_a_clear_error(tmp_path):
    done = subprocess.run([str(BIN / "planner_node"), "--ros-args", "-p",
                           "max_solve_time:=-5.0"], env=_env(), capture_output=True,
                          text=True, timeout=60)
    assert done.returncode == 2, done.stdout + done.stderr
    assert "max_solve_time" in done.stderr


def test_demo_runs_the_main_job(tmp_path):
    """`erm-plan demo` (here with only the fast reference request of the README)."""
    out = tmp_path / "demo"
    done = subprocess.run(
        [str(BIN / "erm-plan"), "demo", "--output-dir", str(out), "--timeout", "300",
         "--request", README_YAML], env=_env(), capture_output=True, text=True, timeout=400)
    assert done.returncode == 0, done.stdout + done.stderr
    # success reads as success (error_code NONE is its nav2-style name)
    assert "plan block-reference: success (Solve_Succeeded" in done.stdout
    assert "reference   block-reference   success" in done.stdout
    assert "NONE" not in done.stdout
    assert (out / f"{safe_name('block-reference')}.mcap").exists() and \
        (out / "demo_final_error.png").exists()
    assert "exit codes {'planner_node': 0, 'simulator_node': 0}" in done.stdout


def test_erm_plan_launch_starts_both_nodes_as_the_launch_file_does(tmp_path):
    """`erm-plan launch` (the launch file's job from .venv, where ROS's launch package is
    not): the same arguments as launch/erm_planner.launch.py, both nodes up with their
    parameter files, the simulator's output_dir and controller set; SIGINT stops both,
    also when the launcher was started with SIGINT ignored (as a background job of a
    script or under nohup is)."""
    import ast
    import signal

    launch_file = Path(__file__).resolve().parents[2] / "launch" / "erm_planner.launch.py"
    declared = {call.args[0].value for call in ast.walk(ast.parse(launch_file.read_text()))
                if isinstance(call, ast.Call)
                and getattr(call.func, "id", "") == "DeclareLaunchArgument"}
    from erm_planner import cli
    options = set(vars(cli.build_parser().parse_args(["launch"]))) - {"command", "func"}
    assert options == declared == {"planner_params", "simulator_params", "output_dir",
                                   "controller"}

    params = tmp_path / "planner.yaml"
    params.write_text("erm_planner:\n  ros__parameters:\n    queue_depth: 2\n")
    simulator_params = tmp_path / "simulator.yaml"       # (no live topics, as above)
    simulator_params.write_text("erm_simulator:\n  ros__parameters:\n    live_topics: false\n")
    out = tmp_path / "launched"
    ignoring = signal.signal(signal.SIGINT, signal.SIG_IGN)     # inherited by the launcher
    try:
        proc = subprocess.Popen(
            [str(BIN / "erm-plan"), "launch", "--planner-params", str(params),
             "--simulator-params", str(simulator_params), "--output-dir",
             str(out), "--controller", "both"], env=_env(), stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT, text=True, start_new_session=True)
    finally:
        signal.signal(signal.SIGINT, ignoring)
    harness = NodeHarness()
    try:
        status = {}
        for node in ("erm_planner", "erm_simulator"):
            client = harness.client.create_client(Trigger, f"/{node}/status",
                                                  qos_profile=DEFAULT_SERVICE_QOS)
            assert client.wait_for_service(timeout_sec=60.0), f"{node} did not come up"
            future = client.call_async(Trigger.Request())
            assert wait_future(future, 30.0)
            status[node] = json.loads(future.result().message)
        assert status["erm_simulator"]["output_dir"] == str(out.resolve())
        from rcl_interfaces.srv import GetParameters
        get = harness.client.create_client(GetParameters, "/erm_planner/get_parameters")
        assert get.wait_for_service(timeout_sec=30.0)
        future = get.call_async(GetParameters.Request(names=["queue_depth"]))
        assert wait_future(future, 30.0) and future.result().values[0].integer_value == 2
        get = harness.client.create_client(GetParameters, "/erm_simulator/get_parameters")
        assert get.wait_for_service(timeout_sec=30.0)
        future = get.call_async(GetParameters.Request(names=["controller"]))
        assert wait_future(future, 30.0) and future.result().values[0].string_value == "both"
    finally:
        harness.close()
        proc.send_signal(signal.SIGINT)
        try:
            # the launcher stops both nodes, each within launch.STOP_TIMEOUT
            output, _ = proc.communicate(timeout=2 * STOP_TIMEOUT + 30)
        except subprocess.TimeoutExpired:
            output = ""
        finally:
            # whatever happened, no node of the launcher's survives the test (its process
            # group: the launcher and both nodes), or later tests would meet them on DDS
            try:
                os.killpg(proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            if proc.poll() is None or not output:
                more, _ = proc.communicate()
                output += more or ""
    assert proc.returncode == 0, output
    assert "exit codes {'planner_node': 0, 'simulator_node': 0}" in output
