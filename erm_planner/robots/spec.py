"""What the package knows about one robot: :class:`RobotSpec` and its parts."""

from __future__ import annotations

from dataclasses import dataclass, field
from collections.abc import Callable

import numpy as np

from .base import RobotModel


@dataclass(frozen=True)
class ClearanceFigure:
    """The study's clearance figure of a robot (and its table's clearance columns).

    ``file``: the PNG's name; ``ylabel``: its first panel, the lowest contact's distance
    to the terrain against time; ``coordinate_panels``: further panels, one coordinate
    of the planned q against time each, as ``(coordinate index, ylabel)``.
    """

    file: str
    ylabel: str
    coordinate_panels: tuple[tuple[int, str], ...] = ()


@dataclass(frozen=True)
class PaperNumber:
    """A number the paper's text gives, for the study's table beside ours.

    ``plan``: ``reference``, ``worst-case`` or ``erm`` (then at ``sigma``); ``column``: a
    study table column, or ``mean_q<i>`` (the mean of coordinate i over the plan);
    ``relative``: ours as the percent change from the reference's value.
    """

    quantity: str
    paper: str
    plan: str
    column: str
    sigma: float | None = None
    relative: bool = False


@dataclass(frozen=True)
class StudyDefaults:
    """How ``erm-plan study`` treats a robot.

    ``sigma_field``: the PlanRequest field the ERM sweep varies (``friction_sigma`` or
    ``height_sigma``), ``sigma_label`` its axis label; ``frictions`` /
    ``height_offsets``: the replays' perturbations when none are given;
    ``erm_scenario_fields``: fields of the scenario's ``erm:`` block copied into every
    ERM request of the sweep; ``clearance``: the clearance figure and table columns
    (None: neither); ``paper``: the paper's text numbers (:class:`PaperNumber`).
    """

    sigma_field: str
    sigma_label: str
    frictions: tuple[float, ...] | None = None
    height_offsets: tuple[float, ...] | None = None
    erm_scenario_fields: tuple[str, ...] = ()
    clearance: ClearanceFigure | None = None
    paper: tuple[PaperNumber, ...] = ()


def _unit_scale(parameters: dict) -> tuple[float, float, float]:
    return (0.3, 0.3, 0.3)


@dataclass(frozen=True)
class Display:
    """Drawing hints: the base body is a ``shape`` ("cube" or "sphere") of size
    ``scale(model.parameters)`` (x, y, z in m) at the first keypoint; the model's
    keypoints (:attr:`RobotModel.keypoints`) are the rest of the drawing."""

    shape: str = "sphere"
    scale: Callable[[dict], tuple[float, float, float]] = _unit_scale


@dataclass(frozen=True)
class RobotSpec:
    """One robot: its model factory, its scenario, its study defaults, its display.

    ``factory(**parameters)`` returns the :class:`RobotModel` (its keyword arguments
    are the model's ``parameters``); ``scenario``: the file name of its scenario in
    the config directory (``config/<name>.yaml``). A robot from URDF
    (:mod:`.urdf`) also has ``source``, the absolute path of its description file,
    and ``scenario_data``, its scenario mapping (``scenario`` then names where it came
    from).
    """

    name: str
    factory: Callable[..., RobotModel]
    scenario: str
    study: StudyDefaults
    display: Display = field(default_factory=Display)
    description: str = ""
    source: str = ""
    scenario_data: dict | None = field(default=None, compare=False)
    identity: str = ""          # the model's (RobotModel.identity); "" for built-ins

    def build(self, **parameters) -> RobotModel:
        """A fresh model (the planner's and the simulator's)."""
        return self.factory(**parameters)

    def model(self, parameters: dict | None = None) -> RobotModel:
        """The model with ``parameters`` (default: the factory's), built once and kept."""
        key = tuple(sorted((parameters or {}).items()))
        return _cached_model(self, key)

    @property
    def dimensions(self) -> tuple[int, int, int]:
        """(nq, nu, nc), from the model."""
        m = self.model()
        return m.nq, m.nu, m.nc

    def keypoints(self, q, parameters: dict | None = None) -> np.ndarray:
        """The display keypoints at configuration ``q``: a 2 x K array (x row, z row)."""
        keypoints = self.model(parameters).keypoints
        assert keypoints is not None, f"{self.name}: the model has no display keypoints"
        points = keypoints(np.asarray(q, dtype=float))
        return np.asarray(points, dtype=float).reshape(2, -1)


_MODELS: dict = {}


def _cached_model(spec: RobotSpec, key: tuple) -> RobotModel:
    full_key = (spec.name, spec.identity, key)
    if full_key not in _MODELS:
        _MODELS[full_key] = spec.build(**dict(key))
    return _MODELS[full_key]
