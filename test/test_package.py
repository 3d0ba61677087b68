"""The package manifest names every ROS package and Python module the code imports."""

from __future__ import annotations

import ast
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
# Python modules that are pip-only (no rosdep key; listed in package.xml's comment)
PIP_ONLY = {"casadi": "casadi", "mcap": "mcap", "mcap_ros2": "mcap-ros2-support",
            "distributed": "distributed", "dask": "dask", "foxglove": "foxglove-sdk",
            "adam": "adam-robotics"}
ROSDEP_KEYS = {"numpy": "python3-numpy", "yaml": "python3-yaml",
               "matplotlib": "python3-matplotlib"}


def _imported_top_level_modules() -> set[str]:
    names = set()
    for path in (ROOT / "erm_planner").rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                names |= {alias.name.split(".")[0] for alias in node.names}
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names.add(node.module.split(".")[0])
    return names - set(sys.stdlib_module_names) - {"erm_planner", "__future__"}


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


def test_license_matches_the_manifest():
    root = ET.parse(ROOT / "package.xml").getroot()
    assert root.find("license").text == "Apache-2.0"
    assert "Apache License" in (ROOT / "LICENSE").read_text()[:200]
