"""The simulator's recordings, read by readers that share nothing with the writer.

* ``rosbags`` (pure Python, reads rosbag2 bag folders without ROS): the bag folder's
  ``metadata.yaml`` is accepted and every topic's every message is read back and
  deserialized with rosbags' own CDR decoder, from the schema text in the file.
* The TypeScript stack Foxglove reads files with (``test/js/check_mcap.js``:
  ``@mcap/core``, ``@foxglove/rosmsg``, ``@foxglove/rosmsg2-serialization``, run by
  node): every schema parses and every message decodes.
* Log-time order within the file, as ``mcap doctor --strict-message-order`` checks it.

The recording is the block reference on three frictions, open and closed loop
(controller ``both``), so every topic the simulator writes is in it.
"""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from erm_planner.message_yaml import message_from_yaml
from erm_planner_msgs.msg import PlanRequest
from mcap.stream_reader import StreamReader
from mcap.records import Message

from erm_planner.ros import conversions as conv
from erm_planner.replay.engine import ReplayEngine, ReplaySettings

JS_DIR = Path(__file__).resolve().parents[1] / "js"


@pytest.fixture(scope="module")
def recording(tmp_path_factory, planner):
    request = message_from_yaml(
        PlanRequest, "{request_id: logs-check, model: block, method: reference}")
    result = planner.plan(conv.request_from_msg(request))
    msg = conv.trajectory_from_result(result, request)
    out = tmp_path_factory.mktemp("logs")
    engine = ReplayEngine(ReplaySettings(frictions="0.3,0.5,0.7", output_dir=str(out),
                                         controller="both", bag_folder=True))
    batch = engine.process(msg)
    assert not batch.recording_error and not batch.errors
    return Path(batch.mcap_path), batch


def file_order_log_times(path: Path) -> list[int]:
    with open(path, "rb") as f:
        return [r.log_time for r in StreamReader(f).records if isinstance(r, Message)]


def test_recording_is_a_bag_folder_with_both_loops(recording):
    path, batch = recording
    assert path.parent.name == path.stem and path.stem.startswith("logs-check-")
    assert (path.parent / "metadata.yaml").exists()
    assert [r.controller for r in batch.reports] == ["open-loop", "tvlqr"] * 3
    closed = [r for r in batch.reports if r.controller == "tvlqr"]
    opened = [r for r in batch.reports if r.controller == "open-loop"]
    for o, c in zip(opened, closed):
        assert o.friction == c.friction
        assert np.isfinite(c.tracking_rms) and np.isfinite(c.control_effort)
    assert abs(closed[0].final_position_error) < abs(opened[0].final_position_error)


def test_messages_are_in_log_time_order(recording):
    path, _ = recording
    times = file_order_log_times(path)
    assert len(times) > 1000
    back = sum(1 for a, b in zip(times, times[1:]) if b < a)
    assert back == 0, f"log time goes back {back} times"


def test_streamed_order_goes_back_and_log_time_order_does_not(tmp_path, recording, planner):
    """mcap_message_order: replay streams each replay (log times go back between
    replays); the default log_time never does."""
    request = message_from_yaml(PlanRequest, "{request_id: s, model: block}")
    msg = conv.trajectory_from_result(planner.plan(conv.request_from_msg(request)), request)
    streamed = ReplayEngine(ReplaySettings(frictions="0.3,0.7", output_dir=str(tmp_path),
                                           mcap_message_order="replay")).process(msg)
    times = file_order_log_times(Path(streamed.mcap_path))
    assert sum(1 for a, b in zip(times, times[1:]) if b < a) > 0


def test_rosbags_reads_every_topic_of_the_bag_folder(recording):
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore, get_types_from_msg

    path, batch = recording
    from mcap.reader import make_reader
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    expected = {c.topic: summary.statistics.channel_message_counts[i]
                for i, c in summary.channels.items()}
    schemas = {s.name: s.data.decode() for s in summary.schemas.values()}

    typestore = get_typestore(Stores.EMPTY)
    for name, text in schemas.items():
        # the ros2msg schema text: the root definition, then "MSG: pkg/Type" sections
        sections = text.split("\n" + "=" * 80 + "\n")
        types = get_types_from_msg(sections[0], name)
        for section in sections[1:]:
            header, _, body = section.partition("\n")
            dep = header.removeprefix("MSG: ").strip()
            pkg, _, short = dep.partition("/")
            types.update(get_types_from_msg(body, f"{pkg}/msg/{short}"))
        typestore.register(types)

    counts: dict[str, int] = {}
    decoded: dict[str, object] = {}
    with Reader(path.parent) as reader:
        assert reader.message_count == sum(expected.values())
        assert {c.topic for c in reader.connections} == set(expected)
        for connection, _timestamp, raw in reader.messages():
            message = typestore.deserialize_cdr(raw, connection.msgtype)
            counts[connection.topic] = counts.get(connection.topic, 0) + 1
            decoded.setdefault(connection.topic, message)
    assert counts == expected
    assert len(expected) >= 8
    plan = decoded["/erm_planner/trajectory"]
    assert plan.request_id == "logs-check" and plan.num_knots == 101
    report = decoded["/erm_simulator/replay"]
    assert report.controller in ("open-loop", "tvlqr")
    js = decoded["/erm_simulator/closed_00/joint_states"]
    assert list(js.name) == ["x", "z"]


def test_recording_has_the_type_hashes_and_metadata_record_rosbag2_writes(recording):
    """Per channel ``topic_type_hash`` (RIHS01, REP-2011), per topic the
    ``type_description_hash`` of metadata.yaml, and the ``rosbag2`` metadata record
    (``serialized_metadata``), as rosbag2 Jazzy's MCAP storage writes them; the hashes
    are those rosbags computes from the definitions on its own."""
    import yaml
    from mcap.reader import make_reader
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore, get_types_from_msg

    path, _ = recording
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        records = {m.name: m.metadata for m in reader.iter_metadata()}
    typestore = get_typestore(Stores.ROS2_JAZZY)
    for schema in summary.schemas.values():
        if schema.name.startswith("erm_planner_msgs/"):
            sections = schema.data.decode().split("\n" + "=" * 80 + "\n")
            types = get_types_from_msg(sections[0], schema.name)
            for section in sections[1:]:
                header, _, body = section.partition("\n")
                pkg, _, short = header.removeprefix("MSG: ").strip().partition("/")
                if pkg == "erm_planner_msgs":
                    types.update(get_types_from_msg(body, f"{pkg}/msg/{short}"))
            typestore.register(types)
    hashes = {}
    for channel in summary.channels.values():
        type_name = summary.schemas[channel.schema_id].name
        assert channel.metadata["topic_type_hash"] == typestore.hash_rihs01(type_name), \
            channel.topic
        hashes[channel.topic] = channel.metadata["topic_type_hash"]
    assert hashes["/tf_static"] == typestore.hash_rihs01("tf2_msgs/msg/TFMessage")

    bag = yaml.safe_load(records["rosbag2"]["serialized_metadata"])
    assert bag["version"] == 9 and bag["storage_identifier"] == "mcap"
    assert bag["message_count"] == summary.statistics.message_count
    assert bag["starting_time"]["nanoseconds_since_epoch"] == \
        summary.statistics.message_start_time
    assert bag["relative_file_paths"] == [path.name]
    counts = {c.topic: summary.statistics.channel_message_counts[i]
              for i, c in summary.channels.items()}
    assert {t["topic_metadata"]["name"]: t["message_count"]
            for t in bag["topics_with_message_count"]} == counts
    assert {t["topic_metadata"]["name"]: t["topic_metadata"]["type_description_hash"]
            for t in bag["topics_with_message_count"]} == hashes
    with Reader(path.parent) as bag_folder:          # metadata.yaml's hashes
        assert {c.topic: c.digest for c in bag_folder.connections} == hashes


def _node():
    return shutil.which("node")


@pytest.mark.skipif(_node() is None, reason="node is not installed: the Foxglove-stack "
                    "(TypeScript) reader cannot run")
def test_foxglove_typescript_stack_decodes_every_message(recording):
    if not (JS_DIR / "node_modules" / "@mcap" / "core").is_dir():
        pytest.skip("test/js/node_modules missing: scripts/setup.sh runs `npm ci` there "
                    "when node and npm are installed")
    path, _ = recording
    from mcap.reader import make_reader
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    expected = {c.topic: summary.statistics.channel_message_counts[i]
                for i, c in summary.channels.items()}
    run = subprocess.run([_node(), str(JS_DIR / "check_mcap.js"), str(path)],
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-3000:]
    [result] = [json.loads(line) for line in run.stdout.splitlines() if line.strip()]
    assert result["errors"] == []
    assert result["profile"] == "ros2"
    assert set(result["schemas"]) == {s.name for s in summary.schemas.values()}
    assert result["topics"] == expected
    assert result["decoded"] == summary.statistics.message_count
    assert result["order_violations"] == 0
    sample = result["sample"]
    assert sample["/erm_planner/trajectory"]["request_id"] == "logs-check"
    assert sample["/erm_simulator/replay"]["controller"] in ("open-loop", "tvlqr")
    assert len(sample["/erm_simulator/markers"]["markers"]) > 0
