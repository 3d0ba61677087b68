"""The robots: one module per robot, each registering one :class:`RobotSpec`.

A robot is its model factory (symbolic dynamics and contacts, :mod:`.base`), its
scenario file ``config/<name>.yaml``, its study defaults (which sigma its sweep
varies, the replays' perturbations, its figures) and its display (the keypoints the
visualization draws, computed by the same symbolic model the planner uses, and the
base body's shape). Everything else (requests, planner, simulator, study, ROS nodes,
command line) looks a robot up here: ``get_robot(name)``, ``robot_names()``.

To add a robot: write ONE module ``erm_planner/robots/<name>.py`` (see ``block.py``)
that defines the factory and calls ``register(RobotSpec(name=..., factory=...,
scenario="<name>.yaml", study=StudyDefaults(...), display=Display(...)))``, and ONE
scenario file ``config/<name>.yaml``. Nothing else: the modules of this package are
found and imported here (all but ``base``, ``spec`` and names starting with ``_``).
"""

from __future__ import annotations

import importlib
import pkgutil

from .base import GRAVITY, Body, RobotModel, build_model
from .spec import ClearanceFigure, Display, RobotSpec, StudyDefaults

ROBOTS: dict[str, RobotSpec] = {}


def register(spec: RobotSpec) -> RobotSpec:
    """Add ``spec`` to the registry (each robot module calls this once)."""
    if spec.name in ROBOTS and ROBOTS[spec.name] is not spec:
        raise ValueError(f"robot {spec.name!r} is registered twice")
    ROBOTS[spec.name] = spec
    return spec


def robot_names() -> tuple[str, ...]:
    """The registered robots' names, sorted."""
    return tuple(sorted(ROBOTS))


def get_robot(name: str) -> RobotSpec:
    """The robot called ``name``; ValueError naming the known robots if there is none."""
    try:
        return ROBOTS[name]
    except (KeyError, TypeError):
        raise ValueError(f"model: unknown model {name!r}; expected one of "
                         f"{list(robot_names())}") from None


_NOT_ROBOTS = {"base", "spec"}
for _info in pkgutil.iter_modules(__path__):
    if _info.name not in _NOT_ROBOTS and not _info.name.startswith("_"):
        importlib.import_module(f"{__name__}.{_info.name}")

__all__ = ["GRAVITY", "Body", "RobotModel", "build_model", "ClearanceFigure", "Display",
           "RobotSpec", "StudyDefaults", "ROBOTS", "register", "robot_names", "get_robot"]
