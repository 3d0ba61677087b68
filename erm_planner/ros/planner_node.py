"""The planner node: ``ros2 run erm_planner planner_node`` (node name ``erm_planner``).

Interfaces (relative names, so ``/erm_planner/...`` by default):

* ``~/goal`` (erm_planner_msgs/PlanRequest, subscription): fire-and-forget requests;
  the answer is published on ``~/trajectory``.
* ``~/plan`` (erm_planner_msgs/srv/PlanTrajectory): request in, PlannedTrajectory out.
* ``~/plan_trajectory`` (erm_planner_msgs/action/PlanTrajectory): with feedback on
  solver iterations, at most one per ``feedback_min_period`` s, and cancelation (a
  cancel stops a running solve; the result has error_code CANCELED).
* ``~/trajectory`` (erm_planner_msgs/PlannedTrajectory): every answer, whatever
  channel its request came on (errors included); reliable + transient_local, so a
  subscriber that starts late still gets the latest ``trajectory_history_depth``.
* ``~/<robot>/joint_trajectory`` (trajectory_msgs/JointTrajectory, parameter
  ``joint_trajectory_topic``): every successful plan of that robot, for ros2_control's
  joint_trajectory_controller (remap its ``~/joint_trajectory`` here): actuated joints
  only, the fields of ``joint_trajectory_interfaces`` (positions and velocities by
  default; accelerations, effort = B u as feed-forward on request), the last point at
  rest, header stamp zero (start on receipt) or answer time + ``joint_trajectory_start_delay``;
  reliable + volatile, so a controller that starts later is sent no old plan;
  ``~/contact_forces`` (erm_planner_msgs/ContactForceTrajectory) its planned contact
  forces and modes, ``~/feedback_gains`` (erm_planner_msgs/FeedbackGains) its
  time-varying LQR gains as efforts of the actuated joints (parameter
  ``publish_feedback_gains``). These two carry the answer's stamp. The joint
  trajectory and the contact forces go out just before ``~/trajectory``; the gains (a
  Riccati sweep along the plan) are computed where the plan was solved (the solver
  worker), after the plan is answered, so no answer waits for them.
* ``~/status`` (std_srvs/srv/Trigger): a JSON summary of the running and queued work.

This node only wires ROS channels to the ROS-free request broker
(:mod:`erm_planner.service.broker`: queue, BUSY, duplicates, cancel, exactly-once
answers) and translates messages (:mod:`.conversions`); its QoS profiles are in
:mod:`.qos`, its parameters are declared through :mod:`.params`.

Threading and isolation: callbacks run on a MultiThreadedExecutor in a reentrant
callback group and only read the message and hand it to the broker; the broker's
worker thread takes the queued requests in order and has them solved by a worker
*process* (``solver_isolation: process``, see :mod:`erm_planner.service.solver_worker`):
a crash there (abort, segfault, a Python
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

import json
import math
import sys
import threading
import time

import rclpy
import yaml
from erm_planner_msgs.action import PlanTrajectory as PlanTrajectoryAction
from erm_planner_msgs.msg import PlannedTrajectory, PlanRequest
from erm_planner_msgs.srv import PlanTrajectory as PlanTrajectoryService
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.time import Time
from std_srvs.srv import Trigger
from erm_planner_msgs.msg import ContactForceTrajectory, FeedbackGains
from trajectory_msgs.msg import JointTrajectory

from ..ids import shown_id
from ..jsonio import to_jsonable
from ..library import LibrarySettings
from ..memory import memory_sample
from ..outcome import Outcome
from ..planner import Planner, Progress
from ..request import InvalidRequestError
from ..robots import is_description_path, robot_names
from ..service.broker import Answer, Job, RequestBroker
from ..service.solver_worker import (START_METHODS, JobFunction, ProcessSolver, ThreadSolver,
                                     run_job)
from . import conversions as conv
from .params import (ParamSpec, declare, load_yaml_parameters, on_set_validator,
                     package_config, register_robot_descriptions, robot_descriptions_spec)
from .qos import (ACTION_FEEDBACK_QOS, ACTION_STATUS_QOS, DEFAULT_SERVICE_QOS,
                  DEFAULT_TRAJECTORY_HISTORY_DEPTH, GOAL_QOS, JOINT_TRAJECTORY_QOS,
                  SERVICE_QOS, latched_qos)

NODE_NAME = "erm_planner"
# s a finished goal's result stays with the action server (rclpy's default is 900 s);
# clients ask for it as soon as the goal is accepted, so a minute is ample
DEFAULT_ACTION_RESULT_TIMEOUT = 60.0


def _solver_options_check(value: str) -> str | None:
    try:
        data = yaml.safe_load(value) if value.strip() else {}
    except yaml.YAMLError as exc:
        return f"solver.extra_options: invalid YAML: {exc}"
    if data is not None and not isinstance(data, dict):
        return "solver.extra_options: expected a YAML mapping like '{mu_init: 0.1}'"
    return None


DEFAULT_FEEDBACK_MIN_PERIOD = 0.1    # s: action feedback at most 10 Hz by default


def _interfaces_check(value) -> str | None:
    try:
        conv.check_trajectory_interfaces(value)
    except ValueError as exc:
        return str(exc)
    return None


def _joint_topic_check(value: str) -> str | None:
    try:
        value.format(robot="robot")
    except (KeyError, IndexError, ValueError):
        return (f"joint_trajectory_topic: {value!r} may hold {{robot}} and no other "
                f"{{...}} field, e.g. '~/{{robot}}/joint_trajectory'")
    return None


PARAMETERS = [
    ParamSpec("frame_id", conv.DEFAULT_FRAME_ID,
              "Fixed frame of the published trajectories (when a request names none)."),
    ParamSpec("queue_depth", 4, "Requests that may wait behind the running solve; "
              "one more is answered BUSY (read-only: sizes the executor).", 0, 64,
              read_only=True),
    ParamSpec("trajectory_history_depth", DEFAULT_TRAJECTORY_HISTORY_DEPTH,
              "Latched answers kept on ~/trajectory, ~/contact_forces and "
              "~/feedback_gains for late subscribers (reliable, transient_local).",
              1, 1000, read_only=True),
    ParamSpec("max_solve_time", 0.0, "Wall-clock limit (s) of a plan whose request sets "
              "none (0 = no limit).", 0.0, 86400.0),
    ParamSpec("feedback_min_period", DEFAULT_FEEDBACK_MIN_PERIOD, "Least time (s) between "
              "two action feedback messages (0 = one per solver iteration).", 0.0, 60.0),
    ParamSpec("publish_joint_trajectory", True,
              "Publish successful plans on ~/<robot>/joint_trajectory (actuated joints) and "
              "their contact forces on ~/contact_forces too."),
    ParamSpec("joint_trajectory_topic", "~/{robot}/joint_trajectory", "Topic of a plan's "
              "JointTrajectory; {robot} is replaced by the plan's robot name, so a "
              "controller is sent only its robot's plans (read-only).", read_only=True,
              check=_joint_topic_check),
    ParamSpec("joint_trajectory_interfaces", list(conv.DEFAULT_TRAJECTORY_INTERFACES),
              "Fields of the JointTrajectory points, as the controller's interface names: "
              "position (required), velocity, acceleration, effort (B u; only a controller "
              "with the effort command interface takes it).", array="string_array",
              check=_interfaces_check),
    ParamSpec("joint_trajectory_start_delay", 0.0, "0: header stamp zero (the controller "
              "starts the plan on receipt); > 0: stamped answer time + this (s), the "
              "plan's start time.", 0.0, 3600.0),
    ParamSpec("publish_feedback_gains", True,
              "Publish the time-varying LQR gains of each successful plan on "
              "~/feedback_gains (erm_planner_msgs/FeedbackGains)."),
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
    ParamSpec("solver_cache_mb", 1024.0, "Memory budget (MB) of the solving process: its "
              "resident memory (RSS, measured after each job and after each eviction) "
              "above its baseline, the RSS it has when it starts (Python, numpy, CasADi "
              "and the library loaded: not counted; nor is the node's own process when "
              "solver_isolation is process). Counted: built solvers, robot models, "
              "IPOPT/MUMPS memory kept after a solve, freed memory the allocator keeps. "
              "Above it the least recently used solvers are dropped and freed memory "
              "returned to the system (glibc malloc_trim); a worker still above it with "
              "its cache empty is replaced by a fresh one between jobs. A shape whose "
              "estimated solver alone needs more is refused with INVALID_REQUEST "
              "(read-only).", 1.0, 1e6, read_only=True),
    ParamSpec("action_result_timeout", DEFAULT_ACTION_RESULT_TIMEOUT, "Seconds the action "
              "server keeps a goal's result after the goal ends, for a client that asks "
              "for it late (rclpy's result_timeout); the node's memory holds the results "
              "of the goals answered within this time (read-only).", 1.0, 86400.0,
              read_only=True),
    ParamSpec("plan_library", True, "Keep every converged plan in a plan library and start "
              "each request from its nearest stored plan of the same robot and scenario "
              "(a request's 'start' field: library, cold or best); off: every request "
              "starts cold (read-only).", read_only=True),
    ParamSpec("plan_library_dir", "", "Directory the plan library persists to (one JSON "
              "file per plan, shared with other processes that name it); '' = in the "
              "solver worker's memory only, lost when the worker restarts (read-only).",
              read_only=True),
    ParamSpec("plan_library_mb", 256.0, "Budget (MB) of the plan library's stored plans "
              "(their JSON size); the least recently used are evicted beyond it "
              "(read-only).", 0.01, 1e6, read_only=True),
    ParamSpec("plan_library_candidates", 1, "How many of its nearest library plans each "
              "request is solved from; the cheapest converged plan is answered and the "
              "others named in its start note (1 = the nearest only; each more costs its "
              "solve) (read-only).", 1, 1000, read_only=True),
    ParamSpec("max_request_values", conv.MAX_REQUEST_VALUES, "Most values an array field "
              "of a request may hold; a longer one is refused (read-only).", 1, 10000000,
              read_only=True),
    robot_descriptions_spec(),
    ParamSpec("load_descriptions_from_requests", False, "Accept a request whose model is "
              "a robot description path and load it (a bad description is answered "
              "INVALID_REQUEST). Off: requests name robots registered at start-up "
              "(built-in or robot_descriptions), and a path is refused, so no request "
              "makes the node read files (read-only).", read_only=True),
]


MAX_LOG_CHARS = 8000       # a log line (a traceback included) is cut beyond this


class PlannerNode(Node):
    """Serves planning requests over a topic, a service and an action."""

    def __init__(self, *, defaults_file: str | None = None, planner: Planner | None = None,
                 job_function: JobFunction = run_job, **kwargs):
        """``job_function``: what the solver runs for each request (the planner's solve;
        a module-level function, so that the worker process can unpickle it)."""
        super().__init__(NODE_NAME, **kwargs)
        self._destroyed = False
        try:
            self._start(defaults_file, planner, job_function)
        except BaseException:
            self._release_after_failed_start()
            raise

    def _start(self, defaults_file: str | None, planner: Planner | None,
               job_function: JobFunction):
        yaml_file = defaults_file if defaults_file is not None else \
            package_config("planner.yaml")
        self._p = declare(self, PARAMETERS, load_yaml_parameters(NODE_NAME, yaml_file))
        self.add_on_set_parameters_callback(on_set_validator(PARAMETERS, self._p.update))
        # robots from URDF that goals may name (ValueError naming the item: no start)
        self.robot_description_names = register_robot_descriptions(
            self._p["robot_descriptions"])

        library = LibrarySettings(str(self._p["plan_library_dir"]),
                                  int(float(self._p["plan_library_mb"]) * 1e6),
                                  int(self._p["plan_library_candidates"])) \
            if self._p["plan_library"] else None
        self.planner = planner or Planner(library=library.open() if library else None)
        cache_bytes = int(float(self._p["solver_cache_mb"]) * 1e6)
        self.planner.solvers.max_bytes = cache_bytes
        solver: ProcessSolver | ThreadSolver
        if self._p["solver_isolation"] == "process":
            solver = ProcessSolver(self._p["worker_start_method"],
                                   float(self._p["stop_grace"]), log=self._log,
                                   cache_bytes=cache_bytes, library=library,
                                   memory_budget=cache_bytes, job_function=job_function)
        else:
            solver = ThreadSolver(self.planner, memory_budget=cache_bytes, log=self._log,
                                  job_function=job_function)
        # The ROS-free queue / answers / cancel logic; this node only wires channels to it.
        self.broker = RequestBroker(solver, queue_depth=int(self._p["queue_depth"]),
                                    on_answer=self._on_answer, on_gains=self._on_gains,
                                    log=self._log)
        self._action_lock = threading.Lock()
        self._action_jobs: dict[bytes, Job] = {}

        self.callback_group = ReentrantCallbackGroup()
        latched = latched_qos(int(self._p["trajectory_history_depth"]))
        self.trajectory_pub = self.create_publisher(PlannedTrajectory, "~/trajectory", latched)
        # one publisher per robot (joint_trajectory_publisher), the registered robots'
        # made now, so controllers are matched before the first plan
        self._joint_trajectory_pubs: dict[str, object] = {}
        self._joint_trajectory_lock = threading.Lock()
        for robot in robot_names():
            self.joint_trajectory_publisher(robot)
        self.contact_forces_pub = self.create_publisher(ContactForceTrajectory,
                                                        "~/contact_forces", latched)
        self.feedback_gains_pub = self.create_publisher(FeedbackGains, "~/feedback_gains",
                                                        latched)
        # A burst waits in DDS rather than being dropped: every request gets its answer.
        self.goal_sub = self.create_subscription(PlanRequest, "~/goal", self._on_goal, GOAL_QOS,
                                                 callback_group=self.callback_group)
        self.plan_srv = self.create_service(PlanTrajectoryService, "~/plan", self._on_plan,
                                            qos_profile=SERVICE_QOS,
                                            callback_group=self.callback_group)
        self.status_srv = self.create_service(Trigger, "~/status", self._on_status,
                                              qos_profile=DEFAULT_SERVICE_QOS,
                                              callback_group=self.callback_group)
        self.action_server = ActionServer(
            self, PlanTrajectoryAction, "~/plan_trajectory", self._execute_action,
            callback_group=self.callback_group, goal_callback=self._on_action_goal,
            cancel_callback=self._on_action_cancel,
            goal_service_qos_profile=SERVICE_QOS, result_service_qos_profile=SERVICE_QOS,
            cancel_service_qos_profile=SERVICE_QOS,
            feedback_pub_qos_profile=ACTION_FEEDBACK_QOS,
            status_pub_qos_profile=ACTION_STATUS_QOS,
            result_timeout=int(math.ceil(float(self._p["action_result_timeout"]))))
        self.broker.start()
        self.get_logger().info(
            f"ready: goal {self.goal_sub.topic_name}, "
            f"service {self.resolve_service_name('~/plan')}, "
            f"action {self.resolve_topic_name('~/plan_trajectory')}, "
            f"queue_depth {self._p['queue_depth']}, solver isolation "
            f"{self._p['solver_isolation']}")

    def _release_after_failed_start(self):
        """A node that cannot start gives back what it made: its worker, its action
        server and its rcl node. A node left to the garbage collector would, when
        collected, unregister the /rosout publisher of a later node of the same name
        (rcl keeps one per logger name), silencing that node's log on /rosout."""
        self._destroyed = True
        broker = getattr(self, "broker", None)
        if broker is not None:
            broker.stop()
        action_server = getattr(self, "action_server", None)
        if action_server is not None:
            action_server.destroy()
        Node.destroy_node(self)

    @property
    def solver(self):
        """The broker's solver (:class:`ProcessSolver` or :class:`ThreadSolver`)."""
        return self.broker.solver

    def _log(self, level: str, text: str):
        logger = self.get_logger()
        if len(text) > MAX_LOG_CHARS:     # no input's size reaches the log (or /rosout)
            text = text[:MAX_LOG_CHARS] + f"... [{len(text)} characters in all]"
        try:
            # one call site per severity: rclpy refuses a call site whose severity
            # changes ("Logger severity cannot be changed between calls"), and such
            # lines never reached /rosout
            if level == "error":
                logger.error(text)
            elif level == "warn":
                logger.warning(text)
            else:
                logger.info(text)
        except Exception:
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
                is_canceled=None, register=None) -> Job:
        """Read ``msg`` and hand it to the broker; a refused request's job is done at once."""
        job = self.broker.new_job(msg.request_id, source, payload=msg,
                                  on_progress=on_progress, is_canceled=is_canceled,
                                  gains=bool(self._p["publish_joint_trajectory"]
                                             and self._p["publish_feedback_gains"]))
        if not msg.request_id:
            msg.request_id = job.request_id
        if register is not None:
            register(job)
        max_values = int(self._p["max_request_values"])
        try:
            conv.check_request_limits(msg, max_values)
        except InvalidRequestError as exc:
            job.payload = conv.trimmed_request(msg, max_values)
            return self.broker.refuse(job, Outcome.parse(exc.code), str(exc))
        if is_description_path(msg.model) and not self._p["load_descriptions_from_requests"]:
            return self.broker.refuse(
                job, Outcome.INVALID_REQUEST,
                f"model: {msg.model!r} is a robot description path; this node plans for "
                f"the robots registered at start-up {list(robot_names())} (parameter "
                f"robot_descriptions) and loads no files named in requests "
                f"(load_descriptions_from_requests is false)")
        try:
            library_request = conv.request_from_msg(msg)
        except Exception as exc:
            return self.broker.refuse(job, Outcome.UNKNOWN, f"internal planner error: {exc}")
        return self.broker.submit(job, library_request,
                                  max_solve_time=float(self._p["max_solve_time"]),
                                  node_solver_options=self._solver_options(),
                                  scenario_dir=self._p["scenario_dir"])

    def _solver_options(self) -> dict:
        options: dict[str, int | float] = {}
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

    # ------------------------------------------------------------------ answers
    def _answer_msg(self, job: Job, answer: Answer) -> PlannedTrajectory:
        """The PlannedTrajectory of an answer (a plan, or only an error)."""
        request_msg = job.payload
        frame_id = self._frame_id(request_msg)
        resolved = getattr(job, "resolved", None)
        if answer.result is None and resolved is not None and not request_msg.max_solve_time:
            # the limit it ran under (the node's max_solve_time), as a plan's echo has it
            request_msg.max_solve_time = float(resolved.max_solve_time)
        if answer.result is None:
            return conv.error_trajectory(request_msg, answer.outcome, answer.message,
                                         request_id=conv.answer_id(job.request_id),
                                         stamp=self._now(),
                                         frame_id=frame_id)
        msg = conv.trajectory_from_result(answer.result, request_msg, stamp=self._now(),
                                          frame_id=frame_id)
        if answer.nonfinite or answer.outcome is Outcome.NUMERICAL_ERROR:
            conv.strip_arrays(msg)       # no NaN is ever published as a plan
        return msg

    def _on_answer(self, job: Job, answer: Answer) -> PlannedTrajectory:
        """The broker's answer sink (called once per job): publish and log the answer.

        A successful plan's ~/joint_trajectory and ~/contact_forces go out first (a
        client that has the answer has those too), then ~/trajectory; the broker answers
        the service / action caller when this returns. The plan's feedback gains follow
        (:meth:`_on_gains`): the answer's latency does not include them."""
        msg = self._answer_msg(job, answer)
        if answer.success and self._p["publish_joint_trajectory"]:
            self._publish_joint_trajectory(job, answer.result, msg.header.stamp)
        try:
            self.trajectory_pub.publish(msg)
        except Exception as exc:
            print(f"[{NODE_NAME}] [{shown_id(job.request_id)}] answer not published: {exc}",
                  file=sys.stderr)
        code = conv.answer_label(msg.error_code)
        text = (f"[{shown_id(job.request_id)}] {job.source} answer {code}: "
                + (f"{msg.solver_status}, {msg.iterations} iterations, "
                   f"{msg.solve_time:.3f} s, cost {msg.cost:.6g}"
                   if msg.num_knots else msg.error_msg))
        if msg.error_code != PlannedTrajectory.NONE and msg.num_knots:
            text += f" ({msg.error_msg})"
        if msg.error_code == PlannedTrajectory.NONE:
            level = "info"
        elif answer.refused or msg.error_code == PlannedTrajectory.CANCELED:
            level = "warn"
        else:
            level = "error"
        self._log(level, text)
        return msg

    def _on_gains(self, job: Job, gains, why_not: str):
        """The broker's gains sink: ~/feedback_gains of an answered plan (its gains
        computed by the solver, stamped as its answer), or why there are none."""
        result = job.answer.result if job.answer is not None else None
        if gains is None or result is None:
            on_profile = result is not None and result.request.terrain_profile
            self._log("info" if on_profile else "error",
                      f"[{shown_id(job.request_id)}] feedback_gains not published: {why_not}")
            return
        try:
            model = self.planner.model(result.request.model)
            header = job.reply.header
            self.feedback_gains_pub.publish(conv.feedback_gains_msg(
                gains, job.request_id, stamp=header.stamp, frame_id=header.frame_id,
                B=model.B, coordinate_names=model.coordinate_names))
        except Exception as exc:
            self._log("error", f"[{shown_id(job.request_id)}] feedback_gains not published: "
                               f"{exc}")

    def _publish_joint_trajectory(self, job: Job, result, stamp) -> None:
        """Publish ~/joint_trajectory and ~/contact_forces of a successful plan."""
        frame_id = self._frame_id(job.payload)
        try:
            model = self.planner.model(result.request.model)
            delay = float(self._p["joint_trajectory_start_delay"])
            start = (Time.from_msg(stamp) + Duration(nanoseconds=int(delay * 1e9))).to_msg() \
                if delay > 0 else None
            msg = conv.joint_trajectory_from_result(
                result, model.B, stamp=start, frame_id=frame_id,
                interfaces=self._p["joint_trajectory_interfaces"])
            self.joint_trajectory_publisher(model.name).publish(msg)
            interfaces = self._p["joint_trajectory_interfaces"]
            problems = conv.joint_trajectory_problems(
                msg, msg.joint_names,
                command_interfaces=["effort"] if "effort" in interfaces else ["position"])
            if problems:           # e.g. a goal that is not at rest
                self._log("warn", f"[{shown_id(job.request_id)}] a joint_trajectory_"
                                  f"controller refuses this plan's JointTrajectory: "
                                  f"{'; '.join(problems[:3])}")
            self.contact_forces_pub.publish(conv.contact_forces_from_result(
                result, stamp=stamp, frame_id=frame_id))
        except Exception as exc:
            self._log("error", f"[{shown_id(job.request_id)}] joint_trajectory not "
                               f"published: {exc}")

    def joint_trajectory_publisher(self, robot: str):
        """The JointTrajectory publisher of ``robot`` (made on first use): reliable and
        volatile (JOINT_TRAJECTORY_QOS), so no controller is sent a plan that was
        answered before it started."""
        topic = self._p["joint_trajectory_topic"].format(robot=conv.ros_name_token(robot))
        with self._joint_trajectory_lock:
            if topic not in self._joint_trajectory_pubs:
                self._joint_trajectory_pubs[topic] = self.create_publisher(
                    JointTrajectory, topic, JOINT_TRAJECTORY_QOS)
            return self._joint_trajectory_pubs[topic]

    # ------------------------------------------------------------------ channels
    def _on_goal(self, msg: PlanRequest):
        self._submit(msg, "topic")

    def _on_plan(self, request, response):
        job = self._submit(request.request, "service")
        job.done.wait()
        response.result = job.reply
        return response

    def _on_action_goal(self, goal_request) -> GoalResponse:
        # Accept every goal: a refusal (bad input, BUSY) comes back as the result's
        # error_code, nav2 style, so the client always gets an explanation.
        return GoalResponse.ACCEPT

    def _on_action_cancel(self, goal_handle) -> CancelResponse:
        # A queued goal is answered CANCELED at once, a running solve stops at its next
        # iteration (the broker polls the goal's cancel state as well).
        with self._action_lock:
            job = self._action_jobs.get(bytes(goal_handle.goal_id.uuid))
        if job is not None:
            self.broker.cancel(job)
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
            except Exception:
                pass

        goal_id = bytes(goal_handle.goal_id.uuid)

        def register(job: Job):
            with self._action_lock:
                self._action_jobs[goal_id] = job

        try:
            job = self._submit(goal_handle.request.request, "action", on_progress=on_progress,
                               is_canceled=lambda: goal_handle.is_cancel_requested,
                               register=register)
            job.done.wait()
        finally:
            with self._action_lock:
                self._action_jobs.pop(goal_id, None)
        answer = job.reply
        if answer.error_code == PlannedTrajectory.CANCELED and job.cancel_requested:
            # canceled from the cancel callback: the goal enters CANCELING when it returns
            deadline = time.monotonic() + 5.0
            pause = threading.Event()
            while not goal_handle.is_cancel_requested and time.monotonic() < deadline:
                pause.wait(0.005)
        if answer.error_code == PlannedTrajectory.CANCELED and goal_handle.is_cancel_requested:
            goal_handle.canceled()
        elif answer.error_code == PlannedTrajectory.NONE:
            goal_handle.succeed()
        else:
            goal_handle.abort()
        return PlanTrajectoryAction.Result(result=answer)

    def _on_status(self, request, response):
        state = self.broker.snapshot()
        by_outcome = state.pop("answers_by_outcome")
        state["answers_by_code"] = {conv.error_code_name(conv.error_code(o)): n
                                    for o, n in by_outcome.items()}
        state["solver_builds"] = self.solver_builds
        state["worker"] = self.solver.status()
        state["node"] = self.memory_status()
        response.success = True
        response.message = json.dumps(to_jsonable(state))
        return response

    def memory_status(self) -> dict:
        """What the node's own process holds (its RSS and PSS) and the things it keeps
        that grow with traffic, each bounded (docs/reliability.md, "Memory")."""
        sample = memory_sample()
        return {"rss_bytes": sample["rss"], "pss_bytes": sample["pss"],
                "action_results_kept": len(getattr(self.action_server, "_goal_handles", ())),
                "action_result_timeout": float(self._p["action_result_timeout"])}

    # ------------------------------------------------------------------ shutdown
    def stop(self, timeout: float = 30.0):
        """Stop the broker: the running solve is canceled, queued requests answered."""
        self.broker.stop(timeout)

    def destroy_node(self):
        # once: a second call (a session that destroys the nodes it was given, after
        # their owner did) returns at once, as the action server cannot be destroyed twice
        if self._destroyed:
            return None
        self._destroyed = True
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
