"""Hardening: bounded memory, limits that hold from the first request,
recordings never torn or overwritten, actuator limits. One test per case,
through the real nodes (in-process, over DDS), plus the soak test (slow group).

1. the solver cache has a memory budget (solver_cache_mb), evicts by size and refuses a
   shape that alone exceeds it; ids reach the logs (/rosout) and answers bounded;
2. max_solve_time holds during the NLP build (a cold hopper), the worker is not killed
   and keeps what it built;
3. a queued action goal that is canceled ends CANCELED at once;
4. the simulator refuses plans it cannot trust (time, sizes, limits) with a report;
5. a plan whose every replay fails leaves a file whose summary lists only the channels
   it holds;
6. recordings are named uniquely per id (and per replay of one id), bounded in length;
7. a goal that no actuator within its limits can reach is INFEASIBLE, naming the bound.
"""
import json
import os
import time
from pathlib import Path

import numpy as np
import pytest
from action_msgs.msg import GoalStatus
from erm_planner.message_yaml import message_from_yaml
from erm_planner_msgs.msg import PlannedTrajectory, PlanRequest, ReplayReport
from erm_planner_msgs.srv import PlanTrajectory as PlanTrajectoryService
from mcap.reader import make_reader
from mcap.records import Channel, DataEnd, Message, Schema
from mcap.stream_reader import StreamReader
from mcap_ros2.decoder import DecoderFactory
from rcl_interfaces.msg import Log
from rclpy.parameter import Parameter
from rclpy.qos import QoSDurabilityPolicy, QoSHistoryPolicy, QoSProfile, QoSReliabilityPolicy

from erm_planner.planner import Planner
from erm_planner.ros import conversions as conv
from erm_planner.replay import engine as replay_module
from erm_planner.tools.client import wait_future, wait_until
from erm_planner.ros.qos import LATCHED, PLAN_QOS
from erm_planner.ros.simulator_node import SimulatorNode
from support.ros_harness import PlannerCalls, add_planner, Inbox

TIMEOUT = 120.0
ROSOUT_QOS = QoSProfile(depth=1000, history=QoSHistoryPolicy.KEEP_LAST,
                        reliability=QoSReliabilityPolicy.RELIABLE,
                        durability=QoSDurabilityPolicy.VOLATILE)


def simulator(harness, out: Path, **params) -> SimulatorNode:
    params = {"frictions": "0.4,0.6", "output_dir": str(out), **params}
    return harness.add(SimulatorNode(context=harness.context, parameter_overrides=[
        Parameter(k, value=v) for k, v in params.items()]))


Calls = PlannerCalls


def rss_bytes(pid: int) -> int:
    with open(f"/proc/{pid}/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


@pytest.fixture(scope="module")
def block_plan():
    request = message_from_yaml(
        PlanRequest, "{request_id: hard-ref, model: block, method: reference, knots: 21}")
    result = Planner().plan(conv.request_from_msg(request))
    assert result.success
    return conv.trajectory_from_result(result, request)


def copy_plan(msg: PlannedTrajectory, request_id: str, **changes) -> PlannedTrajectory:
    out = PlannedTrajectory()
    for name in PlannedTrajectory.get_fields_and_field_types():
        setattr(out, name, getattr(msg, name))
    out.request_id = request_id
    for name, value in changes.items():
        setattr(out, name, value)
    return out


def summary_consistent(path: Path) -> list[str]:
    """What `mcap doctor` would flag about channels and schemas: every channel and schema
    of the summary must also be in the data section, every message's channel must be
    known, and the statistics' counts must match the messages (an independent reader:
    mcap's StreamReader over the raw records up to DataEnd, and make_reader for the
    summary); stricter than doctor, no channel without a message (this writer declares
    a channel with its first message). Decodes every message with mcap_ros2. Returns
    the problems found."""
    problems: list[str] = []
    data_channels, data_schemas, counts = _data_section(path, problems)
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    if summary is None:
        return problems + ["no summary"]
    for cid, channel in summary.channels.items():
        if cid not in data_channels:
            problems.append(f"summary channel {cid} {channel.topic} not in the data section")
        elif counts.get(cid, 0) == 0:
            problems.append(f"channel {cid} {channel.topic} holds no message")
    for sid in summary.schemas:
        if sid not in data_schemas:
            problems.append(f"summary schema {sid} not in the data section")
    if summary.statistics is not None:
        problems += _statistics_problems(summary.statistics, len(summary.channels), counts)
    return problems


def _data_section(path: Path, problems: list[str]) -> tuple[dict, dict, dict]:
    """(channels, schemas, message count per channel id) of the data section, every
    message decoded; a message on an unknown channel is added to ``problems``."""
    data_channels, data_schemas, counts = {}, {}, {}
    decoders = DecoderFactory()
    with open(path, "rb") as f:
        for record in StreamReader(f, record_size_limit=1 << 30).records:
            if isinstance(record, DataEnd):
                break                       # the summary section repeats the channels
            if isinstance(record, Schema):
                data_schemas[record.id] = record
            elif isinstance(record, Channel):
                data_channels[record.id] = record
            elif isinstance(record, Message):
                if record.channel_id not in data_channels:
                    problems.append(f"message on unknown channel {record.channel_id}")
                    continue
                channel = data_channels[record.channel_id]
                decoders.decoder_for(channel.message_encoding,
                                     data_schemas[channel.schema_id])(record.data)
                counts[record.channel_id] = counts.get(record.channel_id, 0) + 1
    return data_channels, data_schemas, counts


def _statistics_problems(stats, n_channels: int, counts: dict) -> list[str]:
    """Where the summary's statistics disagree with the messages counted."""
    problems = []
    if stats.channel_count != n_channels:
        problems.append(f"statistics channel_count {stats.channel_count} != "
                        f"{n_channels} channels")
    if stats.message_count != sum(counts.values()):
        problems.append(f"statistics message_count {stats.message_count} != "
                        f"{sum(counts.values())} messages")
    for cid, n in stats.channel_message_counts.items():
        if counts.get(cid, 0) != n:
            problems.append(f"channel {cid}: statistics {n} != {counts.get(cid, 0)}")
    return problems


# ---------------------------------------------------------------- case 1: memory
def test_solver_cache_has_a_memory_budget_and_refuses_a_shape_beyond_it(harness):
    node = add_planner(harness, solver_cache_mb=40.0)
    calls = Calls(harness)
    # a hopper of 101 knots needs ~100 MB of solver alone: refused before it is built
    big = calls.call("{request_id: big-hopper, model: hopper, method: reference, knots: 101}")
    assert big.error_code == PlannedTrajectory.INVALID_REQUEST, big.error_msg
    assert "knots" in big.error_msg and "40 MB" in big.error_msg and "MB of solver memory" \
        in big.error_msg, big.error_msg
    assert node.solver.builds == 0                  # refused before any solver was built
    # many block shapes: the cache stays within its budget, evicting by size
    for knots in range(11, 131, 10):
        answer = calls.call(f"{{request_id: shape-{knots}, model: block, method: reference, "
                            f"knots: {knots}}}")
        assert answer.error_code == PlannedTrajectory.NONE, answer.error_msg
    cache = calls.status()["worker"]["cache"]
    assert cache["max_bytes"] == 40_000_000
    assert cache["bytes"] <= cache["max_bytes"], cache
    assert cache["evictions"] > 0 and cache["entries"] < 12, cache
    assert node.solver.kills == 0


def test_ids_reach_logs_and_answers_bounded(harness):
    """200 requests with a 1 MB request_id (refused): no log line on /rosout and no
    answer carries more than a bounded form of the id, and the node does not keep them."""
    add_planner(harness)
    logs = Inbox(harness.client, Log, "/rosout", ROSOUT_QOS)
    answers = Inbox(harness.client, PlannedTrajectory, "/erm_planner/trajectory", LATCHED)
    calls = Calls(harness)
    big = "x" * 1_000_000
    rss0 = rss_bytes(os.getpid())
    futures = []
    for i in range(200):
        msg = message_from_yaml(PlanRequest, "{model: block, method: reference}")
        msg.request_id = f"{i:03d}" + big
        futures.append(calls.service.call_async(PlanTrajectoryService.Request(request=msg)))
        if len(futures) >= 20:
            for f in futures:
                assert wait_future(f, TIMEOUT)
                got = f.result().result
                assert got.error_code == PlannedTrajectory.INVALID_REQUEST
                assert len(got.request_id) <= conv.MAX_ID_CHARS and \
                    got.request_id.startswith(got.request_id[:3]) and "1000003 chars" in \
                    got.request_id, got.request_id[:300]
                assert len(got.request.request_id) <= conv.MAX_ID_CHARS
            futures = []
    assert wait_until(lambda: len(answers.messages) >= 200, 60.0)
    assert all(len(m.request_id) <= conv.MAX_ID_CHARS for m in answers.messages)
    assert wait_until(lambda: sum("1000003 chars" in m.msg for m in list(logs.messages))
                      >= 200, 60.0)
    node_logs = [m for m in logs.messages if m.name == "erm_planner"]
    assert node_logs and max(len(m.msg) for m in node_logs) < 1000, \
        max(len(m.msg) for m in node_logs)
    # 200 MB of ids went through this process; it keeps well under that
    grown = rss_bytes(os.getpid()) - rss0
    assert grown < 120e6, grown


# ---------------------------------------------------------------- case 2: time limits
def test_time_limit_holds_during_the_nlp_build_and_keeps_the_warm_cache(harness):
    node = add_planner(harness)
    calls = Calls(harness)
    pid = node.solver.pid
    cold = calls.call("{request_id: cold-hopper, model: hopper, method: reference, "
                      "knots: 61, max_solve_time: 0.5}")
    assert cold.error_code == PlannedTrajectory.TIMEOUT, cold.error_msg
    # answered while the NLP was still being built, not after it (the build alone takes
    # several times the limit)
    assert "while the solver was being built" in cold.error_msg, cold.error_msg
    # the worker was not killed and finished the build: the same shape is not rebuilt
    assert node.solver.kills == 0 and node.solver.pid == pid
    # the next request of that shape waits for the build (it goes on) and is solved
    again = calls.call("{request_id: warm-hopper, model: hopper, method: reference, "
                       "knots: 61, max_solve_time: 30.0}")
    assert again.error_code in (PlannedTrajectory.NONE, PlannedTrajectory.TIMEOUT), \
        again.error_msg
    builds = calls.status()["worker"]["cache"]["builds"]
    assert builds >= 1
    third = calls.call("{request_id: warm-hopper-2, model: hopper, method: reference, "
                       "knots: 61, max_solve_time: 0.2}")
    assert third.error_code == PlannedTrajectory.TIMEOUT
    assert third.solver_status == "User_Requested_Stop"     # stopped in the solve, cached
    assert calls.status()["worker"]["cache"]["builds"] == builds
    assert node.solver.kills == 0 and node.solver.pid == pid
    # a cancel during a build is answered at once too (action)
    goal = calls.client.send_goal(message_from_yaml(
        PlanRequest, "{request_id: cancel-build, model: hopper, method: reference, "
                     "knots: 71}"), timeout=30.0)
    assert wait_until(lambda: calls.status().get("state") == "solving", 30.0)
    calls.client.cancel(goal)
    future = goal.get_result_async()
    assert wait_future(future, TIMEOUT)
    assert future.result().status == GoalStatus.STATUS_CANCELED
    # answered during the build, which goes on in the worker
    assert "while the solver was being built" in future.result().result.result.error_msg
    assert node.solver.kills == 0 and node.solver.pid == pid
    ok = calls.call("{request_id: after, model: block, method: reference, knots: 11}")
    assert ok.error_code == PlannedTrajectory.NONE


# ---------------------------------------------------------------- case 3: queued cancel
def test_a_queued_action_goal_canceled_ends_canceled_at_once(harness):
    add_planner(harness)
    calls = Calls(harness)
    client = calls.client
    # the complementarity form at 201 knots: ~2000 IPOPT iterations, many seconds
    long = calls.call_async("{request_id: long-ahead, model: block, method: erm, knots: 201, "
                            "contact_handling: erm-friction, "
                            "terrain: {friction_mean: 0.5, friction_sigma: 0.1}}")
    assert wait_until(lambda: calls.status().get("state") == "solving", 30.0)
    goal = client.send_goal(message_from_yaml(
        PlanRequest, "{request_id: queued-goal, model: block, method: reference}"),
        timeout=30.0)
    assert wait_until(lambda: "queued-goal" in calls.status().get("queued", []), 30.0)
    client.cancel(goal)
    future = goal.get_result_async()
    assert wait_future(future, 10.0)
    assert future.result().status == GoalStatus.STATUS_CANCELED
    assert future.result().result.result.error_code == PlannedTrajectory.CANCELED
    assert not long.done()                   # it was answered while the solve ahead runs
    assert wait_future(long, TIMEOUT)


# ---------------------------------------------------------------- case 4: plan checks
def test_the_simulator_refuses_plans_it_cannot_trust_with_a_report(harness, block_plan,
                                                                   tmp_path):
    out = tmp_path / "out"
    node = simulator(harness, out)
    reports = Inbox(harness.client, ReplayReport, "/erm_simulator/replay", LATCHED)
    pub = harness.client.create_publisher(PlannedTrajectory, "/erm_planner/trajectory",
                                          PLAN_QOS)
    n = block_plan.num_knots
    t = np.asarray(block_plan.time, dtype=float)
    tiny = t.copy()
    tiny[1] = 1e-5
    inf = t.copy()
    inf[-1] = np.inf
    back = t.copy()
    back[3] = back[2]
    long_request = message_from_yaml(PlanRequest, "{model: block, duration: 300}")
    bad = {
        "first-step-1e-5": ({"time": tiny.tolist()}, "steps must be equal"),
        "time-inf": ({"time": inf.tolist()}, "finite"),
        "not-increasing": ({"time": back.tolist()}, "strictly increasing"),
        "horizon-300s": ({"time": (t * 300.0).tolist(), "request": long_request},
                         "longer than the planner's limit"),
        "wrong-nq": ({"nq": 3}, "nq"),
        "short-u": ({"u": list(block_plan.u)[:-1]}, "u: expected"),
        "nan-q": ({"q": [float("nan")] + list(block_plan.q)[1:]}, "finite"),
        "too-many-knots": ({"num_knots": 5000}, "num_knots"),
        "id-too-long": ({"request_id": "y" * 10_000}, "request_id"),
    }
    for name, (changes, _) in bad.items():
        rid = changes.pop("request_id", name)
        pub.publish(copy_plan(block_plan, rid, **changes))
    pub.publish(copy_plan(block_plan, "good-one"))
    assert wait_until(lambda: sum(m.request_id == "good-one" for m in list(reports.messages))
                      >= 2 and sum(bool(m.error_msg) for m in list(reports.messages))
                      >= len(bad), TIMEOUT)
    refused = {m.request_id: m for m in reports.messages if m.error_msg}
    for name, (_, why) in bad.items():
        key = name if name != "id-too-long" else next(
            k for k in refused if k.startswith("yyy"))
        assert key in refused, (name, sorted(refused))
        assert why in refused[key].error_msg, (name, refused[key].error_msg)
        assert refused[key].mcap_path == ""
    assert all(len(k) <= conv.MAX_ID_CHARS for k in refused)
    good = [m for m in reports.messages if m.request_id == "good-one"]
    assert len(good) == 2 and all(not m.error_msg and m.mcap_path for m in good)
    # nothing was written for a refused plan: one file, the good plan's, and it is sound
    files = sorted(out.iterdir())
    assert [f.name for f in files] == [Path(good[0].mcap_path).name]
    assert summary_consistent(files[0]) == []
    assert node.refused == len(bad)
    assert n == 21


# ---------------------------------------------------------------- case 5: all replays fail
@pytest.mark.parametrize("how", ["raises", "diverges"])
def test_a_plan_whose_every_replay_fails_leaves_a_consistent_file(harness, block_plan,
                                                                  tmp_path, monkeypatch, how):
    real_replay = replay_module.replay

    def failing_replay(*args, **kwargs):
        if how == "raises":
            # no replay result at all: the markers' and reports' channels must not be
            # registered in the last chunk with no message, which mcap 1.6.0's
            # writer drops at finish while its summary lists them (what `mcap doctor`
            # reports); channels are registered with their first message
            raise RuntimeError("injected: this replay fails")
        # a replay that diverges at once: its state is not finite from the first step,
        # so none of its joint states or wrenches is written (and no channel may be
        # registered without a message)
        result = real_replay(*args, **kwargs)
        result.q = np.full_like(np.asarray(result.q, dtype=float), np.nan)
        return result

    monkeypatch.setattr(replay_module, "replay", failing_replay)
    out = tmp_path / "out"
    node = simulator(harness, out)
    pub = harness.client.create_publisher(PlannedTrajectory, "/erm_planner/trajectory",
                                          PLAN_QOS)
    pub.publish(copy_plan(block_plan, "all-fail"))
    assert wait_until(lambda: node.processed == 1, TIMEOUT)
    files = list(out.iterdir())
    assert len(files) == 1
    assert summary_consistent(files[0]) == []
    with open(files[0], "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        topics = sorted(c.topic for c in summary.channels.values())
        status = [m for m in reader.iter_metadata() if m.name == "recording"][0].metadata
    assert not any("/joint_states" in t or "/contact/" in t for t in topics), topics
    assert status["status"] == "complete"


# ---------------------------------------------------------------- case 6: file names
def test_recordings_are_named_uniquely_per_request_and_bounded(harness, block_plan,
                                                              tmp_path):
    out = tmp_path / "out"
    simulator(harness, out, frictions="0.5")
    reports = Inbox(harness.client, ReplayReport, "/erm_simulator/replay", LATCHED)
    pub = harness.client.create_publisher(PlannedTrajectory, "/erm_planner/trajectory",
                                          PLAN_QOS)
    long_id = "p3/" + "z" * 250
    ids = ["p2/collide", "p2?collide", long_id]
    for rid in ids:
        pub.publish(copy_plan(block_plan, rid))
    # the same id again (a new plan: another stamp) is a new file too, never an overwrite
    again = copy_plan(block_plan, "p2/collide")
    again.header.stamp.sec += 1
    pub.publish(again)
    assert wait_until(lambda: len(reports.messages) >= 4, TIMEOUT)
    paths = [Path(m.mcap_path) for m in reports.messages]
    assert len(set(paths)) == 4, paths
    for m in reports.messages:
        path = Path(m.mcap_path)
        assert path.exists() and len(path.name) <= 120, path.name
        with open(path, "rb") as f:
            meta = [r for r in make_reader(f).iter_metadata() if r.name == "erm_planner"][0]
        assert meta.metadata["request_id"] == m.request_id
        assert summary_consistent(path) == []
    assert {m.request_id for m in reports.messages} == set(ids)


# ---------------------------------------------------------------- case 7: control limits
def test_a_goal_beyond_the_actuator_limits_is_infeasible_naming_the_bound(harness):
    add_planner(harness)
    calls = Calls(harness)
    far = calls.call("{request_id: ten-km, model: block, method: reference, knots: 21, "
                     "duration: 1.0, goal_state: [10000.0, 0.5, 0.0, 0.0]}")
    assert far.error_code == PlannedTrajectory.INFEASIBLE, far.error_msg
    assert "control_limits" in far.error_msg and "2000" in far.error_msg, far.error_msg
    assert far.request.control_limits == [] or list(far.request.control_limits) == [2000.0]
    # a limit of the request's own: the plan keeps within it
    msg = message_from_yaml(PlanRequest, "{request_id: limited, model: block, "
                                              "method: reference, knots: 21}")
    msg.control_limits = [30.0]
    future = calls.service.call_async(PlanTrajectoryService.Request(request=msg))
    assert wait_future(future, TIMEOUT)
    limited = future.result().result
    assert limited.error_code == PlannedTrajectory.NONE, limited.error_msg
    assert max(abs(x) for x in limited.u) <= 30.0 + 1e-6
    free = calls.call("{request_id: free, model: block, method: reference, knots: 21}")
    assert free.error_code == PlannedTrajectory.NONE
    assert max(abs(x) for x in free.u) > 30.0        # the limit did bind above
    bad = message_from_yaml(PlanRequest, "{request_id: bad-limit, model: block}")
    bad.control_limits = [-1.0]
    future = calls.service.call_async(PlanTrajectoryService.Request(request=bad))
    assert wait_future(future, TIMEOUT)
    answer = future.result().result
    assert answer.error_code == PlannedTrajectory.INVALID_REQUEST
    assert "control_limits" in answer.error_msg


# ---------------------------------------------------------------- soak
@pytest.mark.slow
def test_soak_mixed_requests_bounded_memory_every_answer_once_valid_recordings(
        harness, tmp_path):
    """A few hundred mixed requests (all robots, varied shapes and ids, cancels, bad
    input) through both nodes: the worker's RSS ends under its cache budget plus a
    stated margin, every request is answered exactly once, every recording is valid."""
    from support.ros_harness import AnswerLog

    budget_mb, margin_mb = 60.0, 200.0      # margin: the worker's own libraries + IPOPT's
    node = add_planner(harness, solver_cache_mb=budget_mb, queue_depth=8)
    out = tmp_path / "soak"
    sim = simulator(harness, out, frictions="0.5", queue_depth=256)
    answers = AnswerLog(harness.client)
    reports = Inbox(harness.client, ReplayReport, "/erm_simulator/replay", LATCHED)
    calls = Calls(harness)
    rng = np.random.default_rng(13)
    requests = []
    for i in range(300):
        r = rng.random()
        rid = f"soak-{i:03d}" + rng.choice(["", "/a", "?b", " c", "-\u00e9", "/" + "w" * 200])
        if r < 0.78:
            knots = int(rng.integers(5, 40))
            goal = float(rng.uniform(0.5, 6.0))
            text = (f"{{request_id: '{rid}', model: block, method: reference, knots: {knots}, "
                    f"goal_state: [{goal:g}, 0.5, 0.0, 0.0]}}")
            kind = "block"
        elif r < 0.83:
            text = (f"{{request_id: '{rid}', model: cart, method: reference, "
                    f"knots: {int(rng.integers(8, 16))}}}")
            kind = "cart"
        elif r < 0.88:
            text = (f"{{request_id: '{rid}', model: hopper, method: reference, "
                    f"knots: {int(rng.integers(6, 12))}}}")
            kind = "hopper"
        elif r < 0.94:
            text = str(rng.choice([
                "{request_id: 'RID', model: block, terrain: {friction_mean: -1.0}}",
                "{request_id: 'RID', model: nope}",
                "{request_id: 'RID', model: block, knots: 1000000}",
                "{request_id: 'RID', model: hopper, knots: 1001}"])).replace("RID", rid)
            kind = "bad"
        else:
            text = (f"{{request_id: '{rid}', model: block, method: erm, knots: 41, "
                    "terrain: {friction_mean: 0.5, friction_sigma: 0.1}}")
            kind = "cancel"
        requests.append((rid, kind, text))
    worker_pid = node.solver.pid
    samples = [(0, rss_bytes(worker_pid), rss_bytes(os.getpid()))]
    t0 = time.monotonic()
    answered: dict[str, list] = {}
    pending = []
    for n, (rid, kind, text) in enumerate(requests, 1):
        if kind == "cancel":
            goal = calls.client.send_goal(message_from_yaml(PlanRequest, text),
                                          timeout=30.0)
            time.sleep(float(rng.uniform(0.0, 0.3)))
            calls.client.cancel(goal)
            future = goal.get_result_async()
            assert wait_future(future, TIMEOUT), rid
            answered.setdefault(rid, []).append(future.result().result.result)
        else:
            pending.append((rid, calls.call_async(text)))
        if len(pending) >= 6 or n == len(requests):
            for prid, future in pending:
                assert wait_future(future, TIMEOUT), prid
                answered.setdefault(prid, []).append(future.result().result)
            pending = []
        if n % 25 == 0:
            pid = node.solver.pid
            samples.append((n, rss_bytes(pid), rss_bytes(os.getpid())))
    elapsed = time.monotonic() - t0
    # every request answered exactly once (its call, and once on ~/trajectory)
    assert sorted(answered) == sorted(r[0] for r in requests)
    assert all(len(v) == 1 for v in answered.values())
    assert answers.wait_ids([r[0] for r in requests], 60.0) == set()
    # ~/trajectory is one reliable, ordered publisher: once a last request's answer is in,
    # any second answer to an earlier request would have arrived before it
    sentinel = calls.call("{request_id: soak-sentinel, model: block, knots: 11}")
    assert sentinel.error_code == PlannedTrajectory.NONE
    assert answers.wait_ids(["soak-sentinel"], 60.0) == set()
    assert all(answers.count(rid) == 1 for rid, _, _ in requests)
    codes = {}
    for rid, kind, _ in requests:
        code = conv.error_code_name(answered[rid][0].error_code)
        codes[code] = codes.get(code, 0) + 1
        if kind == "bad":
            assert answered[rid][0].error_code in (
                PlannedTrajectory.INVALID_TERRAIN, PlannedTrajectory.UNKNOWN_MODEL,
                PlannedTrajectory.INVALID_HORIZON, PlannedTrajectory.INVALID_REQUEST), rid
        elif kind in ("block", "cart", "hopper"):
            assert answered[rid][0].error_code in (
                PlannedTrajectory.NONE, PlannedTrajectory.BUSY), (rid, answered[rid][0].error_msg)
    successes = [rid for rid, _, _ in requests
                 if answered[rid][0].error_code == PlannedTrajectory.NONE]
    # every successful plan replayed and recorded, every recording valid
    assert wait_until(lambda: sum(not m.error_msg for m in list(reports.messages))
                      >= len(successes), 300.0), (len(reports.messages), len(successes))
    assert wait_until(lambda: sim.processed >= len(successes), 60.0)
    files = sorted(f for f in out.iterdir() if not f.name.startswith("soak-sentinel"))
    assert len(files) == len(successes)
    bad_files = {f.name: p for f in files if (p := summary_consistent(f))}
    assert bad_files == {}
    worker_rss = [s[1] for s in samples]
    cache = calls.status()["worker"]["cache"]
    record = {"requests": len(requests), "codes": codes, "seconds": round(elapsed, 1),
              "recordings": len(files), "cache": cache,
              "worker_rss_samples_mb": [round(r / 1e6) for r in worker_rss],
              "worker_rss_mb": {"start": round(worker_rss[0] / 1e6, 1),
                                "end": round(worker_rss[-1] / 1e6, 1),
                                "peak": round(max(worker_rss) / 1e6, 1)},
              "node_rss_mb": {"start": round(samples[0][2] / 1e6, 1),
                              "end": round(samples[-1][2] / 1e6, 1),
                              "peak": round(max(s[2] for s in samples) / 1e6, 1)}}
    print("SOAK", json.dumps(record))
    assert cache["bytes"] <= budget_mb * 1e6
    assert worker_rss[-1] <= (budget_mb + margin_mb) * 1e6, record
