"""The request broker (erm_planner/service/broker.py) without ROS or DDS.

Plain Python threads submit requests to a RequestBroker in front of the real solvers:
a ThreadSolver with the session's Planner, or the real solver worker process
(ProcessSolver). Covered: every submitted request gets exactly one answer, BUSY when
the queue is full, DUPLICATE_REQUEST for an id queued or being solved, a canceled
queued job is answered CANCELED at once, a canceled running job stops, and stop().
"""
import sys
import threading

import numpy as np
import pytest

from erm_planner.outcome import Outcome
from erm_planner.request import PlanRequest
from erm_planner.service.broker import Answer, RequestBroker, WorkQueue
from erm_planner.service.solver_worker import ProcessSolver, ThreadSolver

CHEAP = dict(model="block", method="reference", knots=11)
# Slow on purpose (tens of seconds): it runs until the test cancels it.
LONG = dict(model="block", method="erm", knots=201, friction_mean=0.5, friction_sigma=0.1,
            contact_handling="erm-friction")
TIMEOUT = 120.0


class AnswerSink:
    """The broker's on_answer: records every call (one per job, or the test fails)."""

    def __init__(self):
        self.lock = threading.Lock()
        self.calls: list[tuple[str, Outcome]] = []

    def __call__(self, job, answer: Answer):
        assert isinstance(answer, Answer) and isinstance(answer.outcome, Outcome)
        with self.lock:
            self.calls.append((job.request_id, answer.outcome))
        return f"reply to {job.request_id}"

    def count(self, request_id: str) -> int:
        with self.lock:
            return sum(1 for rid, _ in self.calls if rid == request_id)


@pytest.fixture
def make_broker(planner):
    brokers = []

    def make(queue_depth: int = 2, solver=None, **kwargs):
        sink = AnswerSink()
        broker = RequestBroker(solver if solver is not None else ThreadSolver(planner),
                               queue_depth=queue_depth, on_answer=sink, **kwargs)
        brokers.append(broker.start())
        return broker, sink

    yield make
    for broker in brokers:
        broker.stop()


def submit(broker, request_id: str, fields: dict, **job_kwargs):
    job = broker.new_job(request_id, "test", **job_kwargs)
    return broker.submit(job, PlanRequest(request_id=job.request_id, **fields))


def start_long(broker, request_id: str = "long"):
    """Submit the long solve and wait until the solver reports its first iteration."""
    started = threading.Event()
    job = submit(broker, request_id, LONG, on_progress=lambda p, elapsed: started.set())
    assert job.accepted
    assert started.wait(TIMEOUT), "the long solve did not start"
    assert broker.running is job
    return job


def test_every_submitted_request_gets_exactly_one_answer(make_broker):
    broker, sink = make_broker(queue_depth=2)
    jobs, lock = [], threading.Lock()

    def client(n: int):
        for i in range(5):
            job = submit(broker, f"c{n}-{i}", CHEAP)
            with lock:
                jobs.append(job)

    threads = [threading.Thread(target=client, args=(n,)) for n in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(TIMEOUT)
    assert len(jobs) == 40
    for job in jobs:
        assert job.wait(TIMEOUT), f"{job.request_id} was never answered"
    assert broker.idle()
    for job in jobs:
        assert job.answers == 1 and sink.count(job.request_id) == 1, job.request_id
        assert job.reply == f"reply to {job.request_id}"
        assert job.answer.outcome in (Outcome.SUCCESS, Outcome.BUSY)
        assert job.answer.refused == (job.answer.outcome is Outcome.BUSY)
    outcomes = [job.answer.outcome for job in jobs]
    assert Outcome.SUCCESS in outcomes
    assert broker.received == broker.answered == len(jobs) == len(sink.calls)
    assert sum(broker.outcomes.values()) == len(jobs)
    # An empty id gets one assigned, and an invalid request is refused at once.
    job = submit(broker, "", dict(CHEAP, friction_sigma=-0.1))
    assert job.done.is_set() and job.request_id.startswith("req-")
    assert job.answer.outcome is Outcome.INVALID_TERRAIN and "friction_sigma" in job.answer.message


@pytest.mark.heavy
def test_busy_and_duplicate_while_a_solve_runs(make_broker):
    broker, sink = make_broker(queue_depth=1)
    long = start_long(broker)

    queued = submit(broker, "queued", CHEAP)
    assert queued.accepted and broker.queued == ["queued"]
    busy = submit(broker, "one-too-many", CHEAP)
    assert busy.done.is_set(), "BUSY must be answered at once"
    assert busy.answer.outcome is Outcome.BUSY and "queue" in busy.answer.message
    for request_id in ("long", "queued"):          # the running one and the queued one
        dup = submit(broker, request_id, CHEAP)
        assert dup.done.is_set() and dup.answer.outcome is Outcome.DUPLICATE_REQUEST
        assert request_id in dup.answer.message
    assert not long.done.is_set() and broker.running is long

    assert broker.cancel(long)
    assert long.wait(TIMEOUT) and long.answer.outcome is Outcome.CANCELED
    assert queued.wait(TIMEOUT) and queued.answer.outcome is Outcome.SUCCESS
    # Once answered, an id may be used again.
    again = submit(broker, "long", CHEAP)
    assert again.wait(TIMEOUT) and again.answer.outcome is Outcome.SUCCESS
    assert sink.count("long") == 3 and sink.count("queued") == 2   # (with the duplicates)
    assert broker.received == broker.answered == 6


@pytest.mark.heavy
def test_cancel_of_a_queued_job_is_answered_at_once(make_broker):
    broker, sink = make_broker(queue_depth=2)
    long = start_long(broker)
    queued = submit(broker, "queued", CHEAP)
    assert queued.accepted and not queued.done.is_set()

    assert broker.cancel(queued)
    assert queued.done.is_set(), "a canceled queued job must be answered at once"
    assert queued.answer.outcome is Outcome.CANCELED and queued.answer.result is None
    assert broker.queued == [] and broker.running is long and not long.done.is_set()
    assert not broker.cancel(queued)                  # already answered: nothing to do
    # its id is free again at once
    again = submit(broker, "queued", CHEAP)
    assert again.accepted

    assert broker.cancel(long)
    assert long.wait(TIMEOUT) and long.answer.outcome is Outcome.CANCELED
    assert again.wait(TIMEOUT) and again.answer.outcome is Outcome.SUCCESS
    assert sink.count("queued") == 2 and sink.count("long") == 1


@pytest.mark.skipif(sys.platform != "linux", reason="forkserver worker")
@pytest.mark.heavy
def test_cancel_of_a_running_job_in_the_worker_process(make_broker):
    solver = ProcessSolver("forkserver", stop_grace=5.0)
    broker, sink = make_broker(queue_depth=2, solver=solver)
    long = start_long(broker)
    pid = solver.pid
    assert pid is not None and solver.alive()

    assert broker.cancel(long)
    assert long.wait(TIMEOUT), "the canceled solve did not end"
    assert long.answer.outcome is Outcome.CANCELED
    assert long.answer.result is not None                    # stopped by the solver itself
    assert solver.kills == 0 and solver.crashes == 0 and solver.pid == pid
    assert solver.last_cancel_iterations is not None and solver.last_cancel_iterations <= 10
    # the same worker solves the next request
    after = submit(broker, "after", CHEAP)
    assert after.wait(TIMEOUT) and after.answer.outcome is Outcome.SUCCESS
    assert solver.pid == pid and sink.count("long") == 1


@pytest.mark.heavy
def test_stop_cancels_the_running_and_the_queued_jobs(make_broker):
    broker, sink = make_broker(queue_depth=2)
    long = start_long(broker)
    queued = submit(broker, "queued", CHEAP)
    broker.stop()
    assert long.done.is_set() and queued.done.is_set()
    assert long.answer.outcome is Outcome.CANCELED
    assert queued.answer.outcome is Outcome.CANCELED
    assert "shutting down" in queued.answer.message
    late = submit(broker, "late", CHEAP)
    assert late.done.is_set() and late.answer.outcome is Outcome.CANCELED
    assert all(sink.count(i) == 1 for i in ("long", "queued", "late"))


def test_work_queue_serves_in_order_refuses_when_full_and_hands_back_the_queued():
    """The queue the broker and the simulator node share: FIFO on one worker thread,
    FULL when ``depth`` items wait behind a running one, an item's exception logged
    without stopping the worker, STOPPING after stop(), which returns what was queued."""
    release = threading.Event()
    handled, finished, logged = [], [], []

    def handle(item):
        if item == "first":
            release.wait(TIMEOUT)
        if item == "bad":
            raise RuntimeError("a bad item")
        handled.append(item)
        return item.upper()

    queue = WorkQueue(handle, depth=2, name="test_queue",
                      finish=lambda item, value: finished.append((item, value)),
                      log=lambda level, text: logged.append((level, text)))
    queue.start()
    assert queue.put("first") is None
    assert wait_for(lambda: queue.running == "first")
    assert queue.put("bad") is None and queue.put("second") is None
    assert queue.put("third") is WorkQueue.FULL              # two wait behind "first"
    assert queue.put("other", admit=lambda item: "refused by admit") == "refused by admit"
    release.set()
    assert wait_for(queue.idle)
    assert handled == ["first", "second"]
    assert finished == [("first", "FIRST"), ("bad", None), ("second", "SECOND")]
    assert logged and logged[0][0] == "error" and "a bad item" in logged[0][1]
    release.clear()
    assert queue.put("first") is None
    assert wait_for(lambda: queue.running == "first")
    assert queue.put("left") is None
    threading.Timer(0.2, release.set).start()
    assert queue.stop(TIMEOUT) == ["left"]                   # not handled: handed back
    assert queue.put("late") is WorkQueue.STOPPING
    assert handled == ["first", "second", "first"]


def wait_for(predicate, timeout: float = TIMEOUT) -> bool:
    done = threading.Event()
    deadline = timeout
    while deadline > 0:
        if predicate():
            return True
        done.wait(0.01)
        deadline -= 0.01
    return False


def test_the_gains_are_computed_in_the_solver_worker_after_the_answer(planner):
    """A job made with gains=True: the worker process solves it, answers, then computes
    the plan's TVLQR gains, which reach on_gains after the answer (job.done is set by
    then); they are the gains of the answered plan (tvlqr here, in the test process)."""
    from erm_planner.simulation.tracking import tvlqr

    events, gains_of = [], {}

    def on_answer(job, answer):
        events.append(("answer", job.request_id))

    def on_gains(job, gains, why_not):
        events.append(("gains", job.request_id, job.done.is_set()))
        gains_of[job.request_id] = (gains, why_not)

    # room for all three jobs even before the worker takes the first one
    broker = RequestBroker(ProcessSolver(), queue_depth=3, on_answer=on_answer,
                           on_gains=on_gains).start()
    try:
        jobs = []
        for rid, fields in (("with-gains", CHEAP), ("on-a-profile", dict(
                CHEAP, terrain_profile={"x": [-5.0, 10.0], "height_mean": 0.0,
                                        "height_sigma": 0.0, "friction_mean": 0.5,
                                        "friction_sigma": 0.0}))):
            job = broker.new_job(rid, "test", gains=True)
            jobs.append(broker.submit(job, PlanRequest(request_id=rid, **fields)))
        without = broker.new_job("without-gains", "test")
        broker.submit(without, PlanRequest(request_id="without-gains", **CHEAP))
        assert without.wait(TIMEOUT) and all(job.wait(TIMEOUT) for job in jobs)
    finally:
        broker.stop()
    assert all(job.answer.outcome is Outcome.SUCCESS for job in jobs + [without])
    assert [e for e in events if e[0] == "gains"] == [("gains", "with-gains", True),
                                                      ("gains", "on-a-profile", True)]
    assert events.index(("answer", "with-gains")) < events.index(("gains", "with-gains", True))
    gains, why_not = gains_of["with-gains"]
    expected = tvlqr(jobs[0].answer.result, planner.model("block"))
    assert why_not == "" and gains.K.shape == expected.K.shape == (10, 1, 4)
    np.testing.assert_allclose(gains.K, expected.K, rtol=1e-9, atol=1e-12)
    gains, why_not = gains_of["on-a-profile"]
    assert gains is None and "terrain profile" in why_not


def test_faults_come_from_the_job_function_a_test_supplies(make_broker, planner):
    """The solvers run the job function they are given (here the tests' faulty_job, in
    the worker process and on a thread); the default job has no fault hook, so a
    request id with a fault marker is solved like any other."""
    from pathlib import Path

    import erm_planner
    from support.faults import faulty_job

    broken = "py-error#fault=exception"
    for solver in (ProcessSolver(job_function=faulty_job),
                   ThreadSolver(planner, job_function=faulty_job)):
        broker, _ = make_broker(solver=solver)
        job = submit(broker, broken, CHEAP)
        assert job.wait(TIMEOUT) and job.answer.outcome is Outcome.UNKNOWN
        assert "injected fault" in job.answer.message
        malformed = submit(broker, "bad#fault=nonsense", CHEAP)
        assert malformed.wait(TIMEOUT) and malformed.answer.outcome is Outcome.INVALID_REQUEST
        assert "unknown fault" in malformed.answer.message
    broker, _ = make_broker()
    plain = submit(broker, broken, CHEAP)
    assert plain.wait(TIMEOUT) and plain.answer.outcome is Outcome.SUCCESS
    root = Path(erm_planner.__file__).parent
    assert not [str(p) for p in root.rglob("*.py") if "#fault=" in p.read_text()]


@pytest.mark.heavy
def test_the_service_package_does_not_import_ros():
    import subprocess

    code = ("import sys, erm_planner.service.broker, erm_planner.service.solver_worker\n"
            "bad = sorted(m for m in sys.modules if m.split('.')[0] in "
            "('rclpy', 'erm_planner_msgs', 'erm_planner') and m.startswith(('rclpy', "
            "'erm_planner_msgs', 'erm_planner.ros')))\n"
            "assert not bad, bad\n")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stdout + done.stderr


def test_the_ros_package_holds_nodes_and_message_adapters_only():
    """Recording, the replay engine, the command-line tools and YAML -> message live
    outside erm_planner/ros/; YAML -> message imports no rclpy."""
    import subprocess
    from pathlib import Path

    import erm_planner

    ros = Path(erm_planner.__file__).parent / "ros"
    assert sorted(p.stem for p in ros.glob("*.py")) == [
        "__init__", "conversions", "params", "plan_check", "planner_node", "qos",
        "simulator_node", "visualization"]
    code = ("import sys, erm_planner.message_yaml\n"
            "assert 'rclpy' not in sys.modules and 'erm_planner.ros' not in sys.modules\n")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stdout + done.stderr


def test_the_package_does_not_import_test_support():
    import re
    from pathlib import Path

    import erm_planner

    root = Path(erm_planner.__file__).parent
    imports = re.compile(r"^\s*(from|import)\s+[\w.]*(support|ros_harness|ros\.testing)\b",
                         re.M)
    offenders = [str(path.relative_to(root)) for path in root.rglob("*.py")
                 if imports.search(path.read_text())]
    assert not offenders, offenders
    assert not (root / "ros" / "testing.py").exists()


def test_node_solver_options_are_a_layer_under_the_request_own(make_broker):
    """The node's solver.* options reach every stage over the scenario's, and the
    request's own solver_options win over them (solve_plan.layered_options)."""
    broker, sink = make_broker()
    job = broker.new_job("layers", "test")
    request = PlanRequest(request_id="layers", model="block", method="erm", knots=11,
                          friction_sigma=0.1, solver_options={"tol": 1e-7})
    broker.submit(job, request, node_solver_options={"tol": 1e-6, "mu_init": 0.05})
    assert job.accepted
    stages = job.resolved.plan.stages
    assert [s.reference for s in stages] == [True, False]        # a reference, then ERM
    for stage in stages:
        assert stage.solver_options["tol"] == 1e-7               # the request's own
        assert stage.solver_options["mu_init"] == 0.05           # the node's over the block's
    assert request.solver_options == {"tol": 1e-7}               # the request is not rewritten
    assert wait_for(lambda: sink.count("layers") == 1)
