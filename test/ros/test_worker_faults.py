"""Time limits, cancels, crashes and NaN: the planner node
solves in a worker process (erm_planner/service/solver_worker.py).

* max_solve_time (per request, or the node's parameter) ends a solve with TIMEOUT;
* an action cancel stops a running solve within a few IPOPT iterations;
* a worker that crashes (abort, segfault, exit) costs only its request, which gets
  SOLVER_FAILED; a queued request and the next ones are solved by a fresh worker;
* a worker that does not stop (hang) is killed stop_grace s after a cancel or its
  time limit; a Python error in the planner gives UNKNOWN and the worker goes on;
* a solve that meets NaN, or returns one, is NUMERICAL_ERROR and never a plan;
* the node killed with SIGKILL mid-solve leaves no worker behind.

Faults are injected by the test's own job function (support/faults.py: request ids
ending in '#fault=KIND' misbehave); the node's default job has no such hook.
"""
import os
import signal
import sys
from pathlib import Path

import numpy as np
import pytest
from action_msgs.msg import GoalStatus
from erm_planner.message_yaml import message_from_yaml
from erm_planner_msgs.msg import PlannedTrajectory, PlanRequest
from rclpy.parameter import Parameter
from trajectory_msgs.msg import JointTrajectory

from erm_planner.tools.client import wait_future, wait_until
from erm_planner.tools.launch import start_node, stop_node
from erm_planner.ros.qos import JOINT_TRAJECTORY_QOS
from support.faults import faulty_job
from support.figures import record_figures
from support.ros_harness import Inbox, NodeHarness, PlannerCalls, add_planner, test_domain_id

CHEAP = "{request_id: '%s', model: block, method: reference, knots: 11}"
CHEAP_WITHIN = "{request_id: '%s', model: block, method: reference, knots: 11, max_solve_time: %g}"
IN_TIME_LIMIT = 60.0        # s: a limit the cheap solve meets under any load
# a long solve (the block reference, ~20 iterations, then ~2700 ERM iterations)
# the complementarity form of the block ERM: ~700 IPOPT iterations, a few seconds
LONG = ("{request_id: '%s', model: block, method: erm, contact_handling: erm-friction, "
        "terrain: {friction_mean: 0.5, friction_sigma: 0.1}}")
ERM = ("{request_id: '%s', model: block, method: erm, knots: %d, "
       "contact_handling: erm-friction, "
       "terrain: {friction_mean: 0.5, friction_sigma: 0.1}%s}")
TIMEOUT = 120.0


Calls = PlannerCalls


def test_time_limits_per_request_and_per_node_give_timeout(harness):
    node = add_planner(harness, max_solve_time=0.5)
    calls = Calls(harness)
    own = calls.call(ERM % ("own-limit", 101, ", max_solve_time: 0.4"))
    assert own.error_code == PlannedTrajectory.TIMEOUT, own.error_msg
    assert own.request.max_solve_time == pytest.approx(0.4)
    node_default = calls.call(ERM % ("node-limit", 101, ""))
    assert node_default.error_code == PlannedTrajectory.TIMEOUT, node_default.error_msg
    assert node_default.request.max_solve_time == pytest.approx(0.5)
    for answer in (own, node_default):
        # stopped by the library at an iteration, or (a cold shape, whose build takes long) by the
        # worker while the NLP was still being built
        assert (answer.solver_status == "User_Requested_Stop" and "timeout" in answer.error_msg
                or "while the solver was being built" in answer.error_msg), answer.error_msg
    state = calls.status()
    assert state["worker"]["kills"] == 0       # the solver stopped itself at its deadline
    # A request with a limit it can meet is solved as usual, the limit its own or the
    # node's. 0.5 s is not such a limit on a loaded machine (4-7 jobs on 2 cores: a cold
    # 11-knot build and solve, beside the ERM builds the timeouts above left running in
    # the worker, took longer), so the in-time requests run under 60 s: met under any
    # load, and still a limit in force (echoed), its own above the node's 0.5 s.
    own_in_time = calls.call(CHEAP_WITHIN % ("in-time-own", IN_TIME_LIMIT))
    assert own_in_time.error_code == PlannedTrajectory.NONE, own_in_time.error_msg
    assert own_in_time.request.max_solve_time == pytest.approx(IN_TIME_LIMIT)
    node.set_parameters([Parameter("max_solve_time", value=IN_TIME_LIMIT)])
    node_in_time = calls.call(CHEAP % "in-time-node")
    assert node_in_time.error_code == PlannedTrajectory.NONE, node_in_time.error_msg
    assert node_in_time.request.max_solve_time == pytest.approx(IN_TIME_LIMIT)


def test_action_cancel_stops_the_solve_within_a_few_iterations(harness):
    add_planner(harness, feedback_min_period=0.0)      # feedback per iteration: counted
    calls = Calls(harness)
    client = calls.client
    feedback = []
    goal = client.send_goal(message_from_yaml(PlanRequest, ERM % ("to-cancel", 101, "")),
                            on_feedback=feedback.append, timeout=30.0)
    # cancel in the ERM stage (stage 1), a few iterations in
    assert wait_until(lambda: any(f.relaxation_stage == 1 and f.iteration >= 3
                                  for f in list(feedback)), TIMEOUT)
    seen = list(feedback)
    reference_iterations = max(f.iteration for f in seen if f.relaxation_stage == 0)
    at_cancel = reference_iterations + max(f.iteration for f in seen if f.relaxation_stage == 1)
    client.cancel(goal)
    future = goal.get_result_async()
    assert wait_future(future, TIMEOUT)
    assert future.result().status == GoalStatus.STATUS_CANCELED
    result = future.result().result.result
    assert result.error_code == PlannedTrajectory.CANCELED
    # Iterations the solver ran after the node passed the cancel on (the node counts
    # the progress reports between its cancel and the result: exact, whatever the load).
    in_worker = calls.status()["worker"]["last_cancel_iterations"]
    assert in_worker is not None and in_worker <= 3, in_worker
    # Seen from the client (its last feedback lags behind on a busy machine, so this
    # is only reported): IPOPT's count of the converged first stage can be one less
    # than its last reported iteration number, hence max(0, .).
    seen_by_client = max(0, result.iterations - at_cancel)
    assert result.iterations < 1000                  # far from a full ERM solve
    record_figures("cancel", iterations_after_cancel=in_worker,
                   iterations_after_cancel_seen_by_client=seen_by_client)


def test_worker_crashes_cost_only_their_request(harness):
    node = add_planner(harness, job_function=faulty_job)
    calls = Calls(harness)
    assert calls.call(CHEAP % "warm-up").error_code == PlannedTrajectory.NONE
    pids = [calls.status()["worker"]["pid"]]
    crashes = {"abort": "SIGABRT", "segfault": "SIGSEGV", "exit": "exit code 3"}
    for kind, how in crashes.items():
        # the crash comes at progress report 200 of a long solve (in its ERM stage,
        # ~1 s in): the next request is queued behind it by then
        crash_id = f"crash-{kind}#fault={kind}@200"
        crash = calls.call_async(LONG % crash_id)
        assert wait_until(lambda crash=crash, crash_id=crash_id: crash.done() or (
            node.broker.running is not None and node.broker.running.request_id == crash_id),
            TIMEOUT)
        queued = calls.call_async(CHEAP % f"after-{kind}")
        assert wait_future(crash, TIMEOUT) and wait_future(queued, TIMEOUT)
        crashed, survivor = crash.result().result, queued.result().result
        assert crashed.error_code == PlannedTrajectory.SOLVER_FAILED, crashed.error_msg
        assert "worker process died" in crashed.error_msg and how in crashed.error_msg
        assert crashed.num_knots == 0
        assert survivor.error_code == PlannedTrajectory.NONE, survivor.error_msg
        worker = calls.status()["worker"]
        assert worker["alive"] and worker["pid"] not in pids
        pids.append(worker["pid"])
    # a Python error in the planner: UNKNOWN, and the same worker goes on
    error = calls.call(CHEAP % "py-error#fault=exception")
    assert error.error_code == PlannedTrajectory.UNKNOWN and "injected fault" in error.error_msg
    state = calls.status()
    assert state["worker"]["pid"] == pids[-1]
    assert state["worker"]["crashes"] == len(crashes) and state["worker"]["starts"] == 4
    # the worker's solver cache stays warm across requests: same shape, no new build
    builds = node.solver_builds
    assert builds >= 1
    assert calls.call(CHEAP % "still-fine").error_code == PlannedTrajectory.NONE
    assert node.solver_builds == builds
    record_figures("crashes", worker_crashes_survived=len(crashes),
                   crash_kinds=sorted(crashes), python_errors_survived=1)


@pytest.mark.slow
def test_a_stuck_solver_is_killed_on_cancel_and_on_its_time_limit(harness):
    add_planner(harness, job_function=faulty_job, stop_grace=0.5, feedback_min_period=0.0)
    calls = Calls(harness)
    feedback = []
    goal = calls.client.send_goal(message_from_yaml(PlanRequest, CHEAP % "stuck#fault=hang"),
                                  on_feedback=feedback.append, timeout=30.0)
    assert wait_until(lambda: len(feedback) >= 2, TIMEOUT)
    calls.client.cancel(goal)
    future = goal.get_result_async()
    assert wait_future(future, TIMEOUT)
    assert future.result().status == GoalStatus.STATUS_CANCELED
    canceled = future.result().result.result
    assert canceled.error_code == PlannedTrajectory.CANCELED and "killed" in canceled.error_msg

    timed = calls.call("{request_id: 'stuck-timed#fault=hang', model: block, knots: 11, "
                       "max_solve_time: 0.5}")
    assert timed.error_code == PlannedTrajectory.TIMEOUT and "killed" in timed.error_msg
    state = calls.status()
    assert state["worker"]["kills"] == 2
    assert calls.call(CHEAP % "after-kills").error_code == PlannedTrajectory.NONE
    record_figures("stuck", stuck_workers_killed=2)


def test_nan_is_numerical_error_and_never_a_plan(harness):
    add_planner(harness, job_function=faulty_job)
    calls = Calls(harness)
    joints = Inbox(harness.client, JointTrajectory, "/erm_planner/block/joint_trajectory",
                   JOINT_TRAJECTORY_QOS)
    meets_nan = calls.call(CHEAP % "nan-in#fault=nan")
    assert meets_nan.error_code == PlannedTrajectory.NUMERICAL_ERROR, meets_nan.error_msg
    assert meets_nan.solver_status == "Invalid_Number_Detected"
    returns_nan = calls.call(CHEAP % "nan-out#fault=nan-result")
    assert returns_nan.error_code == PlannedTrajectory.NUMERICAL_ERROR, returns_nan.error_msg
    assert returns_nan.solver_status == "Solve_Succeeded" and "NaN" in returns_nan.error_msg
    for answer in (meets_nan, returns_nan):
        assert answer.num_knots == 0 and len(answer.q) == 0 and len(answer.u) == 0
    good = calls.call(CHEAP % "finite")
    assert good.error_code == PlannedTrajectory.NONE and np.all(np.isfinite(good.q))
    # only the good plan went out as a JointTrajectory
    assert joints.wait_for(lambda m: len(m.points) == 11, 30.0) is not None
    assert len(joints.messages) == 1
    record_figures("nan", nan_solves_refused=2)


def test_thread_isolation_still_solves(harness):
    node = add_planner(harness, solver_isolation="thread")
    calls = Calls(harness)
    assert calls.call(CHEAP % "in-thread").error_code == PlannedTrajectory.NONE
    assert calls.status()["worker"]["isolation"] == "thread"
    assert node.solver_builds >= 1


def test_shutdown_cancels_the_solve_and_stops_the_worker(harness):
    node = add_planner(harness)
    calls = Calls(harness)
    feedback = []
    goal = calls.client.send_goal(message_from_yaml(PlanRequest, ERM % ("at-exit", 101, "")),
                                  on_feedback=feedback.append, timeout=30.0)
    assert wait_until(lambda: len(feedback) > 0, TIMEOUT)
    worker = node.solver._process
    node.stop()
    future = goal.get_result_async()
    assert wait_future(future, 30.0)
    result = future.result().result.result
    assert result.error_code == PlannedTrajectory.CANCELED and "shutting down" in result.error_msg
    assert not worker.is_alive()


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:   # a zombie child of this process is not alive either
        return Path(f"/proc/{pid}/stat").read_text().split()[2] != "Z"
    except OSError:
        return False


@pytest.mark.slow
def test_a_killed_node_leaves_no_worker_behind(tmp_path):
    test_domain_id()
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = start_node("planner_node", [], tmp_path / "planner_node.log", env)
    harness = NodeHarness()
    try:
        calls = Calls(harness)
        # a service round trip first: the node in the other process is discovered both
        # ways before the goal is sent (a goal sent on the heels of wait_for_server can
        # lose its response to discovery still under way)
        assert "worker" in calls.status()
        feedback = []
        calls.client.send_goal(message_from_yaml(PlanRequest, ERM % ("orphan", 101, "")),
                               on_feedback=feedback.append, timeout=30.0)
        assert wait_until(lambda: len(feedback) > 0, TIMEOUT)
        pid = calls.status()["worker"]["pid"]
        assert _alive(pid)
        proc.send_signal(signal.SIGKILL)
        proc.wait(30)
        assert wait_until(lambda: not _alive(pid), 30.0), "the worker outlived its node"
    finally:
        harness.close()
        if proc.poll() is None:
            stop_node(proc)
    record_figures("orphans", node_sigkills=1, orphaned_workers_left=0)


def test_a_script_without_a_main_guard_is_not_run_again_by_the_worker(tmp_path):
    """spawn / forkserver children import the parent's __main__: the worker must not
    (a script creating a node without `if __name__ == "__main__"` would run twice)."""
    import subprocess

    script = tmp_path / "unguarded.py"
    script.write_text(
        "from erm_planner.planner import PlanRequest\n"
        "from erm_planner.request import resolve_request\n"
        "from erm_planner.service.solver_worker import ProcessSolver\n"
        "print('top-level code ran', flush=True)\n"
        "solver = ProcessSolver()\n"
        "out = solver.solve(resolve_request(PlanRequest(knots=11)))\n"
        "print('status', out.result.status, flush=True)\n"
        "solver.close()\n")
    done = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stdout + done.stderr
    assert done.stdout.count("top-level code ran") == 1
    assert "status success" in done.stdout
