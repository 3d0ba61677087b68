"""Node-side ROS code: start the nodes as processes, as ``ros2 run`` / ``ros2 launch`` would.

(ros2launch is not on PyPI.) Used by ``erm-plan demo`` and by the tests that run the
nodes as separate processes. Environment isolation (ROS_DOMAIN_ID, LOCALHOST
discovery) is the caller's: see :func:`erm_planner.tools.client.isolate_ros_environment`.
"""

from __future__ import annotations

import shutil
import signal
import subprocess
import sys
from pathlib import Path


def _console_script(name: str) -> list[str]:
    """The console script next to this Python (.venv/bin), else ``python -m``."""
    candidate = Path(sys.executable).parent / name
    if candidate.exists():
        return [str(candidate)]
    found = shutil.which(name)
    if found:
        return [found]
    return [sys.executable, "-m", f"erm_planner.ros.{name}"]


def start_node(name: str, ros_args: list[str], log_path: Path, env=None) -> subprocess.Popen:
    """Start ``planner_node`` / ``simulator_node`` as a user would, logging to a file."""
    log_path.parent.mkdir(parents=True, exist_ok=True)
    log = open(log_path, "w")
    try:
        return subprocess.Popen(_console_script(name) + ["--ros-args", *ros_args],
                                stdout=log, stderr=subprocess.STDOUT, env=env,
                                stdin=subprocess.DEVNULL)
    finally:
        log.close()


# s a node may take to stop after SIGINT: longer than the simulator node's own drain of
# the replay batch it is working on (SimulatorNode.stop, 30 s), so a node that is
# finishing its work is not killed in the middle of it
STOP_TIMEOUT = 45.0


def stop_node(proc: subprocess.Popen, timeout: float = STOP_TIMEOUT) -> int:
    """SIGINT (what Ctrl-C sends), then SIGKILL after ``timeout``."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(5)
    return proc.returncode
