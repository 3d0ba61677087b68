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

import argparse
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


_BY_PATH: dict[str, str] = {}     # resolved description path -> registered robot name


def is_description_path(name_or_path) -> bool:
    """Whether a model argument names a robot description file (``*.yaml`` / ``*.yml``)
    rather than a registered robot."""
    return isinstance(name_or_path, str) and name_or_path.endswith((".yaml", ".yml"))


def load_robot(path: str) -> RobotSpec:
    """Load the robot description (docs/robots.md) at ``path`` and register its robot.

    The same file again gives the robot registered from it. A description whose robot
    name is taken by another robot (a built-in one, or one from another description or
    from a changed file) is an error: one name, one robot, so two descriptions never
    share a model or a solver. ValueError naming the item for a bad description.
    """
    from .urdf import load_description
    from pathlib import Path

    resolved = str(Path(path).expanduser().resolve())
    spec = load_description(resolved)
    known = ROBOTS.get(spec.name)
    if known is not None:
        if known.source == resolved and known.identity == spec.identity:
            return known
        origin = f"from {known.source!r}" if known.source else "as a built-in robot"
        raise ValueError(f"model: robot description {resolved!r}: its name {spec.name!r} "
                         f"is already registered {origin}; give this robot another name")
    register(spec)
    _BY_PATH[resolved] = spec.name
    return spec


def model_argument(value: str) -> str:
    """A command line's ``--model`` value (argparse ``type=``): a registered robot's name
    or a robot description path (the description itself is checked when it is loaded)."""
    if value in ROBOTS or is_description_path(value):
        return value
    raise argparse.ArgumentTypeError(f"unknown model {value!r}; expected one of "
                                     f"{list(robot_names())} or a robot description "
                                     f"file (*.yaml)")


def get_robot(name: str) -> RobotSpec:
    """The robot called ``name``, or the robot of the description file at path ``name``
    (loaded and registered on first use, :func:`load_robot`); ValueError naming the
    known robots if there is none."""
    try:
        return ROBOTS[name]
    except (KeyError, TypeError):
        pass
    if is_description_path(name):
        from pathlib import Path
        known = _BY_PATH.get(str(Path(name).expanduser().resolve()))
        if known is not None and known in ROBOTS:
            return ROBOTS[known]
        return load_robot(name)
    raise ValueError(f"model: unknown model {name!r}; expected one of "
                     f"{list(robot_names())} or a robot description file (*.yaml)") from None


_NOT_ROBOTS = {"base", "spec", "urdf"}
for _info in pkgutil.iter_modules(__path__):
    if _info.name not in _NOT_ROBOTS and not _info.name.startswith("_"):
        importlib.import_module(f"{__name__}.{_info.name}")

__all__ = ["GRAVITY", "Body", "RobotModel", "build_model", "ClearanceFigure", "Display",
           "RobotSpec", "StudyDefaults", "ROBOTS", "register", "robot_names", "get_robot",
           "load_robot", "is_description_path", "model_argument"]
