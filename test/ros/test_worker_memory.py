"""The planner's memory budget holds for what its solver worker really holds.

Through the real nodes (in-process, over DDS). The worker's resident memory is read
here, from /proc/<pid>/statm of the pid ~/status names, never from the cache's own
count:

* a worker still above its budget with its cache emptied is replaced between jobs:
  every request (the queued ones too) answered once, the replacement counted in
  ~/status and logged on /rosout;
* (slow) 150 block shapes and a few hopper shapes through a small budget: after every
  answer the worker's RSS is within the budget above its baseline (its RSS when it
  started, before any request), every request answered exactly once;
* ~/status reports the measured memory beside the cache's count and the budget, and
  the node's own memory with what it keeps.
"""
import json
import os

import pytest
from erm_planner.message_yaml import message_from_yaml
from erm_planner_msgs.msg import PlannedTrajectory
from rcl_interfaces.msg import Log
from rclpy.qos import QoSDurabilityPolicy, QoSHistoryPolicy, QoSProfile, QoSReliabilityPolicy

from erm_planner.tools.client import wait_future, wait_until
from support.figures import record_figures
from support.ros_harness import AnswerLog, Inbox, PlannerCalls, add_planner

TIMEOUT = 180.0
ROSOUT_QOS = QoSProfile(depth=1000, history=QoSHistoryPolicy.KEEP_LAST,
                        reliability=QoSReliabilityPolicy.RELIABLE,
                        durability=QoSDurabilityPolicy.VOLATILE)
BLOCK = "{request_id: '%s', model: block, method: reference, knots: %d}"
HOPPER = "{request_id: '%s', model: hopper, method: reference, knots: %d, max_solve_time: 3.0}"
BUILT_LATE = "while the solver was being built"   # answered during a build that goes on


def rss_bytes(pid: int) -> int:
    """The resident memory of process ``pid``, as the system counts it."""
    with open(f"/proc/{pid}/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


def answered_once(answers: AnswerLog, calls: PlannerCalls, ids) -> bool:
    """Each id answered once on ~/trajectory (checked after a sentinel answer: the topic
    is one reliable, ordered publisher, so a second answer would have come before it)."""
    sentinel = calls.call(BLOCK % ("sentinel", 10))
    assert sentinel.error_code == PlannedTrajectory.NONE, sentinel.error_msg
    assert answers.wait_ids(list(ids) + ["sentinel"], 60.0) == set()
    return all(answers.count(i) == 1 for i in ids)


def test_worker_above_its_budget_with_an_empty_cache_is_recycled_between_jobs(harness):
    # 8 MB: each block shape's solver fits (its estimate ~4 MB), but after any job the
    # worker holds more (the model, IPOPT's libraries paged in): it is recycled each time
    budget_mb = 8.0
    node = add_planner(harness, solver_cache_mb=budget_mb, queue_depth=4)
    logs = Inbox(harness.client, Log, "/rosout", ROSOUT_QOS)
    answers = AnswerLog(harness.client)
    calls = PlannerCalls(harness)
    first_pid = calls.status()["worker"]["pid"]
    ids = [f"recycle-{k}" for k in range(10, 15)]
    # one solving, four queued behind it while the workers are replaced
    futures = [calls.call_async(BLOCK % (rid, k)) for rid, k in zip(ids, range(10, 15))]
    for rid, future in zip(ids, futures):
        assert wait_future(future, TIMEOUT), rid
        answer = future.result().result
        assert answer.error_code == PlannedTrajectory.NONE, (rid, answer.error_msg)
        assert answer.request_id == rid
    assert answered_once(answers, calls, ids)
    worker = calls.status()["worker"]
    solved = len(ids) + 1                                   # and the sentinel
    assert worker["recycles"] == solved, worker
    assert worker["starts"] == solved + 1 and worker["crashes"] == 0 and worker["kills"] == 0
    assert worker["alive"] and worker["pid"] != first_pid
    assert worker["memory"]["recycles"] == solved
    assert worker["memory"]["budget_bytes"] == int(budget_mb * 1e6)
    assert node.solver.recycles == solved
    recycled = [m for m in logs.wait_count(lambda m: "recycled" in m.msg, solved, 30.0)]
    assert len(recycled) == solved, [m.msg for m in recycled]
    assert all("solver_cache_mb" in m.msg and m.level == Log.WARN for m in recycled)


def test_status_reports_measured_memory_beside_the_cache_count_and_the_budget(harness):
    add_planner(harness, solver_cache_mb=200.0, action_result_timeout=5.0)
    calls = PlannerCalls(harness)
    assert calls.call(BLOCK % ("status-1", 21)).error_code == PlannedTrajectory.NONE
    state = calls.status()
    worker = state["worker"]
    memory, cache = worker["memory"], worker["cache"]
    assert memory["budget_bytes"] == 200_000_000 and cache["max_bytes"] == 200_000_000
    assert cache["entries"] >= 1 and cache["bytes"] > 0
    # after its last job: measured, what it holds above its baseline, within the budget
    assert memory["held_bytes"] == memory["rss_bytes"] - memory["baseline_bytes"]
    assert 0 < memory["held_bytes"] <= memory["budget_bytes"]
    assert memory["over_budget"] is False
    # read now from outside, equal to what the system says (the worker is idle)
    assert abs(memory["rss_now_bytes"] - rss_bytes(worker["pid"])) < 2_000_000
    # the report's figure is a measurement of this process: the worker measured it just
    # before it sent its reply (pickling the plan and ending the job's thread then take
    # a few MB more that the allocator may keep), so the idle worker holds at least
    # that much and at most a few MB more
    assert -2e6 <= memory["rss_now_bytes"] - memory["rss_bytes"] <= 8e6, memory
    assert memory["allocator"].startswith("glibc") == memory["returns_freed_memory"]
    node = state["node"]
    assert node["rss_bytes"] > 0 and node["action_result_timeout"] == 5.0
    # an action goal's result is kept for action_result_timeout, then dropped
    from erm_planner_msgs.msg import PlanRequest

    goal = calls.client.send_goal(message_from_yaml(PlanRequest, BLOCK % ("goal-1", 21)),
                                  timeout=30.0)
    future = goal.get_result_async()
    assert wait_future(future, TIMEOUT)
    assert calls.status()["node"]["action_results_kept"] == 1
    assert wait_until(lambda: calls.status()["node"]["action_results_kept"] == 0, 60.0,
                      interval=0.5)


@pytest.mark.slow
def test_many_shapes_worker_memory_stays_within_budget_every_request_answered_once(harness):
    """150 block shapes (knots 10..159) and three hopper shapes (each bounded by
    max_solve_time 3 s), two requests at a time, through a 60 MB budget. After each
    pair is answered, the worker's RSS (read here from /proc) is at most its baseline
    plus the budget. The baseline: the RSS of the worker when it started, before any
    request (the interpreter with numpy, CasADi and the library: what solver_cache_mb
    does not count); for a recycled worker the baseline it reports, if higher."""
    budget_mb = 60.0
    budget = budget_mb * 1e6
    add_planner(harness, solver_cache_mb=budget_mb, queue_depth=4)
    answers = AnswerLog(harness.client)
    calls = PlannerCalls(harness, timeout=TIMEOUT)
    pid = calls.status()["worker"]["pid"]
    baseline = rss_bytes(pid)
    shapes = [(f"mem-block-{k}", BLOCK % (f"mem-block-{k}", k)) for k in range(10, 160)]
    hoppers = [(f"mem-hopper-{k}", HOPPER % (f"mem-hopper-{k}", k)) for k in (11, 16, 21)]
    # the hoppers among the blocks, then blocks again behind them
    sequence = shapes[:100] + hoppers + shapes[100:]
    timeline, over, answered = [], [], {}
    for i in range(0, len(sequence), 2):
        pair = sequence[i:i + 2]
        futures = [(rid, calls.call_async(text)) for rid, text in pair]
        built_late = False
        for rid, future in futures:
            assert wait_future(future, TIMEOUT), rid
            answered.setdefault(rid, []).append(future.result().result)
            built_late |= BUILT_LATE in future.result().result.error_msg
        worker = calls.status()["worker"]
        rss = rss_bytes(worker["pid"])
        reported = (worker.get("memory") or {}).get("baseline_bytes")
        if reported:
            baseline = max(baseline, reported)
        timeline.append({"requests": i + len(pair), "rss_mb": round(rss / 1e6, 1),
                         "cache_entries": worker["cache"].get("entries"),
                         "cache_counted_mb": round(worker["cache"].get("bytes", 0) / 1e6, 1),
                         "recycles": worker.get("recycles")})
        # a build that goes on after its answer belongs to the next job
        if rss > baseline + budget and not built_late:
            over.append((pair[-1][0], round(rss / 1e6, 1)))
    ids = [rid for rid, _ in sequence]
    assert sorted(answered) == sorted(ids)
    assert all(len(v) == 1 for v in answered.values())
    for rid in ids:
        answer = answered[rid][0]
        allowed = (PlannedTrajectory.NONE, PlannedTrajectory.TIMEOUT) if "hopper" in rid \
            else (PlannedTrajectory.NONE,)
        assert answer.error_code in allowed, (rid, answer.error_msg)
    assert answered_once(answers, calls, ids)
    worker = calls.status()["worker"]
    record = {"budget_mb": budget_mb, "baseline_mb": round(baseline / 1e6, 1),
              "peak_rss_mb": max(t["rss_mb"] for t in timeline),
              "recycles": worker.get("recycles"), "timeline": timeline}
    print("MEMORY", json.dumps(record))
    record_figures("memory_budget", **{k: v for k, v in record.items() if k != "timeline"})
    assert over == [], (over, record)
    assert worker["memory"]["budget_bytes"] == int(budget)
