"""The ROS harness for the tests that need rclpy or DDS (every test here is marked ``ros``
by test/conftest.py)."""

import pytest

from support.ros_harness import NodeHarness


@pytest.fixture
def harness():
    """A NodeHarness (test/support/ros_harness.py: its own rclpy Context and executor) for
    one test, closed after it; a module needing another (more threads) defines its own."""
    h = NodeHarness()
    yield h
    h.close()
