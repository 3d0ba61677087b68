"""The package manifest names every ROS package and Python module the code imports."""

from __future__ import annotations

import ast
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
# Python modules that are pip-only (no rosdep key; listed in package.xml's comment and
# installed by the colcon pip lines of the README and docs/colcon.md)
PIP_ONLY = {"distributed": "distributed", "dask": "dask", "foxglove": "foxglove-sdk",
            "adam": "adam-robotics"}
# module -> its rosdep key (ros/rosdistro rosdep/python.yaml); mcap itself has none, and
# mcap-ros2-support's pip install brings it
ROSDEP_KEYS = {"numpy": "python3-numpy", "yaml": "python3-yaml",
               "matplotlib": "python3-matplotlib", "casadi": "casadi-pip",
               "mcap": "mcap-ros2-support", "mcap_ros2": "mcap-ros2-support"}


def _imported_top_level_modules() -> set[str]:
    names = set()
    for path in (ROOT / "erm_planner").rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                names |= {alias.name.split(".")[0] for alias in node.names}
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names.add(node.module.split(".")[0])
    return names - set(sys.stdlib_module_names) - {"erm_planner", "__future__"}


@pytest.mark.heavy
def test_package_xml_declares_every_import():
    root = ET.parse(ROOT / "package.xml").getroot()
    depends = {e.text for e in root.iter() if e.tag in ("depend", "exec_depend")}
    missing = []
    for module in sorted(_imported_top_level_modules()):
        if module in PIP_ONLY:
            assert PIP_ONLY[module] in (ROOT / "package.xml").read_text(), module
            continue
        key = ROSDEP_KEYS.get(module, module)
        if key not in depends:
            missing.append(key)
    assert not missing, f"package.xml lacks exec_depend for {missing}"


def _pip_lines(text: str) -> list[str]:
    return [line for line in text.splitlines() if line.strip().startswith("pip install")]


def test_colcon_pip_lines_install_every_pip_only_import():
    """On a ROS install rosdep installs what has a key; the README's and docs/colcon.md's
    pip lines must install the rest (a robot from URDF or a study fails without)."""
    for doc in ("README.md", "docs/colcon.md"):
        text = (ROOT / doc).read_text()
        start = text.index("```bash", text.index("colcon"))    # the first colcon block
        colcon = text[start:text.index("```", start + 7)]
        pip = " ".join(_pip_lines(colcon))
        assert "rosdep install" in colcon, doc
        for module, name in PIP_ONLY.items():
            assert name in pip, f"{doc}: the colcon pip line lacks {name} (for {module})"


def test_license_matches_the_manifest():
    root = ET.parse(ROOT / "package.xml").getroot()
    assert root.find("license").text == "Apache-2.0"
    assert "Apache License" in (ROOT / "LICENSE").read_text()[:200]
