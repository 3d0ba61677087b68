"""What a long-lived process that builds solvers really holds, and keeping it in a budget.

ROS-free. Used by the planner service's solver worker
(:mod:`erm_planner.service.solver_worker`), by the node when it solves in its own
thread, and by the study's local worker pool (:mod:`erm_planner.study.core`).

Why measured memory. A solver cache can count what it holds only indirectly (an
entry's size is the RSS growth around its build; once entries have been evicted the
allocator reuses their freed pages and the next build grows RSS by little), and
memory a process frees goes back to its allocator, not always to the system. So the
budget is kept on what the process holds as the system sees it:

* :func:`resident_bytes`: the process's resident set (VmRSS, ``/proc/<pid>/statm``);
  :func:`memory_sample` adds its PSS (``/proc/<pid>/smaps_rollup``: shared pages
  divided among the processes sharing them) and its private anonymous part (RssAnon).
* :func:`release_free_memory`: hands freed heap pages back to the system: glibc's
  ``malloc_trim(0)``, called only where glibc's malloc is the allocator in use
  (:data:`ALLOCATOR`; another allocator preloaded, musl or a non-Linux system:
  nothing to call, it returns False).
* :class:`MemoryBudget`: a budget on the bytes a process holds above its baseline
  (its resident memory when the budget was made: the interpreter, numpy, CasADi and
  the libraries as loaded, which the budget does not count). :meth:`MemoryBudget.fit`
  releases free memory and, while the process is above its budget, drops the least
  recently used entry of its :class:`MemoryHolder` s one at a time (releasing and
  measuring again after each); what it cannot bring under the budget (fragmentation,
  memory no holder owns) it reports as ``over_budget``, and the caller recycles the
  process between jobs (the solver worker does; so does the study's pool).

Holders. Anything in a process that keeps memory across jobs can be a
:class:`MemoryHolder` (report what it holds, drop its least recently used entry)
and :func:`register_holder` itself: every budget in that process then shows it in
its reports and asks it for memory when above its budget. The solver cache
(:class:`erm_planner.optimization.solver.SolverCache`) registers itself; a plan
library registers the same way.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import threading
import time
import weakref
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

_PAGE = os.sysconf("SC_PAGE_SIZE") if hasattr(os, "sysconf") else 4096


def _proc(pid: int | None, name: str) -> str:
    return f"/proc/{'self' if pid is None else int(pid)}/{name}"


def resident_bytes(pid: int | None = None) -> int:
    """Resident memory (VmRSS) of process ``pid`` (None: this one); 0 when unknown."""
    try:
        with open(_proc(pid, "statm")) as f:
            return int(f.read().split()[1]) * _PAGE
    except (OSError, ValueError, IndexError):
        return 0


def _kib_fields(path: str, names: tuple[str, ...]) -> dict[str, int]:
    out: dict[str, int] = {}
    try:
        with open(path) as f:
            for line in f:
                key, _, rest = line.partition(":")
                if key in names:
                    out[key] = int(rest.split()[0]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return out


def memory_sample(pid: int | None = None) -> dict[str, int | None]:
    """``rss`` (VmRSS), ``pss`` (from smaps_rollup) and ``anon`` (RssAnon: private
    anonymous pages, the heap and mmaps) of process ``pid`` in bytes (None when the
    system does not tell), and ``peak_rss`` (VmHWM)."""
    status = _kib_fields(_proc(pid, "status"), ("VmRSS", "RssAnon", "VmHWM"))
    rollup = _kib_fields(_proc(pid, "smaps_rollup"), ("Pss",))
    rss = status.get("VmRSS")
    return {"rss": rss if rss is not None else (resident_bytes(pid) or None),
            "pss": rollup.get("Pss"), "anon": status.get("RssAnon"),
            "peak_rss": status.get("VmHWM")}


# ------------------------------------------------------------------ the allocator
def _detect_allocator() -> tuple[str, Callable[[int], int] | None]:
    """("glibc", malloc_trim) when glibc's malloc is the one this process calls, else
    (a name, None). An allocator preloaded before glibc (jemalloc, tcmalloc through
    LD_PRELOAD) makes the process's ``malloc`` another function than glibc's own, and
    glibc's trim would then release nothing: it is not called."""
    try:
        process = ctypes.CDLL(None)
        version = process.gnu_get_libc_version
    except (OSError, AttributeError):
        return "not glibc", None
    version.restype = ctypes.c_char_p
    name = f"glibc {version().decode()}"
    libc_path = ctypes.util.find_library("c") or "libc.so.6"
    try:
        libc = ctypes.CDLL(libc_path)
        trim = libc.malloc_trim
        used = ctypes.cast(process.malloc, ctypes.c_void_p).value
        own = ctypes.cast(libc.malloc, ctypes.c_void_p).value
    except (OSError, AttributeError):
        return f"{name} without malloc_trim", None
    if used != own:
        return f"{name} with another malloc preloaded", None
    trim.argtypes = [ctypes.c_size_t]
    trim.restype = ctypes.c_int
    return name, trim


ALLOCATOR, _MALLOC_TRIM = _detect_allocator()
RETURNS_FREED_MEMORY = _MALLOC_TRIM is not None   # release_free_memory has something to call
_TRIM_LOCK = threading.Lock()


def release_free_memory() -> bool:
    """Return freed heap memory to the system (glibc ``malloc_trim(0)``); False where
    there is nothing to call (see :data:`ALLOCATOR`)."""
    if _MALLOC_TRIM is None:
        return False
    with _TRIM_LOCK:
        _MALLOC_TRIM(0)
    return True


# ------------------------------------------------------------------ holders
@runtime_checkable
class MemoryHolder(Protocol):
    """Something that keeps memory across jobs (a solver cache, a plan library).

    ``memory_name``: shown in reports. ``held_bytes()``: its own count of what it
    holds (an estimate; the budget itself is kept on measured memory).
    ``entry_count()``: its entries. ``release_one()``: drop its least recently used
    entry; False when it dropped none (it has none, keeps them, or one is in use).
    Optional ``in_use()``: True while it is busy (a build in progress), so that the
    process is not recycled under it."""

    memory_name: str

    def held_bytes(self) -> int: ...

    def entry_count(self) -> int: ...

    def release_one(self) -> bool: ...


_HOLDERS: list[weakref.ref] = []
_HOLDERS_LOCK = threading.Lock()


def register_holder(holder: MemoryHolder) -> None:
    """Make ``holder`` known to every :class:`MemoryBudget` of this process (kept by a
    weak reference: a holder that is dropped leaves the list by itself). The earlier
    registered are asked for memory first."""
    if not isinstance(holder, MemoryHolder):
        raise TypeError(f"{type(holder).__name__} is not a MemoryHolder (memory_name, "
                        f"held_bytes, entry_count, release_one)")
    with _HOLDERS_LOCK:
        _HOLDERS[:] = [r for r in _HOLDERS if r() is not None]
        if all(r() is not holder for r in _HOLDERS):
            _HOLDERS.append(weakref.ref(holder))


def registered_holders() -> list[MemoryHolder]:
    with _HOLDERS_LOCK:
        return [h for h in (r() for r in _HOLDERS) if h is not None]


# ------------------------------------------------------------------ the budget
_PROCESS_BUDGET: list = [None]


def set_process_budget(budget: MemoryBudget | None) -> None:
    """The budget this whole process keeps (a pool worker's), for code that builds
    solvers in it to find (:func:`process_budget`)."""
    _PROCESS_BUDGET[0] = budget


def process_budget() -> MemoryBudget | None:
    return _PROCESS_BUDGET[0]


@dataclass
class MemoryReport:
    """One :meth:`MemoryBudget.fit`: what the process held and what was done."""

    budget: int                  # bytes allowed above the baseline
    baseline: int                # resident bytes when the budget was made
    rss: int                     # resident bytes after the fit
    held: int                    # rss - baseline
    evicted: int = 0             # entries dropped by this fit
    released: bool = False       # freed memory handed back to the system
    over_budget: bool = False    # still above the budget: recycle the process
    busy: bool = False           # a holder could not drop an entry now (in use)
    seconds: float = 0.0
    holders: dict = field(default_factory=dict)   # name -> {entries, counted_bytes}

    def as_dict(self) -> dict:
        return {"budget_bytes": self.budget, "baseline_bytes": self.baseline,
                "rss_bytes": self.rss, "held_bytes": self.held, "evicted": self.evicted,
                "released": self.released, "over_budget": self.over_budget,
                "busy": self.busy, "seconds": round(self.seconds, 4),
                "holders": self.holders}


class MemoryBudget:
    """At most ``budget`` bytes resident above this process's baseline.

    The baseline is the process's resident memory when the budget is made (or
    ``baseline`` if given): for the solver worker, the interpreter with numpy, CasADi
    and the library imported and a :class:`~erm_planner.planner.Planner` made, before
    any model or solver is built. Everything above it counts: built solvers, robot
    models, IPOPT / MUMPS memory kept after a solve, library code paged in by later
    solves, memory the allocator keeps but cannot return.
    """

    def __init__(self, budget: int, baseline: int | None = None,
                 holders: list[MemoryHolder] | None = None, registered: bool = True):
        self.budget = int(budget)
        self.registered = registered     # also ask the holders registered in the process
        release_free_memory()
        self.baseline = int(resident_bytes() if baseline is None else baseline)
        self._own = list(holders or [])
        self.fits = 0
        self.evictions = 0
        self.last: MemoryReport | None = None
        self.peak_held = 0

    @property
    def holders(self) -> list[MemoryHolder]:
        out = list(self._own)
        if self.registered:
            out += [h for h in registered_holders() if all(h is not o for o in out)]
        return out

    def held(self, release: bool = True) -> int:
        """Bytes resident above the baseline (after releasing free memory)."""
        if release:
            release_free_memory()
        return resident_bytes() - self.baseline

    def fits_with(self, extra: int) -> bool:
        """Whether ``extra`` more bytes fit (what a solver about to be built needs)."""
        return self.held() + int(extra) <= self.budget

    def holder_counts(self) -> dict:
        """Per holder name (summed over holders of one name): entries, their own count."""
        out: dict = {}
        for h in self.holders:
            row = out.setdefault(h.memory_name, {"entries": 0, "counted_bytes": 0})
            row["entries"] += int(h.entry_count())
            row["counted_bytes"] += int(h.held_bytes())
        return out

    def fit(self) -> MemoryReport:
        """Release free memory; while above the budget, drop least recently used
        entries (measuring after each). The report says whether it now fits."""
        start = time.monotonic()
        released = release_free_memory()
        held = self.held(release=False)
        evicted = 0
        busy = False
        while held > self.budget:
            dropped = False
            for holder in self.holders:
                if holder.release_one():
                    dropped = True
                    break
            if not dropped:
                break
            evicted += 1
            release_free_memory()
            held = self.held(release=False)
        busy = any(getattr(h, "in_use", lambda: False)() for h in self.holders)
        rss = held + self.baseline
        self.fits += 1
        self.evictions += evicted
        self.peak_held = max(self.peak_held, held)
        report = MemoryReport(self.budget, self.baseline, rss, held, evicted, released,
                              over_budget=held > self.budget, busy=busy,
                              seconds=time.monotonic() - start,
                              holders=self.holder_counts())
        self.last = report
        return report
