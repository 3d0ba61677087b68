"""What the benchmark scripts share: where results go, the host a run measured, the load
average around it, a timed call, and the JSON result file.

The scripts run as ``.venv/bin/python bench/NAME.py``, so this directory is on their
``sys.path`` and ``import benchlib`` finds this module; tests that load a script by its
path put this directory on ``sys.path`` first (test/support/bench_scripts.py).
"""

from __future__ import annotations

import os
import platform
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from erm_planner.jsonio import write_json_atomic

BENCH = Path(__file__).resolve().parent
ROOT = BENCH.parent
RESULTS = BENCH / "results"


def result_path(name: str) -> Path:
    """Default location of a benchmark's result file: bench/results/NAME."""
    return RESULTS / name


def load_average() -> tuple[float, float, float] | None:
    """The 1, 5 and 15 minute load averages (None where the OS does not say): a run on a
    loaded machine takes longer, so each result records the load it ran under."""
    try:
        return os.getloadavg()
    except OSError:
        return None


def cpu_model() -> str:
    """The CPU's model name from /proc/cpuinfo ('' where there is none): the time an IPOPT
    iteration takes depends on the CPU, so times are comparable only on the same model."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return ""


def machine_info() -> dict[str, Any]:
    """The host a run measured: platform, Python, CPU count and model, CasADi's version
    when it is importable, and the load average at the start."""
    info: dict[str, Any] = {"platform": platform.platform(), "python": sys.version.split()[0],
                            "cpus": os.cpu_count(), "cpu_model": cpu_model()}
    try:
        import casadi
        info["casadi"] = casadi.__version__
    except ImportError:
        pass
    load = load_average()
    if load is not None:
        info["loadavg_start"] = load
    return info


def timed(function: Callable[..., Any], *args: Any, **kwargs: Any) -> tuple[Any, float]:
    """``function(*args, **kwargs)`` and its wall-clock time in seconds."""
    start = time.perf_counter()
    value = function(*args, **kwargs)
    return value, time.perf_counter() - start


def write_result(path: str | os.PathLike, data: Any) -> Path:
    """Write a benchmark's result as indented JSON, atomically (a run stopped half-way
    leaves the previous file), creating the folder; NaN and infinities become null."""
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    write_json_atomic(target, data, indent=1)
    print(f"wrote {target}", flush=True)
    return target
