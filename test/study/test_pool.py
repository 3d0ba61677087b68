"""The study's local worker pool (erm_planner.study.pool): real spawned processes whose
resident memory, read by the system, decides when they are recycled between tasks."""

from __future__ import annotations

import concurrent.futures
import os

import pytest

from erm_planner.study import StudyConfig, run_study
from erm_planner.study.pool import MemoryBoundedPool, WorkerDied

_KEPT: list = []


def keep_memory(megabytes: int) -> int:
    """Allocate and keep ``megabytes`` MB (touched, so resident) that no holder owns:
    nothing the budget can drop. The worker's pid."""
    _KEPT.append(bytearray(os.urandom(1024)) * (megabytes * 1024))
    return os.getpid()


def crash() -> None:
    os._exit(7)


@pytest.mark.heavy
def test_pool_recycles_a_worker_above_its_budget_between_tasks_and_keeps_every_task():
    logs: list[str] = []
    pool = MemoryBoundedPool(2, memory_budget=10_000_000, log=logs.append)
    try:
        futures = [pool.submit(keep_memory, 30) for _ in range(6)]
        pids = [f.result(timeout=120) for f in futures]
    finally:
        pool.shutdown(wait=True)
    # each task left its worker 30 MB above a 10 MB budget: a fresh worker every task
    assert len(set(pids)) == 6
    assert pool.recycles == 6 and pool.deaths == 0
    assert sum("recycled" in line for line in logs) == 6
    assert all(m["over_budget"] and m["held_bytes"] > 10_000_000
               for m in pool.last_memory.values())


@pytest.mark.heavy
def test_pool_without_budget_pressure_keeps_its_workers_and_a_crash_costs_one_task():
    pool = MemoryBoundedPool(2, memory_budget=500_000_000)
    try:
        pids = {pool.submit(keep_memory, 1).result(timeout=120) for _ in range(4)}
        died = pool.submit(crash)
        with pytest.raises(WorkerDied):
            died.result(timeout=120)
        after = pool.submit(keep_memory, 1).result(timeout=120)
    finally:
        pool.shutdown(wait=True)
    assert len(pids) <= 2 and pool.recycles == 0 and pool.deaths == 1
    assert after > 0


@pytest.mark.heavy
def test_study_on_a_tightly_budgeted_pool_recycles_and_matches_one_process(tmp_path):
    config = dict(model="block", sigmas=[0.3], frictions=[0.3, 0.7], knots=21,
                  figures=False)
    lines: list[str] = []
    pooled = run_study(StudyConfig(workers=2, worker_memory_mb=8.0, **config),
                       tmp_path / "pool", progress=lines.append)
    inline = run_study(StudyConfig(workers=1, **config), tmp_path / "inline",
                       progress=lambda line: None)
    assert "8 MB each" in lines[0]
    assert any("recycled" in line for line in lines)
    for a, b in zip(pooled.table, inline.table):
        assert a["label"] == b["label"] and a["plan_status"] == b["plan_status"]
        assert a["final_error_mean"] == pytest.approx(b["final_error_mean"], abs=1e-9)
    with pytest.raises(ValueError, match="worker_memory_mb"):
        run_study(StudyConfig(workers=2, worker_memory_mb=-1.0, **config), tmp_path / "x")


def test_executor_is_a_concurrent_futures_executor():
    assert issubclass(MemoryBoundedPool, concurrent.futures.Executor)
