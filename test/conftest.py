"""Shared fixtures: one planner per session so tests reuse built solvers.

test/ is put on sys.path so that tests import their support code as
``from support.ros_harness import ...`` (it is not part of the erm_planner package).
"""

import os
import sys

import pytest

_TEST_DIR = os.path.dirname(os.path.abspath(__file__))
if _TEST_DIR not in sys.path:
    sys.path.insert(0, _TEST_DIR)

from erm_planner.planner import Planner, PlanRequest  # noqa: E402  (after the sys.path entry)


@pytest.fixture(scope="session")
def planner():
    return Planner()


@pytest.fixture(scope="session")
def block_reference(planner, tmp_path_factory):
    """The block reference plan, written to and read back from JSON."""
    result = planner.plan(PlanRequest(model="block", method="reference", request_id="ref"))
    path = tmp_path_factory.mktemp("plans") / "block_reference.json"
    result.to_json(path)
    return result, path


@pytest.fixture
def robot_registry_restored():
    """Robots a test registers (robot descriptions) are gone after it, so other tests see
    only the built-in robots."""
    from erm_planner import robots

    saved, by_path = dict(robots.ROBOTS), dict(robots._BY_PATH)
    yield
    robots.ROBOTS.clear()
    robots.ROBOTS.update(saved)
    robots._BY_PATH.clear()
    robots._BY_PATH.update(by_path)


@pytest.fixture
def harness():
    """A NodeHarness (test/support/ros_harness.py: its own rclpy Context and executor) for
    one test, closed after it; a module needing another (more threads) defines its own."""
    from support.ros_harness import NodeHarness

    h = NodeHarness()
    yield h
    h.close()
