"""The robot registry put back as it was (test support, ROS-free)."""

from __future__ import annotations

from contextlib import contextmanager


@contextmanager
def registry_restored():
    """Robots registered inside the block (robot descriptions a test loads) are gone
    after it, so other tests see only the robots registered before."""
    from erm_planner import robots

    saved, by_path = dict(robots.ROBOTS), dict(robots._BY_PATH)
    try:
        yield
    finally:
        robots.ROBOTS.clear()
        robots.ROBOTS.update(saved)
        robots._BY_PATH.clear()
        robots._BY_PATH.update(by_path)
