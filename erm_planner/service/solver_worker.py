"""Where the planner service's solves run: a worker process (default) or a thread.

ROS-free (no rclpy): the request broker (:mod:`erm_planner.service.broker`) hands each
queued request to one of these solvers.

Why a process. CasADi 3.8.2's Python module is built with SWIG ``-threads`` and
``CASADI_WITH_PYTHON_GIL_RELEASE``: a solve releases the GIL while IPOPT runs and
takes it back for each Python callback (the per-iteration callback that reports
progress and polls for a stop). Measured here (``scripts/reliability_figures.py``):
a Python thread counting while a 101-knot ERM solve runs in another thread keeps
going with its longest pause about 20 ms (one iteration is about 50 ms), against
1.9 s while a GIL-holding C call (``sorted`` of 3 M floats) runs. So a solve on a
thread does not starve the executor; what a thread cannot give is

* crash isolation: an abort or segfault in IPOPT / MUMPS / CasADi (C++) ends the
  whole node, every queued request and every open action goal with it;
* a hard stop: a solve stuck in C++ (a long build, one huge iteration) or in a
  callback cannot be interrupted from another thread; only a process can be killed.

So the node solves in one long-lived worker process (``solver_isolation: process``).
It is started with ``forkserver`` (or ``spawn``), never by forking the node, whose
rclpy context and DDS threads must not be copied. The forkserver preloads this
module (numpy, CasADi and the library, no rclpy), so a fresh worker after a crash
is ready in tens of milliseconds. The worker keeps one :class:`Planner`, so its
solver cache stays warm across requests (a crash or a kill loses it; the next
request of that shape rebuilds).

Protocol (one duplex pipe, one Event):

* node -> worker: ``("plan", job, ResolvedRequest, gains)`` and ``("stop",)``;
* worker -> node: ``("progress", job, Progress)`` per solver iteration, then
  ``("memory", job, report, recycle)`` (below), then one of
  ``("result", job, PlanResult, builds, cache)``, ``("stopped", job, code, text, builds,
  cache)``, ``("invalid", job, code, field, text)``, ``("error", job, text, traceback)``;
  after a result, when ``gains`` was asked for, ``("gains", job, TrackingGains or None,
  why not)``: the plan's TVLQR gains (:func:`plan_gains`), computed in the worker once
  the result is sent, so no answer waits for them (the node reads them with
  :meth:`ProcessSolver.collect_gains` after it has answered); a worker to be recycled
  (below) sends them just before its result instead, as it exits after answering;
* the ``cancel`` Event: set by the node on cancel, time-out backstop or shutdown;
  the worker's ``should_stop`` polls it at every IPOPT iteration.

The node's side (:class:`ProcessSolver`) waits on the pipe and the process sentinel
together, so a worker that dies (any signal, any exit) is seen at once; a worker
that does not stop within ``stop_grace`` seconds of a cancel, of its time limit or
of shutdown is killed (SIGKILL). Either way the request gets an error code and the
next request gets a fresh worker. :class:`ThreadSolver` runs the same job function
in the node's own worker thread (``solver_isolation: thread``).

Memory (:mod:`erm_planner.memory`). The worker keeps its resident memory above its
baseline (measured when it starts: the interpreter, numpy, CasADi and the library
loaded, a Planner made; not counted) within ``memory_budget`` bytes (the node's
``solver_cache_mb``). After each job, before its answer, it hands freed memory back
to the system (glibc ``malloc_trim``), measures its RSS and, while above the budget,
drops least recently used solvers, measuring again after each
(:meth:`~erm_planner.memory.MemoryBudget.fit`); a build also first drops solvers
until the measured memory leaves room for it. The ``("memory", ...)`` report says
what it holds; ``recycle`` is true when even with its caches empty it stays above
the budget (memory the allocator cannot return). Then the worker exits once its
answer is sent, and the node, before it passes that answer on, starts a fresh worker
(as Celery's ``worker_max_memory_per_child``): the node's queue is untouched, no
request is lost or answered twice, and the recycle is counted (``recycles`` in
``~/status``) and logged.

What a job runs is a *job function* (:data:`JobFunction`, by default :func:`run_job`:
the planner's solve); both solvers take another one, e.g. a test's that wraps it to
make solves misbehave. The worker process unpickles it by name, so it is a
module-level function.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import multiprocessing.connection
import os
import signal
import sys
import threading
import time
import traceback
import types
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from ..library import LibrarySettings
from ..memory import (ALLOCATOR, RETURNS_FREED_MEMORY, MemoryBudget, memory_sample,
                      register_holder)
from ..outcome import Outcome
from ..planner import Planner, Progress
from ..request import InvalidRequestError, ResolvedRequest
from ..result import PlanResult

START_METHODS = ("forkserver", "spawn")


# ---------------------------------------------------------------- the job itself
# (planner, request, on_progress, should_stop) -> PlanResult: what one job runs
JobFunction = Callable[[Planner, ResolvedRequest, Callable[[Progress], None] | None,
                        Callable[[], bool]], PlanResult]


def run_job(planner: Planner, request: ResolvedRequest,
            on_progress: Callable[[Progress], None] | None,
            should_stop: Callable[[], bool]) -> PlanResult:
    """Solve ``request`` with ``planner`` (the default job function)."""
    return planner.plan(request, on_progress=on_progress, should_stop=should_stop)


FLAT_TERRAIN_ONLY = "the TVLQR linearizes flat terrain, and this plan is on a terrain profile"
GAINS_TIMEOUT = 120.0   # s the node waits for a plan's gains before it restarts the worker


def plan_gains(planner: Planner, result: PlanResult) -> tuple[Any, str]:
    """The time-varying LQR gains of a successful plan
    (:func:`erm_planner.simulation.tracking.tvlqr` with the planner's model), where the
    plan was solved; (None, why) when there are none."""
    if not result.success:
        return None, f"the plan did not succeed ({result.status})"
    if result.request.terrain_profile:
        return None, FLAT_TERRAIN_ONLY
    try:
        from ..simulation.tracking import tvlqr
        return tvlqr(result, planner.model(result.request.model)), ""
    except Exception as exc:
        return None, f"{type(exc).__name__}: {exc}"


# ---------------------------------------------------------------- worker process
def worker_main(conn, cancel, parent_pid: int, cache_bytes: int | None = None,
                library: LibrarySettings | None = None,
                memory_budget: int | None = None, job_function: JobFunction = run_job):
    """The worker process: solve the jobs the node sends, one at a time, with
    ``job_function`` (its solver cache holds at most ``cache_bytes`` by its own count:
    SolverCache.max_bytes; the process at most ``memory_budget`` bytes above its
    baseline, measured), starting them from its plan ``library`` (None: every job
    starts cold)."""
    # Ctrl-C in a terminal signals the whole process group: the node decides when
    # the worker stops (it cancels the solve, then sends "stop").
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    planner = Planner(library=library.open() if library is not None else None)
    planner.solvers.max_bytes = cache_bytes
    budget = (MemoryBudget(memory_budget, holders=memory_holders(planner))
              if memory_budget is not None else None)
    planner.solvers.memory_budget = budget

    # The worker's parent is the node (spawn) or the node's forkserver, which exits
    # with the node: a changed parent means the node is gone.
    first_parent = os.getppid()

    def orphaned() -> bool:
        if os.getppid() != first_parent:
            return True
        try:
            os.kill(parent_pid, 0)
        except ProcessLookupError:
            return True
        except PermissionError:
            pass
        return False

    send_lock = threading.Lock()

    def send(reply):
        with send_lock:
            conn.send(reply)

    while True:
        try:
            message = conn.recv()
        except (EOFError, OSError):
            return                       # the node is gone
        if message[0] != "plan":
            return
        _, job, request, gains = message
        try:
            answered = _run_in_thread(planner, job, request, job_function, send, cancel,
                                      orphaned, budget, gains)
        except (BrokenPipeError, EOFError, OSError):
            return
        if answered is None:
            return
        if answered:              # recycled: the node starts a fresh worker
            conn.close()
            os._exit(0)


WORKER_POLL = 0.02           # s: how often the worker checks a job's deadline and cancel


class LibraryMemory:
    """The planner's plan library as a :class:`~erm_planner.memory.MemoryHolder`: its
    entries and their size (its own count, the JSON text) in every memory report. It
    drops nothing for the memory budget (it keeps to its own ``plan_library_mb``, and
    its entries may be files other processes share); a recycled worker loses an
    in-memory library (``plan_library_dir`` keeps one across workers)."""

    memory_name = "plan_library"

    def __init__(self, library):
        self.library = library
        register_holder(self)

    @classmethod
    def of(cls, planner: Planner) -> LibraryMemory | None:
        library = getattr(planner, "library", None)
        return cls(library) if library is not None else None

    def held_bytes(self) -> int:
        return int(self.library.bytes)

    def entry_count(self) -> int:
        return int(self.library.status()["entries"])

    def release_one(self) -> bool:
        return False


def memory_holders(planner: Planner) -> list:
    """What ``planner`` keeps across jobs, as memory holders: its solver cache (asked
    first) and its plan library (reported)."""
    library = LibraryMemory.of(planner)
    return [planner.solvers] + ([library] if library is not None else [])


def fit_memory(planner: Planner, budget: MemoryBudget | None) -> tuple[dict | None, bool]:
    """After a job: the worker's memory report and whether to recycle it (above its
    budget with nothing left to drop, and no build still running in it)."""
    if budget is None:
        return None, False
    report = budget.fit()
    recycle = report.over_budget and not report.busy and not planner.solvers.building
    return report.as_dict(), recycle


def cache_info(planner: Planner) -> dict:
    """The solver cache's state, for ~/status: entries, bytes, budget, evictions."""
    cache = planner.solvers
    return {"entries": len(cache), "bytes": cache.total_bytes, "max_bytes": cache.max_bytes,
            "evictions": cache.evictions, "builds": cache.builds,
            "library": planner.library.status() if planner.library is not None else None}


def _start_job_thread(planner: Planner, job: int, request: ResolvedRequest,
                      job_function: JobFunction, send: Callable[[tuple], None], cancel,
                      orphaned: Callable[[], bool], stop: threading.Event,
                      done: threading.Event, box: dict) -> None:
    """Run ``job_function`` on a thread: its progress is sent until ``stop``; its reply
    (or ``gone`` when the pipe to the node broke) goes into ``box``, then ``done``."""
    def on_progress(p: Progress):
        if not stop.is_set():
            send(("progress", job, p))

    def work():
        try:
            result = job_function(planner, request, on_progress,
                                  lambda: stop.is_set() or cancel.is_set() or orphaned())
            box["reply"] = ("result", job, result, planner.solvers.builds,
                            cache_info(planner))
        except InvalidRequestError as exc:
            box["reply"] = ("invalid", job, exc.code, exc.field, str(exc))
        except (BrokenPipeError, EOFError, OSError):
            box["gone"] = True
        except Exception as exc:
            box["reply"] = ("error", job, f"{type(exc).__name__}: {exc}",
                            traceback.format_exc())
        finally:
            done.set()

    threading.Thread(target=work, name=f"erm_planner_job_{job}", daemon=True).start()


def _stop_reason(cancel, deadline: float | None, limit: float,
                 now: float) -> tuple[str, str] | None:
    """(outcome, why) when the job is canceled or past its time limit, else None."""
    if cancel.is_set():
        return (Outcome.CANCELED.value, "canceled")
    if deadline is not None and now > deadline:
        return (Outcome.TIMEOUT.value, f"max_solve_time {limit:g} s exceeded")
    return None


def _send_reply(planner: Planner, job: int, reply: tuple, send: Callable[[tuple], None],
                orphaned: Callable[[], bool], budget: MemoryBudget | None,
                gains: bool) -> bool:
    """Send the memory report, then ``reply`` (a result with the cache after the fit)
    and, for a result when ``gains``, the plan's gains: before the reply when the worker
    is to be recycled (it exits once it has answered). Returns whether to recycle."""
    report, recycle = fit_memory(planner, budget)
    send(("memory", job, report, recycle))
    if reply[0] == "result":
        reply = reply[:4] + (cache_info(planner),)     # the cache after the fit
    gains = gains and reply[0] == "result"
    if gains and recycle:      # this worker exits once it has answered: its gains go first
        send(_gains_message(planner, job, reply[2], orphaned))
    send(reply)
    if gains and not recycle:
        send(_gains_message(planner, job, reply[2], orphaned))
    return recycle


def _run_in_thread(planner: Planner, job: int, request: ResolvedRequest,
                   job_function: JobFunction, send: Callable[[tuple], None], cancel,
                   orphaned: Callable[[], bool],
                   budget: MemoryBudget | None = None, gains: bool = False) -> bool | None:
    """Solve one job on a thread of the worker and answer it: with its result, or, when
    its time limit passes (or it is canceled) while an NLP is being built (no iteration
    callback runs then, so the library cannot see its deadline), at once with
    TIMEOUT (CANCELED). The build goes on in the background and its solver stays in the
    cache (the warm cache is not lost, and no process is killed); that thread's solve
    then stops at its first iteration and its result is dropped. Each answer is
    preceded by the worker's memory report (:func:`fit_memory`); a result is followed,
    when ``gains`` is asked for, by the plan's gains. Returns None when the node is gone,
    else whether the worker is to be recycled."""
    stop = threading.Event()          # this job is answered: its thread stops
    done = threading.Event()
    box: dict[str, Any] = {}
    started = time.monotonic()
    limit = float(request.max_solve_time or 0.0)
    deadline = started + limit if limit > 0 else None
    _start_job_thread(planner, job, request, job_function, send, cancel, orphaned, stop,
                      done, box)
    while not done.wait(WORKER_POLL):
        now = time.monotonic()
        if orphaned():
            return None
        why = _stop_reason(cancel, deadline, limit, now)
        if why is not None and planner.solvers.building:
            stop.set()
            report, recycle = fit_memory(planner, budget)
            send(("memory", job, report, recycle))
            send(("stopped", job, why[0], f"{why[1]} while the solver was being built "
                                          f"(after {now - started:.2f} s); the build goes "
                                          f"on in the worker and stays cached",
                  planner.solvers.builds, cache_info(planner)))
            return recycle
    if box.get("gone"):
        return None
    return _send_reply(planner, job, box["reply"], send, orphaned, budget, gains)


def _gains_message(planner: Planner, job: int, result: PlanResult,
                   orphaned: Callable[[], bool]) -> tuple:
    # not beside a build an earlier, abandoned job left running: building CasADi
    # expressions (the TVLQR's linearization, once per model) beside it is unsafe
    while planner.solvers.building and not orphaned():
        time.sleep(WORKER_POLL)
    return ("gains", job) + plan_gains(planner, result)


# ---------------------------------------------------------------- node side
@dataclass
class _SolveWatch:
    """The clocks of one solve on the node side: its time limit, the backstop past
    which an unanswered worker is killed, and when a cancel was passed on."""

    limit: float                 # max_solve_time (0: none)
    stop_grace: float
    cancel_sent: float | None = None
    progress_at_cancel: int = 0  # progress reports counted when the cancel was sent
    backstop: float | None = None

    def __post_init__(self):
        # The library ends a solve at its deadline by itself (checked every iteration);
        # the node kills the worker only if it has not answered stop_grace s later.
        if self.limit > 0:
            self.backstop = time.monotonic() + self.limit + self.stop_grace


@dataclass
class WorkerAnswer:
    """What a solve gave: a result, or an error (its :class:`Outcome`, message).

    (Not :class:`erm_planner.optimization.solver.SolveOutcome`, which is one IPOPT
    solve's outcome inside the library.)
    """

    result: PlanResult | None = None
    error: tuple[Outcome, str] | None = None
    builds: int | None = None


class ProcessSolver:
    """Solves in a worker process; restarts it after a crash or a kill."""

    isolation = "process"

    def __init__(self, start_method: str = "forkserver", stop_grace: float = 2.0,
                 log: Callable[[str, str], None] | None = None, poll_period: float = 0.02,
                 cache_bytes: int | None = None, library: LibrarySettings | None = None,
                 memory_budget: int | None = None, job_function: JobFunction = run_job):
        if start_method not in START_METHODS:
            raise ValueError(f"worker_start_method: expected one of {START_METHODS}, "
                             f"got {start_method!r}")
        self._ctx: Any = multiprocessing.get_context(start_method)
        if start_method == "forkserver":
            # No effect once this process's forkserver runs (then it already has it).
            self._ctx.set_forkserver_preload([__name__])
        self.start_method = start_method
        self.job_function = job_function    # what each job runs (a module-level function)
        self.cache_bytes = cache_bytes
        self.library = library
        # bytes the worker may hold above its baseline (measured), None: no limit
        self.memory_budget = memory_budget
        self.stop_grace = float(stop_grace)
        self.poll_period = float(poll_period)
        self._log = log or (lambda level, text: None)
        self._lock = threading.Lock()
        # the worker process, its end of the pipe and its cancel event (None: no worker)
        self._process: Any = None
        self._conn: Any = None
        self._cancel: Any = None
        self._job = 0
        self.starts = 0
        self.crashes = 0          # worker died during a solve
        self.kills = 0            # worker killed because it did not stop in time
        self.builds = 0           # solver builds of the current worker
        self.cache: dict = {}     # its solver cache (solver_worker.cache_info)
        self.memory: dict | None = None   # its last memory report (MemoryReport.as_dict)
        self.recycles = 0         # workers replaced between jobs for their memory
        self.memory_evictions = 0  # solvers dropped by the measured-memory rule, all workers
        self._recycle_due = False
        self._gains_job: int | None = None     # the job whose gains the worker computes
        self._gains_ready: tuple | None = None  # gains sent before their result (recycle)
        self.last_exit = ""
        self.last_cancel_iterations: int | None = None
        self._progress = 0

    # -- lifecycle
    @property
    def pid(self) -> int | None:
        return self._process.pid if self._process is not None else None

    def alive(self) -> bool:
        return self._process is not None and self._process.is_alive()

    def start(self):
        """Start a worker if none is running (the node calls it at start-up)."""
        with self._lock:
            if self.alive():
                return
            self._discard()
            parent, child = self._ctx.Pipe(duplex=True)
            cancel = self._ctx.Event()
            process = self._ctx.Process(target=worker_main,
                                        args=(child, cancel, os.getpid(), self.cache_bytes,
                                              self.library, self.memory_budget,
                                              self.job_function),
                                        name="erm_planner_solver", daemon=True)
            with main_module_hidden():
                process.start()
            child.close()
            self._process, self._conn, self._cancel = process, parent, cancel
            self.starts += 1
            self.builds = 0
            self.cache = {"entries": 0, "bytes": 0, "max_bytes": self.cache_bytes,
                          "evictions": 0, "builds": 0}
            self.memory = None
            self._recycle_due = False
        self._log("info", f"solver worker process {process.pid} started "
                          f"({self.start_method}, start #{self.starts})")

    def _restart(self):
        """Start the next worker now (if that fails, the next solve tries again)."""
        try:
            self.start()
        except Exception as exc:
            self._log("error", f"cannot start a fresh solver worker: {exc}")

    def _discard(self):
        """Forget a dead (or killed) worker."""
        if self._conn is not None:
            try:
                self._conn.close()
            except OSError:
                pass
        if self._process is not None:
            self._process.join(timeout=5.0)
        self._process = self._conn = self._cancel = None

    def _kill(self):
        process = self._process
        if process is not None and process.is_alive():
            process.kill()
            process.join(timeout=10.0)
        self.last_exit = _exit_text(process.exitcode if process is not None else None)
        self._discard()

    def close(self, timeout: float = 5.0):
        """Stop the worker (it is idle when the node calls this)."""
        with self._lock:
            process, conn = self._process, self._conn
            if process is None:
                return
            if self._cancel is not None:
                self._cancel.set()
            try:
                conn.send(("stop",))
            except (OSError, ValueError):
                pass
            process.join(timeout)
            if process.is_alive():
                process.kill()
                process.join(timeout)
            self._discard()

    # -- one solve
    def solve(self, request: ResolvedRequest, *, gains: bool = False,
              on_progress: Callable[[Progress], None] | None = None,
              should_cancel: Callable[[], bool] = lambda: False) -> WorkerAnswer:
        """Solve ``request`` in the worker; never raises for what the worker does.
        ``gains``: the worker then computes the plan's TVLQR gains, which
        :meth:`collect_gains` reads (after the answer is passed on)."""
        if self._gains_job is not None:       # gains nobody collected: read and dropped
            self.collect_gains()
        self._gains_ready = None
        try:
            self.start()
        except Exception as exc:
            return WorkerAnswer(error=(Outcome.UNKNOWN, f"cannot start the solver worker: {exc}"))
        self._job += 1
        job = self._job
        conn, process, cancel = self._conn, self._process, self._cancel
        cancel.clear()
        try:
            conn.send(("plan", job, request, bool(gains)))
        except (OSError, ValueError) as exc:
            self._kill()
            return WorkerAnswer(error=(Outcome.SOLVER_FAILED,
                                       f"solver worker unreachable ({exc}); restarted"))
        watch = _SolveWatch(float(request.max_solve_time or 0.0), self.stop_grace)
        self._progress = 0
        eof = False
        while True:
            if not eof:
                try:
                    outcome = self._read_answer(conn, process, job, on_progress)
                    if outcome is not None:
                        return self._answered(outcome, job, gains, watch)
                except (EOFError, OSError):
                    eof = True                   # the worker is gone (or going)
                except Exception as exc:
                    self._kill()
                    return WorkerAnswer(error=(Outcome.UNKNOWN,
                                               f"unreadable answer from the solver "
                                               f"worker ({exc}); worker restarted"))
            else:
                process.join(self.poll_period)
            if eof or not process.is_alive():
                died = self._died_during_solve(process)
                if died is not None:
                    return died
            why = self._overdue(watch, should_cancel, cancel)
            if why is not None:
                return self._kill_unresponsive(process, why, watch.limit)

    def _read_answer(self, conn, process, job: int, on_progress) -> WorkerAnswer | None:
        """Wait up to poll_period for the worker's messages and handle them; the
        answer of ``job`` when it came."""
        multiprocessing.connection.wait([conn, process.sentinel], self.poll_period)
        while conn.poll():
            outcome = self._handle(conn.recv(), job, on_progress)
            if outcome is not None:
                return outcome
        return None

    def _answered(self, outcome: WorkerAnswer, job: int, gains: bool,
                  watch: _SolveWatch) -> WorkerAnswer:
        """Book ``outcome`` of ``job``: the iterations after a cancel, the gains that
        follow a result, a recycle that is due."""
        if watch.cancel_sent is not None:
            # iterations the solver ran after the cancel was sent (progress still in
            # the pipe then counts too)
            self.last_cancel_iterations = self._progress - watch.progress_at_cancel
        if gains and outcome.result is not None and self._gains_ready is None:
            self._gains_job = job      # they follow the result
        elif self._recycle_due:        # (its gains came first)
            self._recycle()
        return outcome

    def _died_during_solve(self, process) -> WorkerAnswer | None:
        """The answer when the worker process has died (it is then replaced), None
        while it still runs."""
        if process.is_alive():
            process.join(1.0)
        if process.is_alive():
            return None
        self.crashes += 1
        self.last_exit = _exit_text(process.exitcode)
        pid = process.pid
        self._discard()
        self._log("error", f"solver worker process {pid} died during a solve "
                           f"({self.last_exit}); starting a fresh one")
        self._restart()
        return WorkerAnswer(error=(
            Outcome.SOLVER_FAILED, f"the solver worker process died during the solve "
                             f"({self.last_exit}); the planner started a fresh one"))

    def _overdue(self, watch: _SolveWatch, should_cancel: Callable[[], bool],
                 cancel) -> Outcome | None:
        """Pass a cancel on to the worker once asked; CANCELED (TIMEOUT) when the
        worker has not answered stop_grace s after the cancel (after its time limit)."""
        now = time.monotonic()
        if watch.cancel_sent is None and should_cancel():
            watch.cancel_sent = now
            watch.progress_at_cancel = self._progress
            cancel.set()
        if watch.cancel_sent is not None and now - watch.cancel_sent > self.stop_grace:
            return Outcome.CANCELED
        if watch.backstop is not None and now > watch.backstop:
            return Outcome.TIMEOUT
        return None

    def _kill_unresponsive(self, process, why: Outcome, limit: float) -> WorkerAnswer:
        """Kill a worker that did not stop at a cancel or its time limit and start a
        fresh one; the answer says so."""
        self.kills += 1
        pid = process.pid
        self._kill()
        self._log("error", f"solver worker process {pid} did not stop within "
                           f"{self.stop_grace:g} s of a "
                           f"{'cancel' if why is Outcome.CANCELED else 'time limit'}; "
                           f"killed, starting a fresh one")
        self._restart()
        text = ("canceled" if why is Outcome.CANCELED else
                f"max_solve_time {limit:g} s exceeded")
        return WorkerAnswer(error=(why, f"{text}; the solver did not stop within "
                                        f"{self.stop_grace:g} s, so its worker "
                                        f"process was killed and restarted"))

    def collect_gains(self) -> tuple[Any, str]:
        """The TVLQR gains the worker computes after the last solve's result (asked for
        with ``gains``): (TrackingGains, "") or (None, why not). A worker that dies or
        does not send them within GAINS_TIMEOUT s is replaced."""
        ready, self._gains_ready = self._gains_ready, None
        if ready is not None:
            return ready
        job, self._gains_job = self._gains_job, None
        if job is None:
            return None, "no gains were asked for"
        conn, process = self._conn, self._process
        deadline = time.monotonic() + GAINS_TIMEOUT
        why = ""
        try:
            while time.monotonic() < deadline:
                multiprocessing.connection.wait([conn, process.sentinel], self.poll_period)
                while conn.poll():
                    message = conn.recv()
                    if message[0] == "gains" and message[1] == job:
                        return message[2], message[3]
                if not process.is_alive():
                    break
            why = "the solver worker process did not send them"
        except (EOFError, OSError):
            why = "the solver worker process is gone"
        finally:
            if self._recycle_due and not why:
                self._recycle()      # (not due: a recycled worker sends its gains first)
        pid = process.pid
        self._kill()
        self._log("error", f"solver worker process {pid}: no feedback gains ({why}, "
                           f"{self.last_exit}); starting a fresh one")
        self._restart()
        return None, f"{why} ({self.last_exit}); the planner started a fresh one"

    def _handle(self, message, job: int, on_progress) -> WorkerAnswer | None:
        kind, message_job = message[0], message[1]
        if message_job != job:
            return None                      # late words of an earlier job
        if kind == "progress":
            self._progress += 1
            if on_progress is not None:
                on_progress(message[2])
            return None
        if kind == "gains":            # before the result: the worker is to be recycled
            self._gains_ready = (message[2], message[3])
            return None
        if kind == "memory":
            _, _, report, recycle = message
            if report is not None:
                self.memory = report
                self.memory_evictions += int(report.get("evicted", 0))
            self._recycle_due = bool(recycle)
            return None
        if kind == "result":
            self.builds = int(message[3])
            self.cache = message[4]
            return WorkerAnswer(result=message[2], builds=self.builds)
        if kind == "stopped":          # time limit / cancel met during an NLP build
            _, _, code, text, builds, self.cache = message
            self.builds = int(builds)
            return WorkerAnswer(error=(Outcome.parse(code), text), builds=self.builds)
        if kind == "invalid":
            _, _, code, _field, text = message
            return WorkerAnswer(error=(Outcome.parse(code), text))
        if kind == "error":
            self._log("error", f"planner error in the solver worker: {message[2]}\n"
                               f"{message[3]}")
            return WorkerAnswer(error=(Outcome.UNKNOWN, f"internal planner error: {message[2]}"))
        return None

    def _recycle(self):
        """Replace a worker that is above its memory budget with its caches empty; it
        has sent its answer and exits by itself (between jobs: nothing is queued in it)."""
        process = self._process
        report = self.memory or {}
        pid = process.pid if process is not None else None
        if process is not None:
            process.join(10.0)
            if process.is_alive():
                process.kill()
                process.join(10.0)
        with self._lock:
            self._discard()
        self.recycles += 1
        mb = 1e6
        self._log("warn", f"solver worker process {pid} recycled (recycle #{self.recycles}): "
                          f"it held {report.get('held_bytes', 0) / mb:.0f} MB above its "
                          f"baseline of {report.get('baseline_bytes', 0) / mb:.0f} MB with "
                          f"its solver cache emptied, more than its budget of "
                          f"{report.get('budget_bytes', 0) / mb:.0f} MB (solver_cache_mb: "
                          f"memory the allocator could not return); starting a fresh one")
        self._restart()

    def memory_status(self) -> dict:
        """The worker's memory: its last report (after its last job), measured now from
        outside (/proc), the budget, the recycles."""
        now = memory_sample(self.pid) if self.alive() else {}
        return memory_status(self.memory, now, self.memory_budget, self.recycles,
                             self.memory_evictions)

    def status(self) -> dict:
        return {"isolation": self.isolation, "start_method": self.start_method,
                "pid": self.pid, "alive": self.alive(), "starts": self.starts,
                "crashes": self.crashes, "kills": self.kills, "last_exit": self.last_exit,
                "last_cancel_iterations": self.last_cancel_iterations,
                "recycles": self.recycles, "cache": self.cache,
                "memory": self.memory_status()}


def memory_status(report: dict | None, now: dict, budget: int | None, recycles: int,
                  evictions: int) -> dict:
    """``~/status``'s ``worker.memory``: what the solving process holds, measured
    (``rss_bytes``, ``held_bytes`` = above ``baseline_bytes``, after its last job;
    ``rss_now_bytes`` / ``pss_now_bytes`` read now), against ``budget_bytes``."""
    report = report or {}
    return {"budget_bytes": budget, "baseline_bytes": report.get("baseline_bytes"),
            "rss_bytes": report.get("rss_bytes"), "held_bytes": report.get("held_bytes"),
            "over_budget": report.get("over_budget"),
            "rss_now_bytes": now.get("rss"), "pss_now_bytes": now.get("pss"),
            "peak_rss_bytes": now.get("peak_rss"),
            "evictions": evictions, "recycles": recycles,
            "allocator": ALLOCATOR, "returns_freed_memory": RETURNS_FREED_MEMORY}


class ThreadSolver:
    """Solves in the calling thread with the node's own :class:`Planner`."""

    isolation = "thread"

    def __init__(self, planner: Planner, memory_budget: int | None = None,
                 log: Callable[[str, str], None] | None = None,
                 job_function: JobFunction = run_job):
        self.planner = planner
        self.job_function = job_function
        self._gains_of: PlanResult | None = None  # the last result whose gains are asked for
        self.starts = self.crashes = self.kills = 0
        # the node's own process: its baseline includes rclpy and the node; a process
        # cannot recycle itself, so above the budget with nothing to drop is only logged
        self.budget = (MemoryBudget(memory_budget, holders=memory_holders(planner))
                       if memory_budget is not None else None)
        planner.solvers.memory_budget = self.budget
        self._log = log or (lambda level, text: None)
        self._over = False

    @property
    def builds(self) -> int:
        return self.planner.solvers.builds

    def start(self):
        pass

    def close(self, timeout: float = 5.0):
        pass

    def solve(self, request: ResolvedRequest, *, gains: bool = False,
              on_progress: Callable[[Progress], None] | None = None,
              should_cancel: Callable[[], bool] = lambda: False) -> WorkerAnswer:
        self._gains_of = None
        try:
            result = self.job_function(self.planner, request, on_progress, should_cancel)
        except InvalidRequestError as exc:
            return WorkerAnswer(error=(Outcome.parse(exc.code), str(exc)))
        finally:
            self._fit()
        if gains:
            self._gains_of = result
        return WorkerAnswer(result=result, builds=self.builds)

    def collect_gains(self) -> tuple[Any, str]:
        """The last plan's TVLQR gains (asked for with ``gains``), computed now, in the
        thread that solved it, once its answer has been passed on."""
        result, self._gains_of = self._gains_of, None
        if result is None:
            return None, "no gains were asked for"
        return plan_gains(self.planner, result)

    def _fit(self):
        if self.budget is None:
            return
        report = self.budget.fit()
        if report.over_budget and not self._over:
            self._log("warn", f"the planner process holds {report.held / 1e6:.0f} MB above "
                              f"its baseline with its solver cache emptied, more than "
                              f"solver_cache_mb ({report.budget / 1e6:.0f} MB); a thread "
                              f"cannot be recycled (solver_isolation: process can)")
        self._over = report.over_budget

    def status(self) -> dict:
        budget = self.budget
        report = budget.last.as_dict() if budget is not None and budget.last else None
        return {"isolation": self.isolation, "pid": os.getpid(), "alive": True,
                "cache": cache_info(self.planner),
                "memory": memory_status(report, memory_sample(),
                                        budget.budget if budget is not None else None, 0,
                                        budget.evictions if budget is not None else 0)}


_MAIN_LOCK = threading.Lock()


@contextlib.contextmanager
def main_module_hidden():
    """Start a process without it re-running the node's ``__main__``.

    spawn and forkserver children import the parent's main module (by name, or by
    running its file) before they run their target; for a script that creates a
    PlannerNode without an ``if __name__ == "__main__"`` guard that would start a
    second node in the worker. The worker needs nothing from ``__main__``, so the
    parent shows it an empty one while the process starts.
    """
    with _MAIN_LOCK:
        real = sys.modules.get("__main__")
        sys.modules["__main__"] = types.ModuleType("__main__")
        try:
            yield
        finally:
            if real is not None:
                sys.modules["__main__"] = real


def _exit_text(code: int | None) -> str:
    if code is None:
        return "exit status unknown"
    if code < 0:
        try:
            return f"killed by signal {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    return f"exit code {code}"
