"""Scenarios: the per-robot defaults in ``config/<model>.yaml``."""

from __future__ import annotations

import copy
import os
import sys
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from .robots import get_robot, robot_names


def config_dir() -> Path:
    """Where the scenario YAML files live.

    ``$ERM_PLANNER_CONFIG_DIR`` if set; else the source tree's ``config/`` (editable
    installs, tests); else the installed ``share/erm_planner/config``.
    """
    env = os.environ.get("ERM_PLANNER_CONFIG_DIR")
    if env:
        return Path(env)
    source = Path(__file__).resolve().parent.parent / "config"
    if (source / "block.yaml").exists():
        return source
    installed = Path(sys.prefix) / "share" / "erm_planner" / "config"
    if installed.exists():
        return installed
    try:
        from ament_index_python.packages import get_package_share_directory
        return Path(get_package_share_directory("erm_planner")) / "config"
    except Exception:  # noqa: BLE001 - ament index absent or package not registered
        return source


@dataclass
class Scenario:
    model: str
    duration: float
    knots: int
    initial_state: list
    goal_state: list
    state_weights: list
    control_weights: list
    terrain: dict
    erm_weight: float
    force_units: str = "force"
    distance_scale: float = 1.0
    initial_guess: str = "linear"
    reference: dict = field(default_factory=lambda: {"relaxation_schedule": [0.0]})
    erm: dict = field(default_factory=dict)
    worst_case: dict = field(default_factory=dict)
    solver: dict = field(default_factory=dict)
    source: str = ""

    @property
    def reference_schedule(self) -> list[float]:
        return [float(s) for s in self.reference.get("relaxation_schedule", [0.0])]

    @property
    def erm_schedule(self) -> list[float]:
        return [float(s) for s in self.erm.get("relaxation_schedule", [0.0])]

    @property
    def default_erm_handling(self) -> str:
        return self.erm.get("default_handling", "erm-friction")

    @property
    def worst_case_frictions(self) -> list[float]:
        return [float(m) for m in self.worst_case.get("frictions", [0.3, 0.7])]


_YAML_CACHE: dict = {}


def _parsed_yaml(path: Path):
    """yaml.safe_load of ``path``, parsed again only when the file changes (~6 ms a request)."""
    st = path.stat()
    key = (str(path.resolve()), st.st_mtime_ns, st.st_size)
    if key not in _YAML_CACHE:
        with open(path) as f:
            _YAML_CACHE[key] = yaml.safe_load(f) or {}
    return _YAML_CACHE[key]


def load_scenario(name_or_path: str) -> Scenario:
    """Load ``config/<name>.yaml`` for a model name, or a YAML file by path."""
    path = Path(name_or_path)
    if name_or_path in robot_names():
        path = config_dir() / get_robot(name_or_path).scenario
    if not path.exists():
        raise ValueError(f"scenario: no scenario file {str(path)!r}")
    data = copy.deepcopy(_parsed_yaml(path))
    if not isinstance(data, dict):
        raise ValueError(f"scenario: {path} does not hold a mapping")
    known = set(Scenario.__dataclass_fields__) - {"source"}
    unknown = set(data) - known
    if unknown:
        raise ValueError(f"scenario: {path}: unknown keys {sorted(unknown)}")
    missing = [k for k in ("model", "duration", "knots", "initial_state", "goal_state",
                           "state_weights", "control_weights", "terrain", "erm_weight")
               if k not in data]
    if missing:
        raise ValueError(f"scenario: {path}: missing keys {missing}")
    return Scenario(**data, source=str(path))
