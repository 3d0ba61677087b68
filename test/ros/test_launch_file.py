"""launch/erm_planner.launch.py (for colcon users): it compiles, it starts the two
nodes by executables this package installs, with parameter files that exist, and
setup.py installs it. (The launch package is not on PyPI, so it is not run here.)"""

from __future__ import annotations

import ast
import py_compile
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
LAUNCH = ROOT / "launch" / "erm_planner.launch.py"


def _constants(tree) -> dict:
    out = {}
    for node in tree.body:
        if isinstance(node, ast.Assign) and isinstance(node.value, ast.Constant):
            for target in node.targets:
                if isinstance(target, ast.Name):
                    out[target.id] = node.value.value
    return out


def test_launch_file_compiles_and_names_existing_executables_and_parameter_files(tmp_path):
    py_compile.compile(str(LAUNCH), cfile=str(tmp_path / "launch.pyc"), doraise=True)
    tree = ast.parse(LAUNCH.read_text())
    names = _constants(tree)
    assert "generate_launch_description" in {n.name for n in tree.body
                                             if isinstance(n, ast.FunctionDef)}
    nodes = [call for call in ast.walk(tree) if isinstance(call, ast.Call)
             and getattr(call.func, "id", "") == "Node"]
    assert len(nodes) == 2
    executables = set()
    for call in nodes:
        keywords = {k.arg: k.value for k in call.keywords}
        value = keywords["executable"]
        executables.add(names[value.id] if isinstance(value, ast.Name) else value.value)
        assert names[keywords["package"].id] == "erm_planner"
        assert "parameters" in keywords
    setup_text = (ROOT / "setup.py").read_text()
    scripts = set(re.findall(r"'([\w-]+) = erm_planner[\w.]*:main'", setup_text))
    assert executables == {"planner_node", "simulator_node"} <= scripts
    for key in ("PLANNER_PARAMS", "SIMULATOR_PARAMS"):
        assert (ROOT / "config" / names[key]).is_file()
    # installed by setup.py into share/erm_planner/launch
    assert "'share/' + package_name + '/launch', sorted(glob('launch/*.launch.py'))" \
        in setup_text
    # the node names match the parameter files' top-level keys
    import yaml
    planner = yaml.safe_load((ROOT / "config" / names["PLANNER_PARAMS"]).read_text())
    simulator = yaml.safe_load((ROOT / "config" / names["SIMULATOR_PARAMS"]).read_text())
    node_names = {k.value.value for call in nodes for k in call.keywords if k.arg == "name"}
    assert node_names == set(planner) | set(simulator) == {"erm_planner", "erm_simulator"}
    # and the simulator parameters the launch file overrides exist
    from erm_planner.ros.simulator_node import PARAMETERS
    declared = {p.name for p in PARAMETERS}
    assert {"output_dir", "controller"} <= declared
