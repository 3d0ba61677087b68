"""The request broker: queue, exactly-once answers, BUSY, duplicates, cancel, hand-off.

ROS-free (no rclpy): the planner node makes one :class:`RequestBroker` and wires its
channels to it; tests drive it from plain threads. The life of a request:

1. ``job = broker.new_job(request_id, source, payload=...)`` counts it as received and
   gives it an id if it has none (``req-<n>-<8 hex>``).
2. Either ``broker.refuse(job, outcome, text)`` (the caller could not even read the
   request: oversized, malformed) or ``broker.submit(job, request, ...)``, which
   validates the library request (:func:`erm_planner.request.resolve_request`), then
   queues it or refuses it at once: ``BUSY`` when ``queue_depth`` requests already wait
   behind a running solve, ``DUPLICATE_REQUEST`` when a request with that id is queued
   or being solved (an id may be reused once answered), ``CANCELED`` while stopping.
3. One worker thread takes the queued jobs in order and hands each to the solver
   (:class:`~.solver_worker.ProcessSolver` or :class:`~.solver_worker.ThreadSolver`),
   passing progress on and polling for a cancel at every solver iteration.
4. ``broker.cancel(job)``: a queued job is taken out of the queue and answered
   ``CANCELED`` at once; a running one is stopped by the solver at its next iteration
   (the worker process is killed if it does not stop within its ``stop_grace``).
5. Every job gets exactly one :class:`Answer`: the broker calls ``on_answer(job,
   answer)`` once (a second answer would be a bug; it is logged and dropped), stores
   what that returns as ``job.reply`` (the node's PlannedTrajectory), then sets
   ``job.done``.
6. A job made with ``gains=True`` whose answer is a plan then gets its TVLQR gains,
   computed by the solver where the solve ran, after the answer:
   ``on_gains(job, gains, why_not)`` (gains None with the reason when there are none).

A result holding NaN or infinity is never a success: it is answered
``NUMERICAL_ERROR`` with the offending arrays named in ``Answer.nonfinite``.
"""

from __future__ import annotations

import collections
import itertools
import math
import threading
import time
import traceback
import uuid
from dataclasses import dataclass, field
from typing import Any
from collections.abc import Callable

import numpy as np

from ..ids import shown_id
from ..outcome import Outcome
from ..planner import Progress
from ..request import InvalidRequestError, PlanRequest, ResolvedRequest, resolve_request
from ..result import PlanResult
from ..scenario import load_scenario

SHUTTING_DOWN = "the planner is shutting down"


@dataclass
class Answer:
    """The one answer of a job: its outcome, a text naming the field or the reason, and
    the result when a solve ran."""

    outcome: Outcome
    message: str = ""
    result: PlanResult | None = None
    refused: bool = False        # answered before any solve (invalid, busy, duplicate, ...)
    nonfinite: list[str] = field(default_factory=list)  # arrays holding NaN / infinity

    @property
    def success(self) -> bool:
        return self.outcome is Outcome.SUCCESS


@dataclass(eq=False)
class Job:
    """One request on its way through the broker."""

    request_id: str
    source: str                                   # e.g. topic | service | action
    payload: Any = None                           # the channel's own request (a message)
    on_progress: Callable[[Progress, float], None] | None = None
    is_canceled: Callable[[], bool] = lambda: False
    request: PlanRequest | None = None
    resolved: ResolvedRequest | None = None
    gains: bool = False                           # its plan's TVLQR gains are wanted
    received: float = field(default_factory=time.monotonic)
    accepted: bool = False
    started: float | None = None
    progress: Progress | None = None
    cancel_requested: bool = False
    answer: Answer | None = None
    reply: Any = None                             # what on_answer made of the answer
    answers: int = 0
    done: threading.Event = field(default_factory=threading.Event)

    def canceled(self) -> bool:
        return self.cancel_requested or bool(self.is_canceled())

    def wait(self, timeout: float | None = None) -> bool:
        return self.done.wait(timeout)


def nonfinite_arrays(result: PlanResult) -> list[str]:
    """Names of the result's arrays (and cost) that hold NaN or infinity."""
    bad = [name for name in PlanResult.ARRAYS
           if getattr(result, name) is not None
           and not np.all(np.isfinite(np.asarray(getattr(result, name), dtype=float)))]
    if result.success and not math.isfinite(float(result.cost)):
        bad.append("cost")
    return bad


class WorkQueue:
    """A bounded first-in, first-out queue served in order by one worker thread.

    ``handle(item)`` runs on the worker for each item taken (an exception is logged and
    the worker goes on); ``finish(item, value)``, if given, is called with what it
    returned once the item no longer counts as running. :meth:`put` refuses an item
    while stopping (:data:`STOPPING`) or when ``depth`` items already wait behind a
    running one (:data:`FULL`). ``lock`` guards the queue; a caller may hold it to
    make a check and a :meth:`put` one step.
    """

    STOPPING = "stopping"
    FULL = "full"

    def __init__(self, handle: Callable[[Any], Any], *, depth: int, name: str,
                 finish: Callable[[Any, Any], None] | None = None,
                 log: Callable[[str, str], None] | None = None):
        self.depth = int(depth)
        self.lock = threading.Condition(threading.RLock())
        self._handle = handle
        self._finish = finish
        self._name = name
        self._log = log or (lambda level, text: None)
        self._items: collections.deque = collections.deque()
        self._running: Any = None
        self._stopping = False
        self._worker: threading.Thread | None = None

    def start(self) -> WorkQueue:
        self._worker = threading.Thread(target=self._work, name=self._name, daemon=True)
        self._worker.start()
        return self

    @property
    def running(self) -> Any:
        """The item being handled (None: none)."""
        return self._running

    @property
    def stopping(self) -> bool:
        return self._stopping

    @property
    def worker(self) -> threading.Thread | None:
        return self._worker

    def items(self) -> list:
        """The queued items, in order (the running one not among them)."""
        with self.lock:
            return list(self._items)

    def __len__(self) -> int:
        return len(self._items)

    def __contains__(self, item) -> bool:
        with self.lock:
            return item in self._items

    def idle(self) -> bool:
        with self.lock:
            return self._running is None and not self._items

    def put(self, item, admit: Callable[[Any], Any] | None = None) -> Any:
        """Queue ``item``: None when queued, else why not: :data:`STOPPING`, what
        ``admit(item)`` returned when not None (called under the lock), or :data:`FULL`."""
        with self.lock:
            if self._stopping:
                return self.STOPPING
            refusal = admit(item) if admit is not None else None
            if refusal is not None:
                return refusal
            if len(self._items) >= self.depth and (self._running is not None or self._items):
                return self.FULL
            self._items.append(item)
            self.lock.notify_all()
        return None

    def remove(self, item) -> bool:
        """Take a queued ``item`` out; False if it is not queued (running or done)."""
        with self.lock:
            if item not in self._items:
                return False
            self._items.remove(item)
            return True

    def stop(self, timeout: float = 30.0) -> list:
        """Refuse new items, take the queued ones out and wait (up to ``timeout`` s) for
        the running one; returns the items that were queued, not handled."""
        with self.lock:
            self._stopping = True
            pending = list(self._items)
            self._items.clear()
            self.lock.notify_all()
        worker = self._worker
        if worker is not None and worker.is_alive() and threading.current_thread() is not worker:
            worker.join(timeout)
        return pending

    def _work(self):
        while True:
            with self.lock:
                while not self._items and not self._stopping:
                    self.lock.wait()
                if self._stopping:
                    return
                item = self._items.popleft()
                self._running = item
            value = None
            try:
                value = self._handle(item)
            except Exception as exc:
                self._log("error", f"{self._name}: {exc}\n{traceback.format_exc()}")
            finally:
                with self.lock:
                    self._running = None
            if self._finish is not None:
                self._finish(item, value)


class RequestBroker:
    """A bounded queue of plan requests (a :class:`WorkQueue`) in front of one solver."""

    def __init__(self, solver, *, queue_depth: int = 4,
                 on_answer: Callable[[Job, Answer], Any] | None = None,
                 on_gains: Callable[[Job, Any, str], None] | None = None,
                 log: Callable[[str, str], None] | None = None):
        self.solver = solver
        self.queue_depth = int(queue_depth)
        self._on_answer = on_answer
        self._on_gains = on_gains
        self._log = log or (lambda level, text: None)
        self._queue = WorkQueue(self._solve_job, depth=self.queue_depth,
                                name="erm_planner_worker", finish=self._answer_then_gains,
                                log=self._log)
        self._lock = self._queue.lock      # the queue's and the counters' lock
        self._active_ids: set[str] = set()
        self._counter = itertools.count(1)
        self.received = 0
        self.answered = 0
        self.outcomes: collections.Counter = collections.Counter()

    # ------------------------------------------------------------------ lifecycle
    def start(self) -> RequestBroker:
        """Start the solver (a failure is retried by the first solve) and the worker."""
        try:
            self.solver.start()
        except Exception as exc:
            self._log("error", f"cannot start the solver worker process: {exc}; "
                               f"retrying at the first request")
        self._queue.start()
        return self

    @property
    def stopping(self) -> bool:
        return self._queue.stopping

    def stop(self, timeout: float = 30.0):
        """The running solve is canceled, the queued jobs answered CANCELED, the solver
        closed. Jobs submitted from now on are answered CANCELED at once."""
        for job in self._queue.stop(timeout):
            self._finish(job, Answer(Outcome.CANCELED, SHUTTING_DOWN, refused=True))
        self.solver.close()

    # ------------------------------------------------------------------ intake
    def new_job(self, request_id: str = "", source: str = "", *, payload=None,
                on_progress: Callable[[Progress, float], None] | None = None,
                is_canceled: Callable[[], bool] | None = None, gains: bool = False) -> Job:
        """A job for a request just received (an empty id gets one assigned); ``gains``:
        its plan's TVLQR gains are wanted (``on_gains``)."""
        with self._lock:
            self.received += 1
            number = next(self._counter)
        job = Job(request_id or f"req-{number}-{uuid.uuid4().hex[:8]}", source,
                  payload=payload, on_progress=on_progress, gains=bool(gains))
        if is_canceled is not None:
            job.is_canceled = is_canceled
        return job

    def refuse(self, job: Job, outcome: Outcome, message: str) -> Job:
        """Answer ``job`` at once without solving it."""
        self._finish(job, Answer(Outcome.parse(outcome), message, refused=True))
        return job

    def submit(self, job: Job, request: PlanRequest, *, max_solve_time: float = 0.0,
               node_solver_options: dict | None = None, scenario_dir: str = "") -> Job:
        """Validate ``request`` and queue ``job``, or answer it at once (invalid, busy,
        duplicate, shutting down). ``max_solve_time`` (> 0) applies when the request sets
        none; ``node_solver_options`` are the node's IPOPT options, passed on as their
        layer of the solve plan (solve_plan.layered_options); ``scenario_dir`` holds the
        ``<model>.yaml`` scenarios ('' = the package's)."""
        try:
            if max_solve_time > 0 and request.max_solve_time is None:
                request.max_solve_time = float(max_solve_time)
            scenario = (load_scenario(f"{scenario_dir.rstrip('/')}/{request.model}.yaml")
                        if scenario_dir else None)
            job.resolved = resolve_request(request, scenario, node_options=node_solver_options)
            job.request = request
        except InvalidRequestError as exc:
            return self.refuse(job, Outcome.parse(exc.code), str(exc))
        except ValueError as exc:        # e.g. a scenario file that does not load
            return self.refuse(job, Outcome.INVALID_REQUEST, str(exc))
        except Exception as exc:
            self._log("error", f"[{shown_id(job.request_id)}] cannot check the request: {exc}\n"
                               f"{traceback.format_exc()}")
            self._finish(job, Answer(Outcome.UNKNOWN, f"internal planner error: {exc}"))
            return job
        def duplicate(job: Job):
            return job.request_id in self._active_ids or None

        with self._lock:
            waiting = len(self._queue)
            ahead = waiting + (self._queue.running is not None)
            why = self._queue.put(job, admit=duplicate)
            if why is None:
                job.accepted = True
                self._active_ids.add(job.request_id)
        if why is WorkQueue.STOPPING:
            return self.refuse(job, Outcome.CANCELED, SHUTTING_DOWN)
        if why is WorkQueue.FULL:
            return self.refuse(job, Outcome.BUSY,
                               f"queue full: {waiting} requests waiting "
                               f"(queue_depth {self.queue_depth}); try again later")
        if why is not None:
            return self.refuse(job, Outcome.DUPLICATE_REQUEST,
                               f"request_id: {shown_id(job.request_id)!r} is already queued "
                               f"or being solved")
        self._log("info", f"[{shown_id(job.request_id)}] {job.source} request queued: "
                          f"{request.model} {request.method} ({ahead} ahead)")
        return job

    def cancel(self, job: Job) -> bool:
        """Cancel ``job``: a queued one is answered CANCELED now, a running one is stopped
        at the solver's next iteration. False if it has already been answered."""
        with self._lock:
            if self._queue.remove(job):
                job.cancel_requested = True
            elif self._queue.running is job:
                job.cancel_requested = True
                return True
            else:
                return False
        self._finish(job, Answer(Outcome.CANCELED, "canceled while queued, before the "
                                                    "solve started", refused=True))
        return True

    def find(self, request_id: str) -> Job | None:
        """The queued or running job with ``request_id``."""
        with self._lock:
            running = self._queue.running
            if running is not None and running.request_id == request_id:
                return running
            for job in self._queue.items():
                if job.request_id == request_id:
                    return job
        return None

    # ------------------------------------------------------------------ state
    @property
    def running(self) -> Job | None:
        return self._queue.running

    @property
    def queued(self) -> list[str]:
        return [j.request_id for j in self._queue.items()]

    def idle(self) -> bool:
        return self._queue.idle()

    def snapshot(self) -> dict:
        """The running job, the queued ids and the counters (``answers_by_outcome``)."""
        with self._lock:
            running = self._queue.running
            state: dict[str, Any] = {"state": "solving" if running else "idle",
                     "queued": [j.request_id for j in self._queue.items()],
                     "received": self.received, "answered": self.answered,
                     "answers_by_outcome": {o.value: n for o, n in self.outcomes.items()},
                     "queue_depth": self.queue_depth}
        if running is not None:
            current = {"request_id": running.request_id, "source": running.source,
                       "elapsed": time.monotonic() - (running.started or running.received)}
            p = running.progress
            if p is not None:
                current.update(stage=p.stage, stages=p.stages, stage_label=p.stage_label,
                               iteration=p.iteration.iteration,
                               objective=p.iteration.objective)
            state["current"] = current
        return state

    # ------------------------------------------------------------------ worker
    def _solve_job(self, job: Job) -> Answer:
        """The queue's handler: the job's answer (:meth:`_finish` follows)."""
        try:
            return self._solve(job)
        except Exception as exc:
            self._log("error", f"[{shown_id(job.request_id)}] planner error: {exc}\n"
                               f"{traceback.format_exc()}")
            return Answer(Outcome.UNKNOWN, f"internal planner error: {exc}")

    def _solve(self, job: Job) -> Answer:
        if job.canceled():
            return Answer(Outcome.CANCELED, "canceled before the solve started")
        job.started = started = time.monotonic()

        def on_progress(progress: Progress):
            job.progress = progress
            if job.on_progress is not None:
                job.on_progress(progress, time.monotonic() - started)

        def should_stop() -> bool:
            return self._queue.stopping or job.canceled()

        self._log("info", f"[{shown_id(job.request_id)}] solving")
        outcome = self.solver.solve(job.resolved, gains=job.gains, on_progress=on_progress,
                                    should_cancel=should_stop)
        by_shutdown = self._queue.stopping and not job.canceled()
        if outcome.error is not None:
            status, message = outcome.error
            status = Outcome.parse(status)
            if status is Outcome.CANCELED and by_shutdown:
                message = f"{SHUTTING_DOWN}; {message}"
            return Answer(status, message)
        result = outcome.result
        if result.status == Outcome.CANCELED and by_shutdown:
            result.message = SHUTTING_DOWN
        # A plan with NaN / infinity is never a success.
        bad = nonfinite_arrays(result)
        if bad and result.success:
            result.status = Outcome.NUMERICAL_ERROR.value
            result.message = (f"the solver reported success but {', '.join(bad)} hold NaN or "
                              f"infinity; not a usable plan")
        return Answer(Outcome.parse(result.status), result.message, result=result,
                      nonfinite=bad)

    # ------------------------------------------------------------------ answers
    def _answer_then_gains(self, job: Job, answer: Answer):
        """The queue's finish: the job's answer, then (asked for, and a plan) its gains."""
        self._finish(job, answer)
        if not job.gains or answer.result is None:
            return
        try:
            gains, why = self.solver.collect_gains()
            if answer.success and self._on_gains is not None:
                self._on_gains(job, gains, why)
        except Exception as exc:
            self._log("error", f"[{shown_id(job.request_id)}] feedback gains failed: {exc}\n"
                               f"{traceback.format_exc()}")

    def _finish(self, job: Job, answer: Answer):
        """Record ``answer`` as the one answer of ``job`` and hand it to ``on_answer``."""
        with self._lock:
            job.answers += 1
            second = job.answers > 1
            if not second:
                job.answer = answer
                if job.accepted:
                    self._active_ids.discard(job.request_id)
                self.answered += 1
                self.outcomes[answer.outcome] += 1
        if second:           # never answer twice (a bug if it happens)
            self._log("error", f"[{shown_id(job.request_id)}] second answer suppressed "
                               f"({answer.outcome.value})")
            return
        try:
            if self._on_answer is not None:
                job.reply = self._on_answer(job, answer)
        except Exception as exc:
            self._log("error", f"[{shown_id(job.request_id)}] answer handler failed: {exc}\n"
                               f"{traceback.format_exc()}")
        finally:
            job.done.set()
