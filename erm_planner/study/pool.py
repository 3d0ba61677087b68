"""The study's local worker pool: processes that keep a memory budget, recycled between tasks.

A ``concurrent.futures.Executor`` of ``workers`` processes (``spawn``: a fresh
interpreter each, never a fork of the caller). Each worker runs one task at a time
and keeps what it built (a :class:`~erm_planner.planner.Planner`'s solver cache)
across tasks. After each task it keeps the measured-memory rule of the planner
service's solver worker (:class:`erm_planner.memory.MemoryBudget`): freed memory
returned to the system, least recently used solvers dropped while its resident
memory is more than ``memory_budget`` bytes above its baseline (its RSS when it
started), and, when it is still above with nothing left to drop, it exits once its
result is sent and the pool starts a fresh worker in its place (``recycles``). A task
is never lost to a recycle: the worker takes its next task only after the previous
result is sent, and the pool hands a task to a worker only when it is idle. A worker
that dies during a task (a crash) fails that task's future with
:class:`WorkerDied` and is replaced; the other tasks go on.

``concurrent.futures.ProcessPoolExecutor`` cannot do this: a worker that ends on its
own marks the whole pool broken, and its own ``max_tasks_per_child`` counts tasks, not
memory.
"""

from __future__ import annotations

import collections
import concurrent.futures
import itertools
import multiprocessing
import multiprocessing.connection
import threading
import traceback
from typing import Any
from collections.abc import Callable

from ..service.solver_worker import main_module_hidden


class WorkerDied(RuntimeError):
    """The worker process running a task ended before answering it."""


# imported before a worker measures its baseline (what its budget does not count)
PRELOAD = ("numpy", "casadi", "erm_planner.planner", "erm_planner.simulation.simulator")


def _worker_main(conn, memory_budget: int | None):
    import importlib

    from ..memory import MemoryBudget, set_process_budget

    for name in PRELOAD:
        importlib.import_module(name)
    budget = MemoryBudget(memory_budget) if memory_budget is not None else None
    set_process_budget(budget)
    while True:
        try:
            message = conn.recv()
        except (EOFError, OSError):
            return
        if message is None:
            return
        task_id, fn, args, kwargs = message
        try:
            reply: tuple = (task_id, True, fn(*args, **kwargs))
        except BaseException as exc:          # sent back, as ProcessPoolExecutor does
            reply = (task_id, False, _picklable(exc))
        report = budget.fit() if budget is not None else None
        recycle = bool(report is not None and report.over_budget and not report.busy)
        try:
            conn.send(reply + (report.as_dict() if report else None, recycle))
        except (EOFError, OSError):
            return
        if recycle:
            conn.close()
            return


def _picklable(exc: BaseException) -> BaseException:
    import pickle

    try:
        pickle.loads(pickle.dumps(exc))      # some exceptions pickle but do not load
        return exc
    except Exception:
        return RuntimeError(f"{type(exc).__name__}: {exc}\n"
                            f"{''.join(traceback.format_exception(exc))}")


class _Worker:
    def __init__(self, ctx, memory_budget: int | None):
        self.conn, child = ctx.Pipe(duplex=True)
        self.process = ctx.Process(target=_worker_main, args=(child, memory_budget),
                                   name="erm_planner_study_worker", daemon=True)
        with main_module_hidden():      # the worker needs nothing from __main__
            self.process.start()
        child.close()
        self.task: tuple | None = None        # (task_id, future) being run


class MemoryBoundedPool(concurrent.futures.Executor):
    """``workers`` processes, each held to ``memory_budget`` bytes above its baseline
    (None: no budget) and recycled between tasks when it cannot get back under it."""

    def __init__(self, workers: int, memory_budget: int | None = None,
                 log: Callable[[str], None] | None = None):
        if workers < 1:
            raise ValueError(f"workers: must be at least 1, got {workers}")
        self.workers = int(workers)
        self.memory_budget = memory_budget
        self.name = f"local pool ({self.workers} processes" + (
            f", {memory_budget / 1e6:g} MB each)" if memory_budget is not None else ")")
        self._log = log or (lambda text: None)
        self._ctx: Any = multiprocessing.get_context("spawn")
        self._lock = threading.Condition()
        self._queue: collections.deque = collections.deque()
        self._ids = itertools.count(1)
        self._pool: list[_Worker] = []
        self._closing = False
        self.recycles = 0
        self.deaths = 0
        self.last_memory: dict = {}           # worker pid -> its last memory report
        self._wake_reader, self._waker = self._ctx.Pipe(duplex=False)
        self._thread = threading.Thread(target=self._run, name="erm_planner_study_pool",
                                        daemon=True)
        self._thread.start()

    def submit(self, fn, /, *args, **kwargs):
        future: concurrent.futures.Future = concurrent.futures.Future()
        with self._lock:
            if self._closing:
                raise RuntimeError("cannot submit to a pool that is shut down")
            self._queue.append((next(self._ids), future, fn, args, kwargs))
            self._lock.notify_all()
        self._wake()
        return future

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False):
        with self._lock:
            self._closing = True
            if cancel_futures:
                while self._queue:
                    self._queue.popleft()[1].cancel()
            self._lock.notify_all()
        self._wake()
        if wait:
            self._thread.join()

    # ---------------------------------------------------------------- dispatcher
    def _wake(self):
        try:
            self._waker.send(None)
        except OSError:
            pass

    def _run(self):
        try:
            self._serve()
        finally:
            for worker in self._pool:
                try:
                    worker.conn.send(None)
                except OSError:
                    pass
            for worker in self._pool:
                worker.process.join(10.0)
                if worker.process.is_alive():
                    worker.process.kill()
                    worker.process.join(5.0)
            self._pool.clear()

    def _serve(self):
        while True:
            with self._lock:
                busy = [w for w in self._pool if w.task is not None]
                if self._closing and not self._queue and not busy:
                    return
                while len(self._pool) < min(self.workers, len(self._queue) + len(busy)):
                    self._pool.append(_Worker(self._ctx, self.memory_budget))
                for worker in self._pool:
                    while worker.task is None and self._queue:
                        task_id, future, fn, args, kwargs = self._queue.popleft()
                        if not future.set_running_or_notify_cancel():
                            continue                 # canceled while queued
                        worker.task = (task_id, future)
                        try:
                            worker.conn.send((task_id, fn, args, kwargs))
                        except Exception as exc:     # unpicklable task: its future fails
                            worker.task = None
                            future.set_exception(exc)
            handles: list = [self._wake_reader]
            for worker in self._pool:
                handles += [worker.conn, worker.process.sentinel]
            ready = multiprocessing.connection.wait(handles, timeout=1.0)
            if self._wake_reader in ready:
                while self._wake_reader.poll():
                    self._wake_reader.recv()
            for worker in list(self._pool):
                if worker.conn in ready or worker.process.sentinel in ready:
                    self._collect(worker)

    def _collect(self, worker: _Worker):
        reply = None
        try:
            if worker.conn.poll():
                reply = worker.conn.recv()
        except (EOFError, OSError):
            reply = None
        except Exception as exc:             # an answer that does not load
            task = worker.task
            worker.task = None
            self._retire(worker)
            if task is not None:
                task[1].set_exception(RuntimeError(f"unreadable answer from the study "
                                                   f"worker: {exc}"))
            return
        if reply is not None:
            task_id, ok, value, memory, recycle = reply
            pid = worker.process.pid
            if memory is not None:
                self.last_memory[pid] = memory
            task = worker.task
            worker.task = None
            if task is not None and task[0] == task_id:
                future = task[1]
                if ok:
                    future.set_result(value)
                else:
                    future.set_exception(value)
            if recycle:
                self.recycles += 1
                self._log(f"[study pool] worker {pid} recycled (recycle #{self.recycles}): "
                          f"it held {memory['held_bytes'] / 1e6:.0f} MB above its baseline "
                          f"with its solver cache emptied, more than its "
                          f"{memory['budget_bytes'] / 1e6:.0f} MB budget")
                self._retire(worker)
            return
        if not worker.process.is_alive():
            task = worker.task
            self._retire(worker)
            if task is not None:
                self.deaths += 1
                task[1].set_exception(WorkerDied(
                    f"the study worker process {worker.process.pid} ended during a task "
                    f"(exit code {worker.process.exitcode})"))

    def _retire(self, worker: _Worker):
        worker.process.join(10.0)
        if worker.process.is_alive():
            worker.process.kill()
            worker.process.join(5.0)
        worker.conn.close()
        with self._lock:
            if worker in self._pool:
                self._pool.remove(worker)
