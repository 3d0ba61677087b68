"""Node-side ROS code: node parameters declared with descriptors (description, type,
range), with their defaults taken from the package's ``config/<node>.yaml`` when it is
there. Used by both nodes; the ROS-free service (:mod:`erm_planner.service`) takes
plain values from the node instead.

Precedence is the usual ROS 2 one: a ``--ros-args --params-file FILE`` or
``-p name:=value`` given to the node overrides the declared default; the declared
default is the value in ``config/planner.yaml`` / ``config/simulator.yaml``
(``<node name>: ros__parameters:``), else the built-in one below.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any
from collections.abc import Callable

import yaml
from rclpy.parameter import Parameter
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                ParameterType, SetParametersResult)

from ..robots import get_robot, is_description_path
from ..scenario import config_dir

_TYPES = {
    bool: ParameterType.PARAMETER_BOOL,
    int: ParameterType.PARAMETER_INTEGER,
    float: ParameterType.PARAMETER_DOUBLE,
    str: ParameterType.PARAMETER_STRING,
}


@dataclass
class ParamSpec:
    """One parameter: name, built-in default, description, optional range."""

    name: str
    default: Any
    description: str
    low: float | int | None = None
    high: float | int | None = None
    read_only: bool = False
    # "float_array" / "int_array" / "string_array" for list parameters
    array: str | None = None
    check: Callable[[Any], str | None] | None = None   # returns an error text or None
    dynamic: bool = False      # any type (e.g. a list given as a string or as numbers)

    def descriptor(self) -> ParameterDescriptor:
        d = ParameterDescriptor(description=self.description, read_only=self.read_only)
        if self.dynamic:
            d.dynamic_typing = True
            return d
        if self.array == "float_array":
            d.type = ParameterType.PARAMETER_DOUBLE_ARRAY
        elif self.array == "int_array":
            d.type = ParameterType.PARAMETER_INTEGER_ARRAY
        elif self.array == "string_array":
            d.type = ParameterType.PARAMETER_STRING_ARRAY
        else:
            d.type = _TYPES[type(self.default)]
        if self.low is not None and self.high is not None and self.array is None:
            if isinstance(self.default, float):
                d.floating_point_range = [FloatingPointRange(
                    from_value=float(self.low), to_value=float(self.high), step=0.0)]
            elif isinstance(self.default, int) and not isinstance(self.default, bool):
                d.integer_range = [IntegerRange(from_value=int(self.low),
                                                to_value=int(self.high), step=0)]
        return d

    def validate(self, value) -> str | None:
        """An error text for a bad value (beyond what the descriptor checks), else None."""
        values = list(value) if self.array else [value]
        for v in values:
            if isinstance(v, float) and not math.isfinite(v):
                return f"{self.name}: must be finite, got {v}"
            if self.array and self.low is not None and not (self.low <= v <= self.high):
                return f"{self.name}: values must be in [{self.low}, {self.high}], got {v}"
        if self.check is not None:
            return self.check(value)
        return None


def _descriptions_check(value) -> str | None:
    for i, path in enumerate(value):
        if not is_description_path(path):
            return (f"robot_descriptions[{i}]: expected a robot description file "
                    f"(*.yaml), got {path!r}")
    return None


def robot_descriptions_spec() -> ParamSpec:
    """The ``robot_descriptions`` parameter both nodes declare (docs/robots.md)."""
    return ParamSpec("robot_descriptions", [], "Robot description files (*.yaml, "
                     "docs/robots.md) loaded at start-up; requests and plans may name "
                     "their robots. A relative path is taken from the working directory, "
                     "else from the package's config/ (e.g. robots/leg.yaml) (read-only).",
                     array="string_array", read_only=True,
                     check=_descriptions_check)


def register_robot_descriptions(paths) -> list[str]:
    """Load and register the robots of ``paths`` (the ``robot_descriptions`` parameter);
    their names. ValueError naming the entry and the item for a bad description (the
    node then refuses to start, as for any bad parameter)."""
    names = []
    for i, path in enumerate(paths):
        candidate = Path(path).expanduser()
        if not candidate.is_absolute() and not candidate.exists() \
                and (config_dir() / candidate).exists():
            candidate = config_dir() / candidate
        try:
            names.append(get_robot(str(candidate)).name)
        except ValueError as exc:
            raise ValueError(f"robot_descriptions[{i}]: {exc}") from None
    return names


def load_yaml_parameters(node_name: str, path: str | Path | None = None) -> dict:
    """The ``ros__parameters`` of ``node_name`` (or ``/**``) in a ROS 2 params file,
    flattened to dotted names. ``path`` None: ``config/<node_name>.yaml``-style default
    chosen by the caller; a missing file gives {}."""
    if path is None:
        return {}
    path = Path(path)
    if not path.exists():
        return {}
    with open(path) as f:
        data = yaml.safe_load(f) or {}
    out: dict = {}
    for key in ("/**", node_name, "/" + node_name):
        section = data.get(key)
        if isinstance(section, dict) and isinstance(section.get("ros__parameters"), dict):
            out.update(_flatten(section["ros__parameters"]))
    return out


def _flatten(data: dict, prefix: str = "") -> dict:
    out = {}
    for key, value in data.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            out.update(_flatten(value, name + "."))
        else:
            out[name] = value
    return out


def package_config(file_name: str) -> Path:
    return config_dir() / file_name


def _coerce(spec: ParamSpec, value):
    """A YAML default coerced to the spec's type (an int where a float is declared)."""
    if spec.array == "float_array":
        return [float(v) for v in value]
    if spec.array == "int_array":
        return [int(v) for v in value]
    if spec.array == "string_array":
        return [str(v) for v in value]
    if spec.dynamic:
        return value
    if isinstance(spec.default, bool):
        if not isinstance(value, bool):
            raise ValueError(f"{spec.name}: expected true/false, got {value!r}")
        return value
    if isinstance(spec.default, float) and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    if not isinstance(value, type(spec.default)):
        raise ValueError(f"{spec.name}: expected a {type(spec.default).__name__}, "
                         f"got {value!r}")
    return value


def declare(node, specs: list[ParamSpec], yaml_defaults: dict) -> dict:
    """Declare every spec on ``node``; returns {name: value} after overrides.

    Raises ValueError for a value that fails validation (the node refuses to start
    with a bad configuration rather than run with a different one).
    """
    values = {}
    for spec in specs:
        default = spec.default
        if spec.name in yaml_defaults:
            default = _coerce(spec, yaml_defaults[spec.name])
        if spec.array == "string_array" and not default:
            # an empty list would be declared as a byte array; a typed declaration
            # without a value keeps overrides (-p name:="[a, b]") of the right type
            default = Parameter.Type.STRING_ARRAY
        param = node.declare_parameter(spec.name, default, spec.descriptor())
        value = param.value
        if spec.array and value is None:
            value = []
        error = spec.validate(value)
        if error:
            raise ValueError(error)
        values[spec.name] = list(value) if spec.array else value
    return values


def on_set_validator(specs: list[ParamSpec], apply: Callable[[dict], str | None]):
    """An on-set-parameters callback that validates and then applies changes.

    ``apply`` may check the changes against the other parameters first and return an
    error text to refuse them (nothing is applied then).
    """
    by_name = {s.name: s for s in specs}

    def callback(parameters) -> SetParametersResult:
        changes = {}
        for p in parameters:
            spec = by_name.get(p.name)
            if spec is None:
                continue
            value = p.value
            error = spec.validate(value)
            if error:
                return SetParametersResult(successful=False, reason=error)
            changes[p.name] = list(value) if spec.array else value
        if changes:
            error = apply(changes)
            if error:
                return SetParametersResult(successful=False, reason=error)
        return SetParametersResult(successful=True)

    return callback
