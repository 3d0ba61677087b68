"""Helpers for launch-free ROS 2 tests of the nodes (used by test/test_ros_*.py).

* :func:`test_domain_id`: one ROS_DOMAIN_ID per test run (the environment's if set,
  as ``make test`` does, else a random one), exported so that node processes the
  tests start use it too, with ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST.
* :class:`NodeHarness`: one rclpy Context, the nodes under test plus a client node,
  and one MultiThreadedExecutor spinning in a background thread; closed at the end
  of each test.
* :class:`Inbox`: a subscription that collects messages; waits on a condition.
"""

from __future__ import annotations

import os
import threading
import time

import rclpy
from rclpy.executors import MultiThreadedExecutor

from .client import isolate_ros_environment

_DOMAIN_ID: int | None = None


def test_domain_id() -> int:
    global _DOMAIN_ID
    if _DOMAIN_ID is None:
        isolate_ros_environment(os.environ)
        _DOMAIN_ID = int(os.environ["ROS_DOMAIN_ID"])
    return _DOMAIN_ID


test_domain_id.__test__ = False   # not a test, whatever pytest's name patterns say


class NodeHarness:
    """A context with a client node and an executor thread; add nodes under test."""

    def __init__(self, threads: int = 8):
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=test_domain_id())
        self.executor = MultiThreadedExecutor(num_threads=threads, context=self.context)
        self.client = rclpy.create_node("test_client", context=self.context)
        self.executor.add_node(self.client)
        self.nodes = []
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self):
        try:
            self.executor.spin()
        except Exception:  # noqa: BLE001 - context shut down under the executor
            pass

    def add(self, node):
        self.nodes.append(node)
        self.executor.add_node(node)
        return node

    def close(self):
        for node in self.nodes:
            stop = getattr(node, "stop", None)
            if stop is not None:
                stop()
        self.executor.shutdown(timeout_sec=10.0)
        for node in self.nodes:
            node.destroy_node()
        self.client.destroy_node()
        self.context.try_shutdown()
        self._thread.join(10.0)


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
