"""The one JSON module: NaN/inf to null and back, numpy to lists, atomic writes.

JSON has no NaN or infinity; plans, replays and study tables carry them (a cost that was
never computed, a replay that diverged). They are written as ``null`` and read back as
NaN where the reader expects a float.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import tempfile
from enum import Enum
from typing import Any

import numpy as np


def to_jsonable(value: Any) -> Any:
    """``value`` with numpy arrays and scalars as lists / Python numbers, non-finite
    floats as None, enums as their values, dataclasses as dicts, recursively through
    dicts, lists and tuples."""
    if isinstance(value, Enum):
        return value.value
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return to_jsonable(dataclasses.asdict(value))
    if isinstance(value, dict):
        return {str(k.value if isinstance(k, Enum) else k): to_jsonable(v)
                for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [to_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return to_jsonable(value.tolist())
    if isinstance(value, np.generic):
        return to_jsonable(value.item())
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def nan_to_none(value: Any) -> Any:
    """Non-finite floats (also inside lists) as None."""
    if isinstance(value, list):
        return [nan_to_none(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def none_to_nan(value: Any) -> Any:
    """None (also inside lists) as NaN: the inverse of :func:`nan_to_none` for floats."""
    if isinstance(value, list):
        return [none_to_nan(v) for v in value]
    return float("nan") if value is None else value


def write_json_atomic(path: str | os.PathLike, data: Any, indent: int | None = 1,
                      prefix: str = ".tmp-") -> None:
    """Write ``to_jsonable(data)`` to ``path`` through a temporary file in the same folder
    and a rename: a failed write never leaves a half-written file."""
    path = os.fspath(path)
    directory = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(prefix=prefix, suffix=".json", dir=directory)
    try:
        with os.fdopen(fd, "w") as f:
            json.dump(to_jsonable(data), f, indent=indent)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def read_json(path: str | os.PathLike) -> Any:
    with open(path) as f:
        return json.load(f)
