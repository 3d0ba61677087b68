"""erm_planner.memory: resident memory as the system counts it, freed memory handed back
to the system, and the budget that drops least recently used solvers until it fits.
Real allocations and real CasADi builds in this process, measured from /proc."""

from __future__ import annotations

import os

import pytest

from erm_planner import memory
from erm_planner.planner import Planner
from erm_planner.request import PlanRequest

pytestmark = pytest.mark.skipif(not os.path.exists("/proc/self/statm"),
                                reason="resident memory is read from /proc")


def test_resident_memory_agrees_with_proc_status():
    sample = memory.memory_sample()
    with open("/proc/self/status") as f:
        vm_rss = next(int(line.split()[1]) * 1024 for line in f if line.startswith("VmRSS:"))
    assert abs(memory.resident_bytes() - vm_rss) < 4_000_000
    assert abs(sample["rss"] - vm_rss) < 4_000_000
    assert sample["anon"] <= sample["rss"] and sample["peak_rss"] >= sample["rss"]


@pytest.mark.skipif(not memory.RETURNS_FREED_MEMORY, reason="glibc's malloc not in use")
@pytest.mark.heavy
def test_freed_heap_memory_goes_back_to_the_system_only_when_trimmed():
    memory.release_free_memory()
    before = memory.resident_bytes()
    # 60 MB in 1 KB objects (malloc's heap, not Python's small-object arenas); the last
    # one kept, so the heap's top cannot shrink by itself
    blocks = [bytes(1000) + bytes([i % 251]) for i in range(60_000)]
    keep = blocks[-1]
    del blocks
    freed = memory.resident_bytes()
    assert freed - before > 40_000_000        # freed, but still resident
    assert memory.release_free_memory()
    trimmed = memory.resident_bytes()
    assert freed - trimmed > 40_000_000, (before, freed, trimmed)
    assert keep[-1] == 59_999 % 251


def test_allocator_is_named():
    assert memory.ALLOCATOR.startswith("glibc") == memory.RETURNS_FREED_MEMORY or \
        "preloaded" in memory.ALLOCATOR


@pytest.mark.heavy
def test_fit_drops_least_recently_used_solvers_until_the_measured_memory_fits():
    planner = Planner()
    budget = memory.MemoryBudget(10**12, holders=[planner.solvers], registered=False)
    for knots in range(10, 18):
        planner.plan(PlanRequest(model="block", method="reference", knots=knots))
    assert len(planner.solvers) == 8
    held = budget.held()
    assert held > 0
    budget.budget = held // 2
    report = budget.fit()
    assert report.evicted >= 1 and len(planner.solvers) == 8 - report.evicted
    assert report.held == report.rss - report.baseline
    # it stopped at the first entry count that fits, or emptied the cache and says so
    assert report.held <= budget.budget or (len(planner.solvers) == 0 and report.over_budget)
    # the oldest went first: what is left are the latest shapes
    left = sorted(key[0].knots for key in planner.solvers._solvers)
    assert left == list(range(18 - len(left), 18))
    assert report.holders["solver_cache"]["entries"] == len(planner.solvers)


def test_a_holder_must_have_the_whole_protocol():
    with pytest.raises(TypeError, match="MemoryHolder"):
        memory.register_holder(object())
