"""The ROS harness for the tests that need rclpy or DDS (every test here is marked ``ros``
by test/conftest.py)."""

import gc

import pytest

from support.ros_harness import NodeHarness


@pytest.fixture
def harness():
    """A NodeHarness (test/support/ros_harness.py: its own rclpy Context and executor) for
    one test, closed after it; a module needing another (more threads) defines its own."""
    # nodes an earlier test left to the garbage collector are collected now, before this
    # test's nodes exist: rcl keeps one /rosout publisher per logger name, and a node of
    # the same name collected later would unregister the publisher of this test's node
    gc.collect()
    h = NodeHarness()
    yield h
    h.close()
