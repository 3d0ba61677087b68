"""Helpers for launch-free ROS 2 tests of the nodes (used by test/ros/).

Test support only: it lives under test/ (``from support.ros_harness import ...``;
test/conftest.py puts test/ on sys.path; test/ros/conftest.py makes the ``harness``
fixture) and nothing under erm_planner/ imports it. It imports rclpy: only test/ros/ uses it.

* :func:`test_domain_id`: one ROS_DOMAIN_ID per test run (the environment's if set,
  as ``make test`` does, else a random one), exported so that node processes the
  tests start use it too, with ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST.
* :class:`NodeHarness`: one rclpy Context, the nodes under test plus a client node,
  and one MultiThreadedExecutor spinning in a background thread; closed at the end
  of each test.
* :class:`Inbox`: a subscription that collects messages; waits on a condition.
* :class:`AnswerLog`, :func:`load_request_corpus`: for the robustness tests in
  test/ros/: answers counted by request id, the corpus of hostile requests.
"""

from __future__ import annotations

import os
import threading
import time

from erm_planner.message_yaml import message_from_yaml
from erm_planner.tools.client import RosSession, isolate_ros_environment
from erm_planner.ros.qos import KEEP_ALL_LATCHED

_DOMAIN_ID: int | None = None


def test_domain_id() -> int:
    global _DOMAIN_ID
    if _DOMAIN_ID is None:
        isolate_ros_environment(os.environ)
        _DOMAIN_ID = int(os.environ["ROS_DOMAIN_ID"])
    return _DOMAIN_ID


test_domain_id.__test__ = False   # not a test, whatever pytest's name patterns say


class NodeHarness(RosSession):
    """A context with a client node and an executor thread; add nodes under test."""

    def __init__(self, threads: int = 8):
        super().__init__("test_client", domain_id=test_domain_id(), threads=threads)

    @property
    def client(self):
        return self.node

    @property
    def nodes(self):
        return self._extra_nodes

    def add(self, node):
        return self.add_node(node)

    def close(self, timeout_sec: float = 10.0):
        for node in self._extra_nodes:
            stop = getattr(node, "stop", None)
            if stop is not None:
                stop()
        super().close(timeout_sec)


class Inbox:
    """Collects the messages of one subscription."""

    def __init__(self, node, msg_type, topic: str, qos):
        self.messages = []
        self._cond = threading.Condition()
        self.sub = node.create_subscription(msg_type, topic, self._on_msg, qos)

    def _on_msg(self, msg):
        with self._cond:
            self.messages.append(msg)
            self._cond.notify_all()

    def wait_for(self, predicate, timeout: float = 60.0):
        """The first message for which ``predicate`` holds (None at the timeout)."""
        deadline = time.monotonic() + timeout
        with self._cond:
            while True:
                for msg in self.messages:
                    if predicate(msg):
                        return msg
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    return None
                self._cond.wait(remaining)

    def wait_count(self, predicate, count: int, timeout: float = 60.0) -> list:
        deadline = time.monotonic() + timeout
        with self._cond:
            while True:
                found = [m for m in self.messages if predicate(m)]
                remaining = deadline - time.monotonic()
                if len(found) >= count or remaining <= 0:
                    return found
                self._cond.wait(remaining)


# ---------------------------------------------------------------- robustness tests
class AnswerLog:
    """Every PlannedTrajectory on the planner's ~/trajectory, by request id and stamp.

    The subscription keeps all samples (KEEP_ALL), so a burst of answers is counted
    exactly: ``count(id)`` is how many answers carried that id.
    """

    def __init__(self, node, planner: str = "/erm_planner"):
        from erm_planner_msgs.msg import PlannedTrajectory

        self._cond = threading.Condition()
        self.by_id: dict[str, list] = {}
        self.total = 0
        self.sub = node.create_subscription(PlannedTrajectory, f"{planner}/trajectory",
                                            self._on_msg, KEEP_ALL_LATCHED)

    def _on_msg(self, msg):
        with self._cond:
            self.by_id.setdefault(msg.request_id, []).append(msg)
            self.total += 1
            self._cond.notify_all()

    def count(self, request_id: str) -> int:
        with self._cond:
            return len(self.by_id.get(request_id, []))

    def wait_ids(self, ids, timeout: float) -> set:
        """Wait until every id in ``ids`` has an answer; the ids still missing."""
        ids = set(ids)
        deadline = time.monotonic() + timeout
        with self._cond:
            while True:
                missing = {i for i in ids if i not in self.by_id}
                remaining = deadline - time.monotonic()
                if not missing or remaining <= 0:
                    return missing
                self._cond.wait(remaining)

    def wait_stamp(self, stamp, timeout: float, request_id: str | None = None):
        """The answer to the request stamped ``stamp`` (and with ``request_id``)."""
        key = (int(stamp.sec), int(stamp.nanosec))
        deadline = time.monotonic() + timeout
        with self._cond:
            while True:
                for rid, msgs in self.by_id.items():
                    if request_id is not None and rid != request_id:
                        continue
                    for m in msgs:
                        s = m.request.header.stamp
                        if (int(s.sec), int(s.nanosec)) == key:
                            return m
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    return None
                self._cond.wait(remaining)


def add_planner(harness: NodeHarness, job_function=None, **params):
    """A PlannerNode with these parameter overrides, spun by ``harness``; its solves run
    ``job_function`` (e.g. :func:`support.faults.faulty_job`) if given."""
    from rclpy.parameter import Parameter

    from erm_planner.ros.planner_node import PlannerNode
    extra = {"job_function": job_function} if job_function is not None else {}
    return harness.add(PlannerNode(context=harness.context, parameter_overrides=[
        Parameter(k, value=v) for k, v in params.items()], **extra))


class PlannerCalls:
    """Service, action and ~/status clients of the planner node ``/erm_planner``."""

    def __init__(self, harness: NodeHarness, timeout: float = 120.0):
        from erm_planner_msgs.srv import PlanTrajectory as PlanTrajectoryService
        from std_srvs.srv import Trigger

        from erm_planner.tools.client import PlanClient
        from erm_planner.ros.qos import DEFAULT_SERVICE_QOS, SERVICE_QOS
        node = harness.client
        self.timeout = timeout
        self.client = PlanClient(node)
        self._request_type = PlanTrajectoryService.Request
        self._trigger = Trigger.Request
        self.service = node.create_client(PlanTrajectoryService, "/erm_planner/plan",
                                          qos_profile=SERVICE_QOS)
        self.status_client = node.create_client(Trigger, "/erm_planner/status",
                                                qos_profile=DEFAULT_SERVICE_QOS)
        assert self.service.wait_for_service(timeout_sec=30.0)
        assert self.status_client.wait_for_service(timeout_sec=30.0)

    def call_async(self, yaml_text: str):
        from erm_planner_msgs.msg import PlanRequest

        return self.service.call_async(self._request_type(
            request=message_from_yaml(PlanRequest, yaml_text)))

    def call(self, yaml_text: str, timeout: float | None = None):
        from erm_planner.tools.client import wait_future
        future = self.call_async(yaml_text)
        assert wait_future(future, timeout or self.timeout), yaml_text
        return future.result().result

    def status(self) -> dict:
        import json

        from erm_planner.tools.client import wait_future
        future = self.status_client.call_async(self._trigger())
        assert wait_future(future, 30.0)
        return json.loads(future.result().message)


def load_request_corpus(path) -> list[dict]:
    """The hostile-request corpus (test/data/hostile_requests.yaml) as a flat list.

    Each case: ``name``, ``request`` (a dict in the YAML form ``ros2 topic pub`` takes,
    without request_id), ``code`` (PlannedTrajectory error code name), ``field`` (a
    name the error_msg must contain, or None) and optional flags ``request_id``
    (a fixed id; "" = let the node assign one), ``request_id_suffix``,
    ``inflight_duplicate`` (sent with the id of a request being solved). Values
    ``{repeat: X, count: N}`` expand to N copies of X (a string when X is one).
    The ``non_finite`` matrix expands to one case per field and value.
    """
    import copy

    import yaml

    with open(path) as f:
        data = yaml.safe_load(f)
    base = data.get("base", {})

    def expand(value):
        if isinstance(value, dict):
            if set(value) == {"repeat", "count"}:
                x, n = value["repeat"], int(value["count"])
                return x * n if isinstance(x, str) else [x] * n
            return {k: expand(v) for k, v in value.items()}
        if isinstance(value, list):
            return [expand(v) for v in value]
        return value

    def merged(extra: dict) -> dict:
        out = copy.deepcopy(base)
        for key, value in extra.items():
            if isinstance(value, dict) and isinstance(out.get(key), dict):
                out[key] = {**out[key], **value}
            else:
                out[key] = value
        return out

    cases = []
    for case in data["cases"]:
        case = dict(case)
        case["request"] = expand(merged(case.get("request", {})))
        if "request_id" in case:
            case["request_id"] = expand(case["request_id"])
        case.setdefault("field", None)
        cases.append(case)
    matrix = data.get("non_finite")
    if matrix:
        for entry in matrix["fields"]:
            for label, value in zip(matrix["labels"], matrix["values"]):
                path = entry["path"]
                template = entry.get("template")
                if template is not None:
                    field_value = [value if t == "X" else t for t in template]
                else:
                    field_value = value
                request = {}
                node = request
                parts = path.split(".")
                for part in parts[:-1]:
                    node = node.setdefault(part, {})
                node[parts[-1]] = field_value
                cases.append({"name": f"{label}-{path.replace('.', '-')}",
                              "request": merged(request), "code": entry["code"],
                              "field": entry.get("field", parts[-1])})
    names = [c["name"] for c in cases]
    assert len(names) == len(set(names)), "corpus case names must be unique"
    return cases
