"""Crash-safe MCAP recording.

* simulator_node killed with SIGKILL mid-recording: the file it leaves reads back with
  mcap's StreamReader (no summary needed) and holds every message written before its
  last complete chunk, as a gap-free prefix (sequence numbers 1..n), equal to what an
  undisturbed replay computes; the torn tail is at most about one chunk;
* SIGINT mid-recording: the node exits 0 and the file is finalized (summary, chunk
  and message indexes, statistics, ``recording`` metadata ``status: interrupted``);
* an unwritable or full output_dir: a clear error (log, ~/status), the reports are
  still published (with an empty mcap_path) and the node goes on recording once the
  disk is fine again; a disk that fills mid-recording leaves a readable partial file.
"""
import errno
import json
import os
import signal
import struct
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest
from erm_planner.message_yaml import message_from_yaml
from erm_planner_msgs.msg import PlannedTrajectory, PlanRequest, ReplayReport
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Channel, Footer, Message, Schema
from mcap.stream_reader import StreamReader
from mcap_ros2.decoder import DecoderFactory
from rclpy.parameter import Parameter
from std_srvs.srv import Trigger

from erm_planner.planner import Planner
from erm_planner.ros import conversions as conv
from erm_planner.recording import mcap_io
from erm_planner.tools.client import wait_future, wait_until
from erm_planner.tools.launch import start_node, stop_node
from erm_planner.recording.mcap_io import recover_messages
from erm_planner.ros.qos import DEFAULT_SERVICE_QOS, LATCHED, PLAN_QOS
from erm_planner.replay.engine import ReplayEngine, ReplaySettings, safe_name
from erm_planner.ros.simulator_node import SimulatorNode
from erm_planner.simulation.simulator import replay
from erm_planner.simulation.terrain import Terrain
from support.figures import record_figures
from support.ros_harness import Inbox, NodeHarness, test_domain_id

CHUNK = 64 * 1024
DT = 0.002                        # 501 steps per replay
MANY = "0.3:0.7:400"              # far more replays than the test waits for
TIMEOUT = 120.0


@pytest.fixture(scope="module")
def plan():
    request = message_from_yaml(
        PlanRequest, "{request_id: crash-safe, model: block, method: reference}")
    result = Planner().plan(conv.request_from_msg(request))
    return result, conv.trajectory_from_result(result, request)


def stream_read(path: Path):
    """mcap's own StreamReader, front to back, stopping at a torn end.

    Returns (messages as (channel, Message, decoded)), whether a footer was found."""
    decoders, out, footer = DecoderFactory(), [], False
    schemas, channels = {}, {}
    with open(path, "rb") as f:
        records = StreamReader(f, record_size_limit=1 << 30).records
        while True:
            try:
                record = next(records)
            except StopIteration:
                break
            except (McapError, struct.error, ValueError, EOFError):
                break                                     # the torn end
            if isinstance(record, Schema):
                schemas[record.id] = record
            elif isinstance(record, Channel):
                channels[record.id] = record
            elif isinstance(record, Footer):
                footer = True
            elif isinstance(record, Message):
                channel = channels[record.channel_id]
                schema = schemas[channel.schema_id]
                decode = decoders.decoder_for(channel.message_encoding, schema)
                out.append((channel, record, decode(record.data)))
    return out, footer


def torn_tail_bytes(path: Path) -> int:
    """Bytes after the last complete MCAP record (opcode u8, length u64, body)."""
    data = path.read_bytes()
    offset = 8                                            # the magic
    while offset + 9 <= len(data):
        length = struct.unpack_from("<Q", data, offset + 1)[0]
        if offset + 9 + length > len(data):
            break
        offset += 9 + length
    return len(data) - offset


def replays_readable(path: Path) -> int:
    """Replays whose every joint state is readable (what has surely been written)."""
    if not path.exists():
        return 0
    counts = {}
    for _schema, channel, _message in recover_messages(path):
        if channel.topic.endswith("/joint_states"):
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
    return sum(1 for n in counts.values() if n == 501)


def start_simulator(tmp_path, out: Path, extra=()):
    test_domain_id()
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    return start_node("simulator_node", [
        "-p", f"output_dir:={out}", "-p", f"frictions:={MANY}", "-p", f"dt:={DT}",
        "-p", f"mcap_chunk_size:={CHUNK}", "-p", "mcap_flush_period:=1.0",
        # each replay streamed as simulated, so a kill lands between complete replays
        # (the default, log_time, writes them interleaved after simulating all)
        "-p", "mcap_message_order:=replay", *extra],
        tmp_path / "simulator_node.log", env)


def publish_plan(harness, msg):
    pub = harness.client.create_publisher(PlannedTrajectory, "/erm_planner/trajectory",
                                          PLAN_QOS)
    pub.publish(msg)
    return pub


@contextmanager
def recording_under_way(tmp_path, msg, replays: int = 3):
    """A simulator_node process sent the plan ``msg``, once at least ``replays`` of its
    replays are complete in its recording (or it has exited): yields (process, the
    recording's path); on leaving, the publishing node is closed and the process killed
    if it still runs."""
    out = tmp_path / "out"
    proc = start_simulator(tmp_path, out)
    harness = NodeHarness()
    path = out / f"{safe_name(msg.request_id)}.mcap"
    try:
        publish_plan(harness, msg)
        assert wait_until(lambda: replays_readable(path) >= replays or proc.poll() is not None,
                          TIMEOUT), (tmp_path / "simulator_node.log").read_text()[-3000:]
        yield proc, path
    finally:
        harness.close()
        if proc.poll() is None:
            proc.kill()


def test_sigkill_mid_recording_leaves_every_chunk_readable(tmp_path, plan):
    result, msg = plan
    with recording_under_way(tmp_path, msg) as (proc, path):
        before = replays_readable(path)
        proc.send_signal(signal.SIGKILL)
        proc.wait(30)
    assert proc.returncode == -signal.SIGKILL

    messages, footer = stream_read(path)
    assert not footer, "the recording was not cut: the test did not kill it mid-way"
    with pytest.raises(Exception):            # no summary to seek to
        with open(path, "rb") as f:
            make_reader(f).get_summary()
    # a gap-free prefix: every message up to the last complete chunk is there
    sequences = [m.sequence for _, m, _ in messages]
    assert sequences == list(range(1, len(sequences) + 1))
    by_topic = {}
    for channel, _, decoded in messages:
        by_topic.setdefault(channel.topic, []).append(decoded)
    [recorded] = by_topic["/erm_planner/trajectory"]
    np.testing.assert_array_equal(recorded.q, list(msg.q))
    assert by_topic["/erm_planner/goal"][0].request_id == "crash-safe"
    complete = [t for t, v in by_topic.items() if t.endswith("joint_states") and len(v) == 501]
    assert len(complete) >= before >= 3
    # what was recorded is what the simulator computes for those terrains
    frictions = np.linspace(0.3, 0.7, 400)
    for index in (0, len(complete) - 1):
        direct = replay(result, Terrain(friction=float(frictions[index])), DT)
        states = by_topic[f"/erm_simulator/replay_{index:02d}/joint_states"]
        np.testing.assert_allclose([s.position for s in states], direct.q, atol=1e-12)
    # the loss is bounded by one chunk: a chunk record of <= CHUNK bytes of messages
    tail = torn_tail_bytes(path)
    assert tail <= CHUNK + 16 * 1024, tail
    # the simulator's own reader takes the cut file too (replay_mcap, erm-plan replay-mcap)
    plans = ReplayEngine.plans_in_mcap(path)
    assert [p.request_id for p in plans] == ["crash-safe"]
    record_figures("mcap_sigkill", kills_survived_total=1, messages_recovered=len(messages),
                   replays_recovered=len(complete), torn_tail_bytes=tail, chunk_size=CHUNK)


def test_sigint_mid_recording_finalizes_the_file(tmp_path, plan):
    _, msg = plan
    with recording_under_way(tmp_path, msg) as (proc, path):
        code = stop_node(proc, timeout=30.0)                  # SIGINT
    log = (tmp_path / "simulator_node.log").read_text()
    assert code == 0, log[-3000:]
    assert "finalized as interrupted" in log

    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert summary is not None and summary.chunk_indexes and summary.statistics
        assert all(ci.message_index_offsets for ci in summary.chunk_indexes)
        decoded = list(reader.iter_decoded_messages(log_time_order=True))
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
    assert summary.statistics.message_count == len(decoded)
    assert metadata["recording"]["status"] == "interrupted"
    replays = {c.topic for _, c, _, _ in decoded if c.topic.endswith("joint_states")}
    assert 3 <= len(replays) < 400
    reports = [d for _, c, _, d in decoded if c.topic == "/erm_simulator/replay"]
    assert len(reports) == len(replays)
    record_figures("mcap_sigint", sigint_finalized_total=1, replays_in_file=len(replays),
                   messages=len(decoded))


def test_unwritable_and_full_output_dir_do_not_stop_the_replays(tmp_path, plan):
    _, msg = plan
    blocker = tmp_path / "a-file"
    blocker.write_text("not a directory")
    harness = NodeHarness()
    try:
        reports = Inbox(harness.client, ReplayReport, "/erm_simulator/replay", LATCHED)
        node = harness.add(SimulatorNode(context=harness.context, parameter_overrides=[
            Parameter("frictions", value="0.4,0.6"),
            Parameter("output_dir", value=str(blocker / "out"))]))
        status = harness.client.create_client(Trigger, "/erm_simulator/status",
                                              qos_profile=DEFAULT_SERVICE_QOS)
        assert status.wait_for_service(timeout_sec=30.0)

        def state():
            future = status.call_async(Trigger.Request())
            assert wait_future(future, 30.0)
            return future.result().success, json.loads(future.result().message)

        ok, s = state()                    # the start-up check already found it
        assert not ok and s["recording_errors"] == 1 and "not writable" in \
            s["last_recording_error"] and str(blocker) in s["last_recording_error"]
        pub = publish_plan(harness, msg)
        got = reports.wait_count(lambda r: r.request_id == "crash-safe", 2, TIMEOUT)
        assert len(got) == 2 and all(r.mcap_path == "" for r in got)
        assert wait_until(lambda: node.processed == 1, 30.0)
        _, s = state()
        assert s["recording_errors"] == 2 and "cannot create" in s["last_recording_error"]

        # a full disk: the file's place is /dev/full (every write: ENOSPC)
        full = tmp_path / "full"
        full.mkdir()
        (full / f"{safe_name('disk-full')}.mcap").symlink_to("/dev/full")
        node.set_parameters([Parameter("output_dir", value=str(full))])
        second = conv.trajectory_from_result(conv.result_from_trajectory(msg), msg.request)
        second.request_id = "disk-full"
        pub.publish(second)
        got = reports.wait_count(lambda r: r.request_id == "disk-full", 2, TIMEOUT)
        assert len(got) == 2 and all(r.mcap_path == "" for r in got)
        assert wait_until(lambda: node.processed == 2, 30.0)
        _, s = state()
        assert "No space left on device" in s["last_recording_error"]

        # room again: the next plan is recorded
        third = conv.trajectory_from_result(conv.result_from_trajectory(msg), msg.request)
        third.request_id = "room-again"
        pub.publish(third)
        got = reports.wait_count(lambda r: r.request_id == "room-again", 2, TIMEOUT)
        assert len(got) == 2 and got[0].mcap_path == str(full / f"{safe_name('room-again')}.mcap")
        with open(got[0].mcap_path, "rb") as f:
            reader = make_reader(f)
            assert reader.get_summary() is not None
            metadata = {m.name: m.metadata for m in reader.iter_metadata()}
        assert metadata["recording"]["status"] == "complete"
    finally:
        harness.close()
    record_figures("mcap_output_dir", unwritable_dir_replays_published=2,
                   full_disk_replays_published=2)


def test_a_disk_that_fills_mid_recording_leaves_a_readable_file(tmp_path, plan, monkeypatch):
    _, msg = plan
    limit = 100_000
    real_write = mcap_io._WriteThroughFile.write

    def write(self, data):
        if self.tell() + len(data) > limit:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return real_write(self, data)

    monkeypatch.setattr(mcap_io._WriteThroughFile, "write", write)
    settings = ReplaySettings(frictions="0.3:0.7:20", dt=DT, output_dir=str(tmp_path),
                              mcap_chunk_size=16 * 1024)
    batch = ReplayEngine(settings).process(msg)
    # the replays all ran and were reported; the recording stopped at the full disk
    assert len(batch.reports) == 20 and batch.mcap_path == ""
    assert all(r.mcap_path == "" for r in batch.reports)
    assert "No space left on device" in batch.recording_error
    path = tmp_path / f"{safe_name('crash-safe')}.mcap"
    assert 0 < path.stat().st_size <= limit
    messages, footer = stream_read(path)
    assert not footer and messages
    assert [m.sequence for _, m, _ in messages] == list(range(1, len(messages) + 1))
    assert any(c.topic == "/erm_planner/trajectory" for c, _, _ in messages)
