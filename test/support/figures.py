"""Figures the robustness tests record for docs/reliability.md (ROS-free: the unit tier
uses it too)."""

from __future__ import annotations

import os
import threading

from erm_planner.jsonio import write_json_atomic


def record_figures(section: str, **values):
    """Add ``values`` under ``section`` to the JSON file named by
    $ERM_RELIABILITY_FIGURES (scripts/reliability_figures.py sets it); no-op otherwise."""
    import json

    path = os.environ.get("ERM_RELIABILITY_FIGURES")
    if not path:
        return
    lock = _FIGURES_LOCK
    with lock:
        try:
            with open(path) as f:
                data = json.load(f)
        except (OSError, ValueError):
            data = {}
        section_data = data.setdefault(section, {})
        for key, value in values.items():
            if isinstance(value, (int, float)) and isinstance(section_data.get(key), (int, float)) \
                    and key.endswith("_total"):
                section_data[key] += value
            else:
                section_data[key] = value
        write_json_atomic(path, data)


_FIGURES_LOCK = threading.Lock()
