"""YAML (or a dict) -> ROS 2 message, and back: what ``ros2 topic pub`` does with its
YAML argument (ros2cli and rosidl_runtime_py are not on PyPI), from the messages' own
introspection (``get_fields_and_field_types()``).

* :func:`message_from_yaml`: a message of a given class from YAML text or a dict;
* :func:`set_message_fields`: set an existing message's fields from a dict;
* :func:`message_to_dict`: a message as plain Python data;
* :func:`message_class`: ``pkg/Type`` -> the message class.

Nothing here knows this package's interfaces; message classes are imported by name
when a value needs one, so importing this module does not import rclpy.
"""

from __future__ import annotations

import array
import importlib
import re
import time
from typing import Any

import numpy as np
import yaml


class MessageFieldError(ValueError):
    """A YAML / dict value does not fit a message field (``path`` names the field)."""

    def __init__(self, path: str, message: str):
        super().__init__(f"{path}: {message}" if path else message)
        self.path = path


_INT_RANGES = {
    "int8": (-2 ** 7, 2 ** 7 - 1), "uint8": (0, 2 ** 8 - 1),
    "int16": (-2 ** 15, 2 ** 15 - 1), "uint16": (0, 2 ** 16 - 1),
    "int32": (-2 ** 31, 2 ** 31 - 1), "uint32": (0, 2 ** 32 - 1),
    "int64": (-2 ** 63, 2 ** 63 - 1), "uint64": (0, 2 ** 64 - 1),
    "octet": (0, 255), "byte": (0, 255), "char": (0, 255),
}
_FLOAT_TYPES = {"float", "double", "long double", "float32", "float64"}
_SEQUENCE = re.compile(r"^sequence<(?P<type>[^,>]+(?:<=\d+)?)(?:,\s*(?P<bound>\d+))?>$")
_ARRAY = re.compile(r"^(?P<type>.+)\[(?P<size>\d+)\]$")
_STRING = re.compile(r"^w?string(?:<=(?P<bound>\d+))?$")


def message_class(type_name: str):
    """``pkg/Type`` or ``pkg/msg/Type`` -> the message class."""
    parts = type_name.split("/")
    if len(parts) == 2:
        parts = [parts[0], "msg", parts[1]]
    if len(parts) != 3:
        raise ValueError(f"not a message type name: {type_name!r}")
    try:
        module = importlib.import_module(f"{parts[0]}.{parts[1]}")
        return getattr(module, parts[2])
    except (ImportError, AttributeError) as exc:
        raise ValueError(f"unknown message type {type_name!r}: {exc}") from None


def _is_message(value) -> bool:
    return hasattr(type(value), "get_fields_and_field_types")


def _float_value(value, path: str) -> float:
    if isinstance(value, bool):
        raise MessageFieldError(path, f"expected a number, got {value!r}")
    try:
        return float(value)
    except (TypeError, ValueError):
        raise MessageFieldError(path, f"expected a number, got {value!r}") from None


def _integer_value(type_name: str, value, path: str) -> int:
    """An integer of ``type_name`` (a whole float or a string in any base is taken)
    within the type's range."""
    if isinstance(value, bool):
        raise MessageFieldError(path, f"expected an integer, got {value!r}")
    if isinstance(value, float) and value.is_integer():
        value = int(value)
    if isinstance(value, str):
        try:
            value = int(value, 0)
        except ValueError:
            pass
    if not isinstance(value, (int, np.integer)):
        raise MessageFieldError(path, f"expected an integer, got {value!r}")
    low, high = _INT_RANGES[type_name]
    if not low <= int(value) <= high:
        raise MessageFieldError(path, f"{type_name} must be in [{low}, {high}], "
                                      f"got {value}")
    return int(value)


def _boolean_value(value, path: str) -> bool:
    if not isinstance(value, bool):
        raise MessageFieldError(path, f"expected true or false, got {value!r}")
    return value


def _string_value(bound: str | None, value, path: str) -> str:
    """A string of at most ``bound`` characters (None: unbounded); a scalar is written
    as text."""
    if isinstance(value, (dict, list)) or value is None:
        raise MessageFieldError(path, f"expected a string, got {value!r}")
    text = value if isinstance(value, str) else str(value)
    if bound is not None and len(text) > int(bound):
        raise MessageFieldError(path, f"at most {bound} characters, got {len(text)}")
    return text


def _convert_scalar(type_name: str, value, path: str):
    """The value to assign to a scalar field of type ``type_name``."""
    if type_name in _FLOAT_TYPES:
        return _float_value(value, path)
    if type_name in _INT_RANGES:
        return _integer_value(type_name, value, path)
    if type_name == "boolean":
        return _boolean_value(value, path)
    match = _STRING.match(type_name)
    if match:
        return _string_value(match.group("bound"), value, path)
    raise MessageFieldError(path, f"unsupported field type {type_name!r}")


def _convert(type_name: str, current, value, path: str):
    """The value to assign to a field of type ``type_name`` (rosidl type string)."""
    match = _SEQUENCE.match(type_name) or _ARRAY.match(type_name)
    if match:
        if not isinstance(value, (list, tuple)):
            raise MessageFieldError(path, f"expected a list, got {value!r}")
        element = match.group("type").strip()
        size = match.groupdict().get("size")
        bound = match.groupdict().get("bound")
        if size is not None and len(value) != int(size):
            raise MessageFieldError(path, f"expected exactly {size} values, got {len(value)}")
        if bound is not None and len(value) > int(bound):
            raise MessageFieldError(path, f"at most {bound} values, got {len(value)}")
        if "/" in element:
            cls = message_class(element)
            return [_message_value(cls(), item, f"{path}[{i}]") for i, item in enumerate(value)]
        return [_convert_scalar(element, item, f"{path}[{i}]") for i, item in enumerate(value)]
    if "/" in type_name:
        if isinstance(value, str) and (type_name, value) in _STAMP_KEYWORDS:
            return _STAMP_KEYWORDS[type_name, value]()
        return _message_value(current if _is_message(current) else message_class(type_name)(),
                              value, path)
    return _convert_scalar(type_name, value, path)


def _now_stamp():
    from builtin_interfaces.msg import Time
    ns = time.time_ns()
    return Time(sec=int(ns // 1_000_000_000), nanosec=int(ns % 1_000_000_000))


def _now_header():
    from std_msgs.msg import Header
    return Header(stamp=_now_stamp())


# What ``ros2 topic pub`` expands (rosidl_runtime_py's set_message_fields with
# expand_time_now / expand_header_auto): ``now`` for a Time field is the current time,
# ``auto`` for a Header field a header stamped now with an empty frame_id.
_STAMP_KEYWORDS = {
    ("builtin_interfaces/Time", "now"): _now_stamp,
    ("std_msgs/Header", "auto"): _now_header,
}


def _message_value(msg, value, path: str):
    if not isinstance(value, dict):
        raise MessageFieldError(path, f"expected a mapping for {_type_name(msg)}, got {value!r}")
    set_message_fields(msg, value, path)
    return msg


def _type_name(msg) -> str:
    cls = type(msg)
    module = cls.__module__.split(".")
    return f"{module[0]}/{module[1] if len(module) > 1 else 'msg'}/{cls.__name__}"


def set_message_fields(msg, values: dict, path: str = ""):
    """Set ``msg``'s fields from a (YAML-loaded) dict, recursively.

    Unknown field names and values of the wrong type raise
    :class:`MessageFieldError` naming the field (``terrain.friction_mean``).
    """
    fields = msg.get_fields_and_field_types()
    for key, value in values.items():
        name = str(key)
        where = f"{path}.{name}" if path else name
        if name not in fields:
            raise MessageFieldError(where, f"{_type_name(msg)} has no field {name!r} "
                                           f"(fields: {', '.join(fields)})")
        converted = _convert(fields[name], getattr(msg, name), value, where)
        try:
            setattr(msg, name, converted)
        except (AssertionError, TypeError, ValueError) as exc:
            raise MessageFieldError(where, f"invalid value {value!r}: {exc}") from None
    return msg


def message_from_yaml(msg_type, text: str | dict | None):
    """A message of ``msg_type`` from YAML text (``ros2 topic pub`` syntax) or a dict.

    ``"{request_id: demo, model: block, terrain: {friction_mean: 0.5}}"``; an empty
    string gives the default message. As ``ros2 topic pub``: ``stamp: now`` (any
    builtin_interfaces/Time field) is the current time, ``header: auto`` a header
    stamped now. Raises :class:`MessageFieldError` (a
    ValueError) for bad YAML, unknown fields or wrong types.
    """
    if isinstance(text, str):
        try:
            data = yaml.safe_load(text) if text.strip() else {}
        except yaml.YAMLError as exc:
            raise MessageFieldError("", f"invalid YAML: {exc}") from None
    else:
        data = text
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise MessageFieldError("", f"expected a YAML mapping like '{{field: value}}', "
                                    f"got {data!r}")
    return set_message_fields(msg_type(), data)


def message_to_dict(msg) -> dict:
    """A message as plain Python data (lists, dicts, floats; NaN kept)."""
    out = {}
    for name in msg.get_fields_and_field_types():
        out[name] = _plain(getattr(msg, name))
    return out


def _plain(value: Any):
    if _is_message(value):
        return message_to_dict(value)
    if isinstance(value, (array.array, np.ndarray)):
        return [v.item() if hasattr(v, "item") else v for v in value]
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, (bytes, bytearray)):
        return list(value)
    return value
