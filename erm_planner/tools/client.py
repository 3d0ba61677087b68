"""Client side: send PlanRequests to a running planner node and wait for the answers.

Used by ``erm-plan request``, ``erm-plan demo`` and the tests. A :class:`RosSession`
owns one rclpy Context, one node and one executor spinning in a background thread;
waits are on threading events with timeouts (set from callbacks), never sleeps.
"""

from __future__ import annotations

import os
import random
import threading
import time
import uuid
from collections.abc import Callable

import rclpy
from erm_planner_msgs.action import PlanTrajectory as PlanTrajectoryAction
from erm_planner_msgs.msg import PlannedTrajectory, PlanRequest, ReplayReport
from erm_planner_msgs.srv import PlanTrajectory as PlanTrajectoryService
from rclpy.action import ActionClient
from rclpy.executors import MultiThreadedExecutor

from ..ros import conversions as conv
from ..ros.qos import (ACTION_FEEDBACK_QOS, ACTION_STATUS_QOS, DEFAULT_SERVICE_QOS, LATCHED,
                       REQUEST_QOS)

PLANNER = "/erm_planner"
SIMULATOR = "/erm_simulator"
VIA = ("topic", "service", "action")

def isolate_ros_environment(env=None) -> dict:
    """Keep DDS traffic on this machine and, if none is set, pick a ROS_DOMAIN_ID."""
    env = os.environ if env is None else env
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    if not env.get("ROS_DOMAIN_ID"):
        env["ROS_DOMAIN_ID"] = str(random.SystemRandom().randint(1, 101))
    return env


def wait_until(predicate: Callable[[], bool], timeout: float, interval: float = 0.02) -> bool:
    """Poll ``predicate`` (a graph query, a count) until true or ``timeout`` s pass."""
    deadline = time.monotonic() + timeout
    pause = threading.Event()
    while True:
        if predicate():
            return True
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            return False
        pause.wait(min(interval, remaining))


def wait_future(future, timeout: float) -> bool:
    """Wait (from a thread that does not spin) for an rclpy Future to complete."""
    done = threading.Event()
    future.add_done_callback(lambda _f: done.set())
    return done.wait(timeout) or future.done()


class RosSession:
    """A context, a node and a spinning executor, for clients and tests."""

    def __init__(self, node_name: str = "erm_plan_client", *, args=None,
                 domain_id: int | None = None, threads: int = 4):
        self.context = rclpy.Context()
        rclpy.init(args=args, context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node(node_name, context=self.context)
        self.executor = MultiThreadedExecutor(num_threads=threads, context=self.context)
        self.executor.add_node(self.node)
        self._extra_nodes: list = []
        self._thread = threading.Thread(target=self._spin, name=f"{node_name}_spin",
                                        daemon=True)
        self._thread.start()

    def _spin(self):
        try:
            self.executor.spin()
        except Exception:
            pass

    def add_node(self, node):
        self.executor.add_node(node)
        self._extra_nodes.append(node)
        return node

    def close(self, timeout_sec: float = 5.0):
        self.executor.shutdown(timeout_sec=timeout_sec)
        for node in self._extra_nodes:
            node.destroy_node()
        self.node.destroy_node()
        self.context.try_shutdown()
        self._thread.join(timeout_sec)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


class PlanClient:
    """Talks to a planner node over its topic, service or action."""

    def __init__(self, node, planner: str = PLANNER):
        self.node = node
        self.planner = planner
        self._lock = threading.Lock()
        self._waiters: dict[tuple, list] = {}
        self.received: list[PlannedTrajectory] = []
        self.goal_pub = node.create_publisher(PlanRequest, f"{planner}/goal", REQUEST_QOS)
        self.trajectory_sub = node.create_subscription(
            PlannedTrajectory, f"{planner}/trajectory", self._on_trajectory, LATCHED)
        self.service = node.create_client(PlanTrajectoryService, f"{planner}/plan",
                                          qos_profile=DEFAULT_SERVICE_QOS)
        self.action = ActionClient(node, PlanTrajectoryAction, f"{planner}/plan_trajectory",
                                   goal_service_qos_profile=DEFAULT_SERVICE_QOS,
                                   result_service_qos_profile=DEFAULT_SERVICE_QOS,
                                   cancel_service_qos_profile=DEFAULT_SERVICE_QOS,
                                   feedback_sub_qos_profile=ACTION_FEEDBACK_QOS,
                                   status_sub_qos_profile=ACTION_STATUS_QOS)

    # -- answers on ~/trajectory, matched by (request_id, request stamp)
    @staticmethod
    def _key(msg_request_id: str, stamp) -> tuple:
        return (msg_request_id, int(stamp.sec), int(stamp.nanosec))

    def _on_trajectory(self, msg: PlannedTrajectory):
        key = self._key(msg.request_id, msg.request.header.stamp)
        with self._lock:
            self.received.append(msg)
            waiter = self._waiters.get(key)
            if waiter is not None and waiter[1] is None:
                waiter[1] = msg
                waiter[0].set()

    def prepare(self, request: PlanRequest) -> PlanRequest:
        """Give ``request`` an id and a stamp if it has none (they identify the answer)."""
        if not request.request_id:
            request.request_id = f"client-{uuid.uuid4().hex[:8]}"
        if request.header.stamp.sec == 0 and request.header.stamp.nanosec == 0:
            request.header.stamp = self.node.get_clock().now().to_msg()
        return request

    def expect(self, request: PlanRequest) -> list:
        """Register interest in the answer to ``request`` (call before sending)."""
        key = self._key(request.request_id, request.header.stamp)
        with self._lock:
            waiter = self._waiters.setdefault(key, [threading.Event(), None])
            for msg in self.received:
                if self._key(msg.request_id, msg.request.header.stamp) == key:
                    waiter[1] = msg
                    waiter[0].set()
        return waiter

    def wait_for_planner(self, via: str, timeout: float) -> bool:
        if via == "topic":
            return wait_until(lambda: self.goal_pub.get_subscription_count() > 0
                              and self.node.count_publishers(f"{self.planner}/trajectory") > 0,
                              timeout)
        if via == "service":
            return self.service.wait_for_service(timeout_sec=timeout)
        return self.action.wait_for_server(timeout_sec=timeout)

    def request(self, request: PlanRequest, via: str = "topic", timeout: float = 300.0,
                on_feedback: Callable | None = None) -> PlannedTrajectory:
        """Send ``request`` and return its PlannedTrajectory.

        Raises TimeoutError when the planner is not found or does not answer in time
        (an action goal is then canceled).
        """
        if via not in VIA:
            raise ValueError(f"via: expected one of {VIA}, got {via!r}")
        deadline = time.monotonic() + timeout
        self.prepare(request)
        if not self.wait_for_planner(via, min(timeout, 30.0)):
            raise TimeoutError(f"no planner found on {self.planner} ({via}) "
                               f"(ROS_DOMAIN_ID={os.environ.get('ROS_DOMAIN_ID', '0')})")
        if via == "topic":
            waiter = self.expect(request)
            self.goal_pub.publish(request)
            if not waiter[0].wait(max(0.0, deadline - time.monotonic())):
                raise TimeoutError(f"no answer to {request.request_id!r} on "
                                   f"{self.planner}/trajectory within {timeout:g} s")
            return waiter[1]
        if via == "service":
            future = self.service.call_async(PlanTrajectoryService.Request(request=request))
            if not wait_future(future, max(0.0, deadline - time.monotonic())):
                raise TimeoutError(f"service {self.planner}/plan: no answer to "
                                   f"{request.request_id!r} within {timeout:g} s")
            return future.result().result
        goal = self.send_goal(request, on_feedback, timeout)
        return self.goal_result(goal, max(0.0, deadline - time.monotonic()))

    # -- action pieces (tests use them to cancel)
    def send_goal(self, request: PlanRequest, on_feedback=None, timeout: float = 30.0):
        self.prepare(request)
        if not self.action.wait_for_server(timeout_sec=timeout):
            raise TimeoutError(f"action server {self.planner}/plan_trajectory not found")
        future = self.action.send_goal_async(
            PlanTrajectoryAction.Goal(request=request),
            feedback_callback=(lambda fb: on_feedback(fb.feedback)) if on_feedback else None)
        if not wait_future(future, timeout):
            raise TimeoutError("the action server did not answer the goal request")
        handle = future.result()
        if not handle.accepted:
            raise RuntimeError(f"goal {request.request_id!r} was rejected")
        return handle

    def goal_result(self, handle, timeout: float) -> PlannedTrajectory:
        future = handle.get_result_async()
        if not wait_future(future, timeout):
            cancel = handle.cancel_goal_async()
            wait_future(cancel, 5.0)
            raise TimeoutError(f"no action result within {timeout:g} s (goal canceled)")
        return future.result().result.result

    def cancel(self, handle, timeout: float = 10.0):
        future = handle.cancel_goal_async()
        if not wait_future(future, timeout):
            raise TimeoutError("the action server did not answer the cancel request")
        return future.result()


class ReplayCollector:
    """Collects ReplayReports from the simulator node, grouped by request id."""

    def __init__(self, node, simulator: str = SIMULATOR):
        self._lock = threading.Condition()
        self.reports: dict[str, list[ReplayReport]] = {}
        self.sub = node.create_subscription(ReplayReport, f"{simulator}/replay",
                                            self._on_report, LATCHED)

    def _on_report(self, msg: ReplayReport):
        with self._lock:
            self.reports.setdefault(msg.request_id, []).append(msg)
            self._lock.notify_all()

    def wait(self, request_id: str, count: int, timeout: float) -> list[ReplayReport]:
        """The reports of ``request_id`` once ``count`` have arrived (or at the timeout)."""
        deadline = time.monotonic() + timeout
        with self._lock:
            while len(self.reports.get(request_id, [])) < count:
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    break
                self._lock.wait(remaining)
            return list(self.reports.get(request_id, []))


def summarize(msg: PlannedTrajectory) -> str:
    """A few lines about an answer, for a terminal."""
    head = f"{msg.request_id}: {conv.answer_label(msg.error_code)}"
    req = msg.request
    lines = [f"{head} ({req.model} {req.method}"
             + (f", {req.contact_handling}" if req.contact_handling else "") + ")"]
    if msg.error_code != PlannedTrajectory.NONE:
        lines.append(f"  error: {msg.error_msg}")
    if msg.num_knots:
        arrays = conv.trajectory_arrays(msg)
        q_final = ", ".join(f"{n}={x:.4g}" for n, x in zip(msg.coordinate_names,
                                                           arrays["q"][-1]))
        lines.append(f"  solver {msg.solver_status}: {msg.iterations} iterations, "
                     f"{msg.solve_time:.3f} s, cost {msg.cost:.6g}, "
                     f"max complementarity {msg.max_complementarity_violation:.2e}")
        lines.append(f"  {msg.num_knots} knots over {arrays['time'][-1]:.3g} s; "
                     f"final q: {q_final}")
    return "\n".join(lines)
