"""The README's shell examples work when pasted into bash: each command line of its
bash blocks (and each inline ``-p name:=value``) is split into words by bash itself,
then taken as the program would take it: the nodes' ROS arguments by rcl (through
rclpy, nothing left over), erm-plan's by its argument parser, the YAML requests by the
converter ``ros2 topic pub`` stands for. Nothing is run."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest
import rclpy
from erm_planner.message_yaml import message_from_yaml
from erm_planner_msgs.msg import PlanRequest
from rclpy.context import Context
from rclpy.utilities import remove_ros_args

from erm_planner import cli

ROOT = Path(__file__).resolve().parents[2]
NODES = (".venv/bin/planner_node", ".venv/bin/simulator_node", "ros2 run erm_planner ")


def _commands(text: str) -> list[str]:
    """Every command line of the ```bash blocks (continuations joined)."""
    out = []
    for block in re.findall(r"```bash\n(.*?)```", text, flags=re.S):
        for line in block.replace("\\\n", " ").splitlines():
            if line.strip() and not line.lstrip().startswith("#"):
                out.append(line.strip())
    return out


def _words(command: str) -> list[str]:
    """``command`` split into words as bash does (quotes removed, comments dropped)."""
    done = subprocess.run(["bash", "-c", "words() { printf '%s\\0' \"$@\"; }; words "
                           + command], capture_output=True, text=True, timeout=30, cwd=ROOT)
    assert done.returncode == 0, f"bash refuses {command!r}: {done.stderr}"
    return done.stdout.split("\0")[:-1]


def _ros_args_ok(words: list[str]):
    """rcl takes ``words`` (program + ROS arguments) and nothing is left over."""
    leftover = remove_ros_args(words)
    assert leftover == words[:1], f"not ROS arguments: {leftover[1:]} in {words}"
    context = Context()
    rclpy.init(args=words, context=context)      # RCLError for a rule rcl cannot parse
    rclpy.shutdown(context=context)


README = (ROOT / "README.md").read_text()
COMMANDS = _commands(README)
NODE_LINES = [c for c in COMMANDS if c.startswith(NODES)]
CLI_LINES = [c for c in COMMANDS if c.startswith(".venv/bin/erm-plan ")]
# inline parameter examples: `-p name:=value`
INLINE_PARAMETERS = re.findall(r"`(-p [^`]*:=[^`]*)`", README)


def test_the_readme_has_the_examples_this_checks():
    assert len(NODE_LINES) >= 4 and len(CLI_LINES) >= 6 and len(INLINE_PARAMETERS) >= 2


@pytest.mark.parametrize("command", NODE_LINES)
def test_node_command_lines_are_ros_arguments_rcl_takes(command):
    words = _words(command)
    if words[:2] == ["ros2", "run"]:
        words = words[3:]
    _ros_args_ok(words)


@pytest.mark.parametrize("span", INLINE_PARAMETERS)
def test_inline_parameter_examples_are_rules_rcl_takes(span):
    _ros_args_ok(["simulator_node", "--ros-args"] + _words(span))


@pytest.mark.parametrize("command", CLI_LINES)
def test_erm_plan_command_lines_parse(command):
    words = _words(command)
    args = cli.build_parser().parse_args(words[1:])     # SystemExit on a bad line
    if getattr(args, "yaml", None):
        message_from_yaml(PlanRequest, args.yaml)


def test_ros2_topic_pub_examples_are_requests():
    pubs = [c for c in COMMANDS if c.startswith("ros2 topic pub")]
    assert pubs
    for command in pubs:
        words = _words(command)
        type_at = words.index("erm_planner_msgs/msg/PlanRequest")
        message_from_yaml(PlanRequest, words[type_at + 1])
