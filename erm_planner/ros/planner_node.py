"""The planner node: ``ros2 run erm_planner planner_node`` (node name ``erm_planner``).

Interfaces (relative names, so ``/erm_planner/...`` by default):

* ``~/goal`` (erm_planner_msgs/PlanRequest, subscription): fire-and-forget requests;
  the answer is published on ``~/trajectory``.
* ``~/plan`` (erm_planner_msgs/srv/PlanTrajectory): request in, PlannedTrajectory out.
* ``~/plan_trajectory`` (erm_planner_msgs/action/PlanTrajectory): with feedback per
  solver iteration and cancelation (a cancel stops a running solve; the result
  has error_code CANCELED).
* ``~/trajectory`` (erm_planner_msgs/PlannedTrajectory): every answer, whatever
  channel its request came on (errors included); reliable + transient_local, so a
  subscriber that starts late still gets the latest ``trajectory_history_depth``.
* ``~/joint_trajectory`` (trajectory_msgs/JointTrajectory): every successful plan.
* ``~/status`` (std_srvs/srv/Trigger): a JSON summary of the running and queued work.

Threading and isolation: callbacks run on a MultiThreadedExecutor in a reentrant
callback group and only validate and enqueue; one worker thread takes the queued
requests in order and has them solved by a worker *process* (``solver_isolation:
process``, see :mod:`.solver_worker`): a crash there (abort, segfault, a Python
error) costs only the request being solved, which is answered with an error code,
and the next request gets a fresh worker; a worker that does not stop within
``stop_grace`` s of a cancel or of its time limit is killed. The worker keeps one
:class:`~erm_planner.planner.Planner`, so its solver cache (built NLPs per problem
shape) stays warm across requests. A request that finds ``queue_depth`` requests
already waiting is answered BUSY at once; an invalid one is answered at once with
the error code of its first bad field; every request gets exactly one answer.

Intake QoS: ``~/goal`` is reliable KEEP_ALL, and the service and the action's
services keep 1000 requests, so a burst is queued in DDS (and answered BUSY by the
node) rather than dropped. Answers on ``~/trajectory`` are reliable within its
history depth (``trajectory_history_depth``): a subscriber that falls further
behind can miss answers on the topic; the service and the action answer each
caller directly.

Message conventions: empty strings, empty arrays and zero numbers mean "scenario
default" (so ``knots: 0`` or ``friction_mean: 0`` cannot be asked for, and are not
errors); an empty ``request_id`` gets one assigned by the node (``req-N-xxxxxxxx``),
which the answer carries; a request whose id is queued or being solved is answered
DUPLICATE_REQUEST (ids may be reused once answered).
"""

from __future__ import annotations

import collections
import itertools
import json
import sys
import threading
import time
import traceback
import uuid
from dataclasses import dataclass, field
from typing import Callable

import rclpy
import yaml
from erm_planner_msgs.action import PlanTrajectory as PlanTrajectoryAction
from erm_planner_msgs.msg import PlannedTrajectory, PlanRequest
from erm_planner_msgs.srv import PlanTrajectory as PlanTrajectoryService
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

from ..planner import Planner, Progress
from ..request import InvalidRequestError, ResolvedRequest, resolve_request
from ..scenario import load_scenario
from . import conversions as conv
from .params import ParamSpec, declare, load_yaml_parameters, on_set_validator, package_config
from .solver_worker import (FAULTS, START_METHODS, ProcessSolver, ThreadSolver, fault_of,
                            parse_fault)

NODE_NAME = "erm_planner"

# Services (~/plan and the action's goal / cancel / result services): requests wait
# in DDS rather than being dropped when many callers come at once.
SERVICE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)


def _solver_options_check(value: str) -> str | None:
    try:
        data = yaml.safe_load(value) if value.strip() else {}
    except yaml.YAMLError as exc:
        return f"solver.extra_options: invalid YAML: {exc}"
    if data is not None and not isinstance(data, dict):
        return "solver.extra_options: expected a YAML mapping like '{mu_init: 0.1}'"
    return None


PARAMETERS = [
    ParamSpec("frame_id", conv.DEFAULT_FRAME_ID,
              "Fixed frame of the published trajectories (when a request names none)."),
    ParamSpec("queue_depth", 4, "Requests that may wait behind the running solve; "
              "one more is answered BUSY (read-only: sizes the executor).", 0, 64,
              read_only=True),
    ParamSpec("trajectory_history_depth", 10, "Latched answers kept on ~/trajectory "
              "and ~/joint_trajectory for late subscribers (reliable, transient_local).",
              1, 1000, read_only=True),
    ParamSpec("max_solve_time", 0.0, "Wall-clock limit (s) of a plan whose request sets "
              "none (0 = no limit).", 0.0, 86400.0),
    ParamSpec("feedback_min_period", 0.0, "Least time (s) between two action feedback "
              "messages (0 = one per solver iteration).", 0.0, 60.0),
    ParamSpec("publish_joint_trajectory", True,
              "Publish successful plans on ~/joint_trajectory too."),
    ParamSpec("scenario_dir", "", "Directory of the <model>.yaml scenarios that fill a "
              "request's defaults ('' = the package's config/)."),
    ParamSpec("solver.max_iter", 0, "IPOPT max_iter for every plan (0 = the "
              "scenario's / library's default).", 0, 1000000),
    ParamSpec("solver.tol", 0.0, "IPOPT tol (0 = default).", 0.0, 1.0),
    ParamSpec("solver.print_level", -1, "IPOPT print_level (-1 = default, 0 = silent).",
              -1, 12),
    ParamSpec("solver.extra_options", "", "More IPOPT options as a YAML mapping, e.g. "
              "'{mu_init: 0.01}'.", check=_solver_options_check),
    ParamSpec("solver_isolation", "process", "Where plans are solved: 'process' (a worker "
              "process; a crash or a stuck solve costs only its request) or 'thread' (in "
              "the node's process) (read-only).", read_only=True,
              check=lambda v: None if v in ("process", "thread") else
              f"solver_isolation: expected 'process' or 'thread', got {v!r}"),
    ParamSpec("worker_start_method", "forkserver", "How the worker process starts: "
              "'forkserver' (fast restarts) or 'spawn'; never a fork of the node "
              "(read-only).", read_only=True,
              check=lambda v: None if v in START_METHODS else
              f"worker_start_method: expected one of {list(START_METHODS)}, got {v!r}"),
    ParamSpec("stop_grace", 2.0, "Seconds a solve may take to stop after a cancel, after "
              "its max_solve_time or at shutdown before its worker process is killed and "
              "replaced (process isolation only; read-only).", 0.05, 3600.0, read_only=True),
    ParamSpec("max_request_values", conv.MAX_REQUEST_VALUES, "Most values an array field "
              "of a request may hold; a longer one is refused (read-only).", 1, 10000000,
              read_only=True),
    ParamSpec("allow_fault_injection", False, "TESTING ONLY: a request_id ending in "
              "'#fault=KIND' or '#fault=KIND@ITERATION' (" + ", ".join(FAULTS) + ") makes "
              "its solve fail that way (read-only).", read_only=True),
]


@dataclass
class Job:
    """One request on its way through the node."""

    request_msg: PlanRequest
    request_id: str
    source: str                                   # topic | service | action
    library_request: object = None
    resolved: ResolvedRequest | None = None
    fault: str | None = None
    on_progress: Callable[[Progress, float], None] | None = None
    is_canceled: Callable[[], bool] = lambda: False
    received: float = field(default_factory=time.monotonic)
    accepted: bool = False
    started: float | None = None
    progress: Progress | None = None
    result: PlannedTrajectory | None = None
    answers: int = 0
    done: threading.Event = field(default_factory=threading.Event)


class PlannerNode(Node):
    """Serves planning requests over a topic, a service and an action."""

    def __init__(self, *, defaults_file: str | None = None, planner: Planner | None = None,
                 **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        yaml_file = defaults_file if defaults_file is not None else \
            package_config("planner.yaml")
        self._p = declare(self, PARAMETERS, load_yaml_parameters(NODE_NAME, yaml_file))
        self.add_on_set_parameters_callback(on_set_validator(PARAMETERS, self._p.update))

        self.planner = planner or Planner()
        if self._p["solver_isolation"] == "process":
            self.solver = ProcessSolver(self._p["worker_start_method"],
                                        float(self._p["stop_grace"]), log=self._log)
        else:
            self.solver = ThreadSolver(self.planner)
        self._lock = threading.Condition()
        self._queue: collections.deque[Job] = collections.deque()
        self._active_ids: set[str] = set()
        self._running: Job | None = None
        self._stopping = False
        self._counter = itertools.count(1)
        self._answered = 0
        self._received = 0
        self._codes: collections.Counter = collections.Counter()

        self.callback_group = ReentrantCallbackGroup()
        depth = int(self._p["trajectory_history_depth"])
        latched = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                             reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.trajectory_pub = self.create_publisher(PlannedTrajectory, "~/trajectory", latched)
        self.joint_trajectory_pub = self.create_publisher(JointTrajectory,
                                                          "~/joint_trajectory", latched)
        # A burst waits in DDS rather than being dropped: every request gets its answer.
        goal_qos = QoSProfile(history=HistoryPolicy.KEEP_ALL,
                              reliability=ReliabilityPolicy.RELIABLE,
                              durability=DurabilityPolicy.VOLATILE)
        self.goal_sub = self.create_subscription(PlanRequest, "~/goal", self._on_goal, goal_qos,
                                                 callback_group=self.callback_group)
        self.plan_srv = self.create_service(PlanTrajectoryService, "~/plan", self._on_plan,
                                            qos_profile=SERVICE_QOS,
                                            callback_group=self.callback_group)
        self.status_srv = self.create_service(Trigger, "~/status", self._on_status,
                                              callback_group=self.callback_group)
        self.action_server = ActionServer(
            self, PlanTrajectoryAction, "~/plan_trajectory", self._execute_action,
            callback_group=self.callback_group, goal_callback=self._on_action_goal,
            cancel_callback=self._on_action_cancel,
            goal_service_qos_profile=SERVICE_QOS, result_service_qos_profile=SERVICE_QOS,
            cancel_service_qos_profile=SERVICE_QOS)
        if self._p["allow_fault_injection"]:
            self.get_logger().warning("allow_fault_injection is on: request ids ending in "
                                      "'#fault=KIND' make their solves fail (testing only)")
        try:
            self.solver.start()
        except Exception as exc:  # noqa: BLE001 - retried by the first solve
            self.get_logger().error(f"cannot start the solver worker process: {exc}; "
                                    f"retrying at the first request")

        self._worker = threading.Thread(target=self._work, name="erm_planner_worker",
                                        daemon=True)
        self._worker.start()
        self.get_logger().info(
            f"ready: goal {self.goal_sub.topic_name}, "
            f"service {self.resolve_service_name('~/plan')}, "
            f"action {self.resolve_topic_name('~/plan_trajectory')}, "
            f"queue_depth {self._p['queue_depth']}, solver isolation "
            f"{self._p['solver_isolation']}")

    def _log(self, level: str, text: str):
        logger = self.get_logger()
        try:
            {"info": logger.info, "warn": logger.warning,
             "error": logger.error}.get(level, logger.info)(text)
        except Exception:  # noqa: BLE001 - logging after shutdown
            print(f"[{NODE_NAME}] {text}", file=sys.stderr)

    @property
    def solver_builds(self) -> int:
        """Solver (NLP) builds of the current worker (or of the in-process planner)."""
        return int(self.solver.builds)

    # ------------------------------------------------------------------ intake
    @property
    def executor_threads(self) -> int:
        """Threads the executor needs: one per waiting service / action caller + spare."""
        return int(self._p["queue_depth"]) + 4

    def _frame_id(self, msg: PlanRequest) -> str:
        return msg.header.frame_id or self._p["frame_id"]

    def _now(self):
        return self.get_clock().now().to_msg()

    def _submit(self, msg: PlanRequest, source: str, *, on_progress=None,
                is_canceled=None) -> Job:
        """Validate and enqueue ``msg``; a refused request's job is done at once."""
        with self._lock:
            self._received += 1
        request_id = msg.request_id or f"req-{next(self._counter)}-{uuid.uuid4().hex[:8]}"
        if not msg.request_id:
            msg.request_id = request_id
        job = Job(msg, request_id, source, on_progress=on_progress)
        if is_canceled is not None:
            job.is_canceled = is_canceled
        max_values = int(self._p["max_request_values"])
        try:
            conv.check_request_limits(msg, max_values)
        except InvalidRequestError as exc:
            job.request_msg = conv.trimmed_request(msg, max_values)
            self._finish(job, conv.error_from_exception(
                job.request_msg, exc, request_id=request_id, stamp=self._now(),
                frame_id=self._frame_id(job.request_msg)), level="warn")
            return job
        try:
            if self._p["allow_fault_injection"]:
                job.fault = fault_of(request_id)
                if job.fault is not None:
                    try:
                        parse_fault(job.fault)
                    except ValueError as exc:
                        raise InvalidRequestError("invalid_request", "request_id",
                                                  str(exc)) from None
            library_request = conv.request_from_msg(msg)
            if self._p["max_solve_time"] > 0 and library_request.max_solve_time is None:
                library_request.max_solve_time = float(self._p["max_solve_time"])
            library_request.solver_options = self._solver_options()
            job.resolved = resolve_request(library_request,
                                           self._scenario(library_request.model))
            job.library_request = library_request
        except InvalidRequestError as exc:
            self._finish(job, conv.error_from_exception(
                msg, exc, request_id=request_id, stamp=self._now(),
                frame_id=self._frame_id(msg)), level="warn")
            return job
        except ValueError as exc:        # e.g. a scenario file that does not load
            self._finish(job, self._error(job, "invalid_request", str(exc)), level="warn")
            return job
        except Exception as exc:  # noqa: BLE001 - every request gets an answer
            self.get_logger().error(f"[{request_id}] cannot check the request: {exc}\n"
                                    f"{traceback.format_exc()}")
            self._finish(job, self._error(job, "unknown", f"internal planner error: {exc}"))
            return job
        with self._lock:
            if self._stopping:
                refusal = ("canceled", "the planner is shutting down")
            elif request_id in self._active_ids:
                refusal = ("duplicate_request",
                           f"request_id: {request_id!r} is already queued or being solved")
            elif len(self._queue) >= int(self._p["queue_depth"]) and (
                    self._running is not None or self._queue):
                refusal = ("busy", f"queue full: {len(self._queue)} requests waiting "
                                   f"(queue_depth {self._p['queue_depth']}); try again later")
            else:
                refusal = None
                job.accepted = True
                ahead = len(self._queue) + (self._running is not None)
                self.get_logger().info(
                    f"[{request_id}] {source} request queued: {msg.model or 'block'} "
                    f"{msg.method or 'reference'} ({ahead} ahead)")
                self._active_ids.add(request_id)
                self._queue.append(job)
                self._lock.notify_all()
        if refusal is not None:
            self._finish(job, self._error(job, *refusal), level="warn")
        return job

    def _scenario(self, model: str):
        directory = self._p["scenario_dir"]
        if not directory:
            return None
        return load_scenario(f"{directory.rstrip('/')}/{model}.yaml")

    def _solver_options(self) -> dict:
        options = {}
        if self._p["solver.max_iter"] > 0:
            options["max_iter"] = int(self._p["solver.max_iter"])
        if self._p["solver.tol"] > 0:
            options["tol"] = float(self._p["solver.tol"])
        if self._p["solver.print_level"] >= 0:
            options["print_level"] = int(self._p["solver.print_level"])
        extra = self._p["solver.extra_options"]
        if extra.strip():
            options.update(yaml.safe_load(extra) or {})
        return options

    def _error(self, job: Job, status: str, message: str) -> PlannedTrajectory:
        return conv.error_trajectory(job.request_msg, status, message,
                                     request_id=job.request_id, stamp=self._now(),
                                     frame_id=self._frame_id(job.request_msg))

    # ------------------------------------------------------------------ worker
    def _work(self):
        while True:
            with self._lock:
                while not self._queue and not self._stopping:
                    self._lock.wait()
                if self._stopping:
                    pending = list(self._queue)
                    self._queue.clear()
                    break
                job = self._queue.popleft()
                self._running = job
            try:
                answer = self._solve(job)
            except Exception as exc:  # noqa: BLE001 - every request gets an answer
                self.get_logger().error(f"[{job.request_id}] planner error: {exc}\n"
                                        f"{traceback.format_exc()}")
                answer = self._error(job, "unknown", f"internal planner error: {exc}")
            with self._lock:
                self._running = None
            self._finish(job, answer)
        for job in pending:
            self._finish(job, self._error(job, "canceled", "the planner is shutting down"),
                         level="warn")

    def _solve(self, job: Job) -> PlannedTrajectory:
        if job.is_canceled():
            return self._error(job, "canceled", "canceled before the solve started")
        job.started = time.monotonic()

        def on_progress(progress: Progress):
            job.progress = progress
            if job.on_progress is not None:
                job.on_progress(progress, time.monotonic() - job.started)

        def should_stop() -> bool:
            return self._stopping or job.is_canceled()

        self.get_logger().info(f"[{job.request_id}] solving"
                               + (f" (injected fault: {job.fault})" if job.fault else ""))
        outcome = self.solver.solve(job.resolved, fault=job.fault, on_progress=on_progress,
                                    should_cancel=should_stop)
        if outcome.error is not None:
            status, message = outcome.error
            if status == "canceled" and self._stopping and not job.is_canceled():
                message = "the planner is shutting down; " + message
            return self._error(job, status, message)
        result = outcome.result
        if result.status == "canceled" and self._stopping and not job.is_canceled():
            result.message = "the planner is shutting down"
        # A plan with NaN / infinity is never published as a plan.
        bad = conv.nonfinite_arrays(result)
        if bad and result.success:
            result.status = "numerical_error"
            result.message = (f"the solver reported success but {', '.join(bad)} hold NaN or "
                              f"infinity; not a usable plan")
        answer = conv.trajectory_from_result(result, job.request_msg, stamp=self._now(),
                                             frame_id=self._frame_id(job.request_msg))
        if bad or result.status == "numerical_error":
            conv.strip_arrays(answer)
        if result.success and self._p["publish_joint_trajectory"]:
            self._publish_joint_trajectory(job, result)
        return answer

    def _publish_joint_trajectory(self, job: Job, result):
        try:
            B = self.planner.model(result.request["model"]).B
            msg = conv.joint_trajectory_from_result(result, B, stamp=self._now(),
                                                    frame_id=self._frame_id(job.request_msg))
            self.joint_trajectory_pub.publish(msg)
        except Exception as exc:  # noqa: BLE001 - a failed side channel is logged
            self.get_logger().error(f"[{job.request_id}] joint_trajectory not published: {exc}")

    def _finish(self, job: Job, answer: PlannedTrajectory, level: str = "info"):
        """Record, publish and log the one answer of ``job``."""
        with self._lock:
            job.answers += 1
            if job.answers > 1:          # never answer twice (a bug if it happens)
                second = True
            else:
                second = False
                job.result = answer
                if job.accepted:
                    self._active_ids.discard(job.request_id)
                self._answered += 1
                self._codes[conv.error_code_name(answer.error_code)] += 1
        if second:
            self._log("error", f"[{job.request_id}] second answer suppressed "
                               f"({conv.error_code_name(answer.error_code)})")
            return
        try:
            self.trajectory_pub.publish(answer)
        except Exception as exc:  # noqa: BLE001 - e.g. the context is already shut down
            print(f"[{NODE_NAME}] [{job.request_id}] answer not published: {exc}",
                  file=sys.stderr)
        code = conv.error_code_name(answer.error_code)
        text = (f"[{job.request_id}] {job.source} answer {code}: "
                + (f"{answer.solver_status}, {answer.iterations} iterations, "
                   f"{answer.solve_time:.3f} s, cost {answer.cost:.6g}"
                   if answer.num_knots else answer.error_msg))
        if answer.error_code != PlannedTrajectory.NONE and answer.num_knots:
            text += f" ({answer.error_msg})"
        logger = self.get_logger()
        try:
            if answer.error_code == PlannedTrajectory.NONE:
                logger.info(text)
            elif level == "warn" or answer.error_code == PlannedTrajectory.CANCELED:
                logger.warning(text)
            else:
                logger.error(text)
        except Exception:  # noqa: BLE001 - logging after shutdown
            print(text, file=sys.stderr)
        job.done.set()

    # ------------------------------------------------------------------ channels
    def _on_goal(self, msg: PlanRequest):
        self._submit(msg, "topic")

    def _on_plan(self, request, response):
        job = self._submit(request.request, "service")
        job.done.wait()
        response.result = job.result
        return response

    def _on_action_goal(self, goal_request) -> GoalResponse:
        # Accept every goal: a refusal (bad input, BUSY) comes back as the result's
        # error_code, nav2 style, so the client always gets an explanation.
        return GoalResponse.ACCEPT

    def _on_action_cancel(self, goal_handle) -> CancelResponse:
        return CancelResponse.ACCEPT

    def _execute_action(self, goal_handle):
        last = {"t": -float("inf")}
        period = float(self._p["feedback_min_period"])

        def on_progress(progress: Progress, elapsed: float):
            now = time.monotonic()
            if period > 0 and now - last["t"] < period and progress.iteration.iteration > 0:
                return
            last["t"] = now
            info = progress.iteration
            feedback = PlanTrajectoryAction.Feedback(
                iteration=int(info.iteration), objective=float(info.objective),
                primal_infeasibility=float(info.primal_infeasibility),
                dual_infeasibility=float(info.dual_infeasibility),
                elapsed_time=float(elapsed), relaxation_stage=int(progress.stage),
                relaxation_stages=int(progress.stages), stage_label=progress.stage_label)
            try:
                goal_handle.publish_feedback(feedback)
            except Exception:  # noqa: BLE001 - goal no longer active
                pass

        job = self._submit(goal_handle.request.request, "action", on_progress=on_progress,
                           is_canceled=lambda: goal_handle.is_cancel_requested)
        job.done.wait()
        answer = job.result
        if answer.error_code == PlannedTrajectory.CANCELED and goal_handle.is_cancel_requested:
            goal_handle.canceled()
        elif answer.error_code == PlannedTrajectory.NONE:
            goal_handle.succeed()
        else:
            goal_handle.abort()
        return PlanTrajectoryAction.Result(result=answer)

    def _on_status(self, request, response):
        with self._lock:
            running = self._running
            queued = [j.request_id for j in self._queue]
            answered = self._answered
            received = self._received
            codes = dict(self._codes)
        state = {"state": "solving" if running else "idle", "queued": queued,
                 "received": received, "answered": answered, "answers_by_code": codes,
                 "solver_builds": self.solver_builds,
                 "queue_depth": int(self._p["queue_depth"]),
                 "worker": self.solver.status()}
        if running is not None:
            current = {"request_id": running.request_id, "source": running.source,
                       "elapsed": time.monotonic() - (running.started or running.received)}
            if running.progress is not None:
                p = running.progress
                current.update(stage=p.stage, stages=p.stages, stage_label=p.stage_label,
                               iteration=p.iteration.iteration,
                               objective=p.iteration.objective)
            state["current"] = current
        response.success = True
        response.message = json.dumps(conv.json_safe(state))
        return response

    # ------------------------------------------------------------------ shutdown
    def stop(self, timeout: float = 30.0):
        """Stop the worker: the running solve is canceled, queued requests answered."""
        with self._lock:
            self._stopping = True
            self._lock.notify_all()
        if self._worker.is_alive() and threading.current_thread() is not self._worker:
            self._worker.join(timeout)
        self.solver.close()

    def destroy_node(self):
        self.stop()
        self.action_server.destroy()
        return super().destroy_node()


def main(args=None):
    argv = list(sys.argv if args is None else args)
    rclpy.init(args=argv)
    node = None
    try:
        # Declared defaults come from config/planner.yaml; `--ros-args --params-file
        # FILE` and `-p name:=value` override them (rclpy applies those itself).
        node = PlannerNode()
        executor = MultiThreadedExecutor(num_threads=node.executor_threads)
        executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ValueError, InvalidParameterValueException,
            InvalidParameterTypeException) as exc:  # a bad parameter value
        print(f"{NODE_NAME}: invalid parameter: {exc}", file=sys.stderr)
        return 2
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
