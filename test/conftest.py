"""Shared fixtures (one planner per session so tests reuse built solvers) and the tiers.

test/ is put on sys.path so that tests import their support code as
``from support.numerics import ...`` (it is not part of the erm_planner package).

The tiers (pytest.ini, ``make test-unit`` / ``test-fast`` / ``test``) are kept here:

* every test under test/ros/ is marked ``ros`` and no test elsewhere may be: test/ros/
  holds what imports rclpy or talks DDS, and its conftest.py holds the ROS harness;
* a run that collects no test from test/ros/ (the unit tier, or any run of the other
  folders) fails if rclpy was imported in its process, naming the first importer.

Nothing here imports rclpy.
"""

import os
import sys
import traceback
from pathlib import Path

import pytest

_TEST_DIR = os.path.dirname(os.path.abspath(__file__))
if _TEST_DIR not in sys.path:
    sys.path.insert(0, _TEST_DIR)

from erm_planner.planner import Planner, PlanRequest  # noqa: E402  (after the sys.path entry)
from support.robot_registry import registry_restored  # noqa: E402

ROS_DIR = Path(_TEST_DIR) / "ros"


class _FirstImport:
    """A meta path finder that finds nothing and keeps the stack of the first import of
    ``name``: the guard's error names what pulled it in."""

    def __init__(self, name: str):
        self.name = name
        self.stack: list[str] | None = None

    def find_spec(self, fullname, path=None, target=None):
        if fullname == self.name and self.stack is None:
            self.stack = [frame for frame in traceback.format_stack()[:-1]
                          if "<frozen " not in frame and "/pytest/" not in frame
                          and "/_pytest/" not in frame and "/pluggy/" not in frame][-6:]
        return None


_RCLPY_IMPORT = _FirstImport("rclpy")


_COLLECTED_ROS = pytest.StashKey[bool]()


def pytest_configure(config):
    if "rclpy" not in sys.modules:
        sys.meta_path.insert(0, _RCLPY_IMPORT)
    config.stash[_COLLECTED_ROS] = False


def _in_ros_dir(item) -> bool:
    return ROS_DIR in Path(item.path).parents


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(config, items):
    """Mark test/ros/ ``ros`` (before ``-m`` deselects), refuse a ``ros`` mark elsewhere,
    and note whether this run collected any ROS test."""
    misplaced = []
    for item in items:
        if _in_ros_dir(item):
            item.add_marker(pytest.mark.ros)
            config.stash[_COLLECTED_ROS] = True
        elif item.get_closest_marker("ros") is not None:
            misplaced.append(item.nodeid)
    if misplaced:
        raise pytest.UsageError(
            f"tests marked ros outside test/ros/: {misplaced}; a test that needs rclpy or "
            f"DDS goes in test/ros/ (which marks it), the others lose the mark")


@pytest.hookimpl(trylast=True)
def pytest_sessionfinish(session, exitstatus):
    """The unit tier's promise: no rclpy in a process that ran no ROS test."""
    if session.config.stash.get(_COLLECTED_ROS, True) or "rclpy" not in sys.modules:
        return
    where = "".join(_RCLPY_IMPORT.stack or ["(imported before the tests started)\n"])
    reporter = session.config.pluginmanager.get_plugin("terminalreporter")
    text = (f"rclpy was imported by a run without test/ros/: a test outside test/ros/ "
            f"pulled in ROS; move it to test/ros/ or import the ROS-free module. First "
            f"import:\n{where}")
    if reporter is not None:
        reporter.write_sep("=", "rclpy imported outside test/ros/", red=True)
        reporter.write_line(text)
    else:
        print(text, file=sys.stderr)
    session.exitstatus = pytest.ExitCode.TESTS_FAILED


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
    with registry_restored():
        yield
