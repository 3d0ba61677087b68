"""CasADi + IPOPT: one solve, and built solvers cached by shape and options.

The options a solver is built with are a stage's, layered once by the solve plan
(erm_planner.solve_plan.layered_options): IPOPT options (without the ``ipopt.`` prefix)
and a few CasADi ``nlpsol`` options (keys that CasADi knows: ``print_time``, ...), which
are told apart here (``_casadi_options``).
"""

from __future__ import annotations

import math
import threading
import time
from collections import OrderedDict
from dataclasses import dataclass, field
from collections.abc import Callable

import casadi as ca
import numpy as np

from ..memory import MemoryBudget, register_holder, release_free_memory, resident_bytes
from ..outcome import IPOPT_STATUS_OUTCOMES, Outcome
from .transcription import Transcription

_CASADI_OPTIONS = {"print_time", "expand", "record_time", "error_on_fail", "bound_consistency",
                   "calc_lam_p", "calc_lam_x", "calc_f", "calc_g", "jit", "jit_options",
                   "compiler", "verbose"}


def _casadi_options(options: dict) -> dict:
    ipopt: dict = {}
    out: dict = {"print_time": False, "ipopt": ipopt}
    for key, value in options.items():
        if key in _CASADI_OPTIONS:
            out[key] = value
        else:
            ipopt[key] = value
    return out


@dataclass
class IterationInfo:
    """One solver iteration, as reported to a progress listener."""

    iteration: int
    objective: float
    primal_infeasibility: float
    dual_infeasibility: float
    elapsed_time: float


class _IterationCallback(ca.Callback):
    """Forwards IPOPT iterations to the solve in progress; a True 'stop' ends the solve."""

    def __init__(self, name: str, nx: int, ng: int, np_: int):
        ca.Callback.__init__(self)
        self._nx, self._ng, self._np = nx, ng, np_
        self.handler: Callable[[dict], bool] | None = None
        self.construct(name, {})

    def get_n_in(self):
        return ca.nlpsol_n_out()

    def get_n_out(self):
        return 1

    def get_name_in(self, i):
        return ca.nlpsol_out(i)

    def get_name_out(self, i):
        return "ret"

    def get_sparsity_in(self, i):
        name = ca.nlpsol_out(i)
        sizes = {"x": self._nx, "lam_x": self._nx, "g": self._ng, "lam_g": self._ng,
                 "f": 1, "lam_p": self._np}
        return ca.Sparsity.dense(sizes[name], 1)

    def eval(self, arg):
        handler = self.handler
        if handler is None:
            return [0]
        values = {ca.nlpsol_out(i): arg[i] for i in range(self.get_n_in())}
        return [1 if handler(values) else 0]


@dataclass
class SolveOutcome:
    """One IPOPT run: the point it ended at, its multipliers, and how it ended."""

    w: np.ndarray
    lam_g: np.ndarray
    lam_x: np.ndarray
    outcome: Outcome
    solver_status: str       # IPOPT's own return status
    iterations: int
    solve_time: float
    objective: float
    message: str = ""


@dataclass
class CachedSolver:
    transcription: Transcription
    solver: ca.Function
    callback: _IterationCallback
    build_time: float
    lock: threading.Lock = field(default_factory=threading.Lock)
    size_bytes: int = 0          # memory it holds (SolverCache: measured, see there)
    estimated_bytes: int = 0

    def solve(self, w0, p, lbx, ubx, *,
              on_iteration: Callable[[IterationInfo], None] | None = None,
              should_stop: Callable[[], bool] | None = None,
              deadline: float | None = None,
              lam_g0: np.ndarray | None = None,
              lam_x0: np.ndarray | None = None) -> SolveOutcome:
        """Run IPOPT once. ``deadline`` is a time.monotonic() value; past it the solve
        stops with outcome 'timeout'. ``should_stop`` returning True gives 'canceled'.
        ``lam_g0``/``lam_x0``: initial multipliers (used by IPOPT with
        ``warm_start_init_point: yes``)."""
        tr = self.transcription
        start = time.monotonic()
        stop_reason: dict[str, Outcome | None] = {"why": None}
        iteration = {"n": 0}

        def handler(values) -> bool:
            if on_iteration is not None:
                x = np.asarray(values["x"]).ravel()
                gval = np.asarray(values["g"]).ravel()
                primal = float(np.max(np.concatenate([[0.0], tr.lbg - gval, gval - tr.ubg]),
                                   initial=0.0))
                lam_g = np.asarray(values["lam_g"]).ravel()
                lam_x = np.asarray(values["lam_x"]).ravel()
                grad = np.asarray(tr.lagrangian_gradient(x, p, lam_g)).ravel() + lam_x
                objective = float(np.asarray(values["f"]).item())
                on_iteration(IterationInfo(iteration["n"], objective, primal,
                                           float(np.max(np.abs(grad), initial=0.0)),
                                           time.monotonic() - start))
            iteration["n"] += 1
            if should_stop is not None and should_stop():
                stop_reason["why"] = Outcome.CANCELED
                return True
            if deadline is not None and time.monotonic() > deadline:
                stop_reason["why"] = Outcome.TIMEOUT
                return True
            return False

        with self.lock:
            self.callback.handler = handler
            try:
                args = dict(x0=w0, p=p, lbx=lbx, ubx=ubx, lbg=tr.lbg, ubg=tr.ubg)
                if lam_g0 is not None:
                    args["lam_g0"] = lam_g0
                if lam_x0 is not None:
                    args["lam_x0"] = lam_x0
                sol = self.solver(**args)
            finally:
                self.callback.handler = None
            stats = self.solver.stats()
        elapsed = time.monotonic() - start
        status = str(stats.get("return_status", "unknown"))
        outcome = IPOPT_STATUS_OUTCOMES.get(status, Outcome.SOLVER_FAILED)
        if status == "User_Requested_Stop" and stop_reason["why"] is not None:
            outcome = stop_reason["why"]
        w = np.asarray(sol["x"]).ravel()
        objective = float(np.asarray(sol["f"]).item())
        message = ""
        if outcome is Outcome.SUCCESS and not (np.all(np.isfinite(w)) and math.isfinite(objective)):
            outcome, message = Outcome.NUMERICAL_ERROR, "solution contains NaN or infinity"
        return SolveOutcome(w=w, lam_g=np.asarray(sol["lam_g"]).ravel(),
                            lam_x=np.asarray(sol["lam_x"]).ravel(), outcome=outcome,
                            solver_status=status, iterations=int(stats.get("iter_count", 0)),
                            solve_time=elapsed, objective=objective, message=message)


# Size of a built solver, estimated before it is built from the Jacobian's nonzeros:
# the expression graphs of the NLP, its Jacobian and its Lagrangian Hessian that nlpsol
# builds grow with them. Calibrated against the RSS growth measured around builds here
# (casadi 3.8.2, fresh process each; MB): block reference 21/101/301 knots 6.9/11.4/21.7
# (680/3400/10200 nonzeros), cart reference 21/101 15.6/54.1 (1620/8100), hopper
# reference 11/31/61 16.2/36.6/67.1 (1930/5790/11580): about 1.5 (block) to 6 (cart,
# hopper) KB per nonzero above a few MB. The estimate takes the upper figure (it decides
# whether a shape fits the budget at all, so it errs high); once built, an entry's size
# is the RSS growth measured around its build (what the process really holds), floored
# at a quarter of the estimate (after an eviction the allocator reuses freed pages, and
# the measured growth can be near zero for a solver that does hold memory; freed memory
# is handed back to the system before each build, which narrows that). These sizes are
# the cache's own count; the budget that holds for the process is kept on its measured
# memory (SolverCache.memory_budget, erm_planner.memory).
BYTES_PER_JACOBIAN_NONZERO = 6000
BYTES_PER_SOLVER_BASE = 2_000_000


def jacobian_nonzeros(tr: Transcription) -> int:
    return int(ca.jacobian_sparsity(tr.nlp["g"], tr.nlp["x"]).nnz())


_NONZERO_RATES: dict = {}


def estimated_solver_bytes(knots: int, build_small: Callable[[int], Transcription],
                           key=None) -> int:
    """The estimated memory of a solver of ``knots`` knots, before it is built (see
    BYTES_PER_JACOBIAN_NONZERO): the Jacobian's nonzeros grow linearly with the knots,
    so they are counted on the same problem built with 3 and 4 knots (a few ms) and
    extrapolated. ``key`` (the shape without its knots) caches the two counts."""
    rates = _NONZERO_RATES.get(key) if key is not None else None
    if rates is None:
        n3, n4 = jacobian_nonzeros(build_small(3)), jacobian_nonzeros(build_small(4))
        rates = (n3, n4 - n3)
        if key is not None:
            _NONZERO_RATES[key] = rates
    nnz = rates[0] + rates[1] * (knots - 3)
    return int(BYTES_PER_SOLVER_BASE + BYTES_PER_JACOBIAN_NONZERO * nnz)


class SolverTooLarge(ValueError):
    """A problem shape whose solver alone would exceed the cache's memory budget."""

    def __init__(self, estimate: int, budget: int):
        self.estimate, self.budget = estimate, budget
        super().__init__(f"this problem shape needs about {estimate / 1e6:.0f} MB of solver "
                         f"memory (estimated from its size), more than the solver cache's "
                         f"budget of {budget / 1e6:.0f} MB (solver_cache_mb); use fewer knots")


class SolverCache:
    """Built solvers keyed by problem shape and options; thread-safe.

    Holds at most ``max_size`` solvers and, when ``max_bytes`` is set, at most that
    many bytes of them by its own count (each entry's size: see
    BYTES_PER_JACOBIAN_NONZERO), dropping the least recently used beyond either. A
    shape whose estimate alone exceeds ``max_bytes`` raises :class:`SolverTooLarge`
    before it is built.

    Its own count is not what the process holds (see BYTES_PER_JACOBIAN_NONZERO). With
    a ``memory_budget`` (:class:`erm_planner.memory.MemoryBudget`, the process's
    measured memory above its baseline) a build first drops least recently used
    entries until the measured memory plus the new solver's estimate fits; after each
    job the service calls ``memory_budget.fit()``, which drops more if the process is
    still above it. The cache is a :class:`~erm_planner.memory.MemoryHolder`
    registered with :func:`erm_planner.memory.register_holder`.
    """

    memory_name = "solver_cache"

    def __init__(self, max_size: int = 32, max_bytes: int | None = None,
                 memory_budget: MemoryBudget | None = None):
        self._solvers: OrderedDict = OrderedDict()
        self._sizes: dict = {}
        self._lock = threading.Lock()
        self.max_size = max_size
        self.max_bytes = max_bytes
        self.memory_budget = memory_budget
        self.builds = 0
        self.evictions = 0
        self.building = 0          # builds in progress (no iteration callback runs then)
        register_holder(self)

    @property
    def total_bytes(self) -> int:
        return sum(self._sizes.values())

    # -- MemoryHolder
    def held_bytes(self) -> int:
        return self.total_bytes

    def entry_count(self) -> int:
        return len(self._solvers)

    def in_use(self) -> bool:
        """A build in progress (it holds the cache)."""
        return self.building > 0

    def release_one(self) -> bool:
        """Drop the least recently used solver; False when there is none, or when the
        cache is busy (a build in progress holds it)."""
        if not self._lock.acquire(blocking=False):
            return False
        try:
            if not self._solvers:
                return False
            self._drop_oldest()
            return True
        finally:
            self._lock.release()

    def clear(self) -> int:
        """Drop every solver (waits for a build in progress); how many were dropped."""
        with self._lock:
            n = len(self._solvers)
            while self._solvers:
                self._drop_oldest()
            return n

    def _drop_oldest(self):
        key, _ = self._solvers.popitem(last=False)
        self._sizes.pop(key, None)
        self.evictions += 1

    def _evict(self, room: int = 0):
        """Drop least recently used entries until ``room`` more bytes fit (lock held)."""
        while self._solvers and (
                len(self._solvers) > self.max_size
                or (self.max_bytes is not None
                    and self.total_bytes + room > self.max_bytes)):
            self._drop_oldest()

    def _reserve(self, expected: int) -> None:
        """Room for a solver of ``expected`` bytes under the budget (lock held): evict
        least recently used entries, or SolverTooLarge if it alone exceeds the budget;
        with a memory budget, also until the measured memory leaves room for it."""
        if self.max_bytes is not None:
            if expected > self.max_bytes:
                raise SolverTooLarge(expected, self.max_bytes)
            self._evict(room=expected)
        budget = self.memory_budget
        if budget is not None:
            while self._solvers and not budget.fits_with(expected):
                self._drop_oldest()

    def get(self, key, build_transcription: Callable[[], Transcription],
            options: dict, estimate: Callable[[], int] | None = None) -> CachedSolver:
        """The solver of ``key`` (and ``options``), built if it is not cached.
        ``estimate``: its size in bytes before it is built (estimated_solver_bytes);
        without one the budget is checked once the transcription is built."""
        full_key = (key, tuple(sorted((k, repr(v)) for k, v in options.items())))
        with self._lock:
            cached = self._solvers.get(full_key)
            if cached is not None:
                self._solvers.move_to_end(full_key)
                return cached
            self.building += 1
            try:
                start = time.monotonic()
                expected = estimate() if estimate is not None else None
                if expected is not None:
                    self._reserve(expected)
                release_free_memory()     # so that the growth below is what it takes
                before = resident_bytes()
                tr = build_transcription()
                if expected is None:
                    expected = int(BYTES_PER_SOLVER_BASE
                                   + BYTES_PER_JACOBIAN_NONZERO * jacobian_nonzeros(tr))
                    self._reserve(expected)
                nx, ng, np_ = tr.nlp["x"].shape[0], tr.nlp["g"].shape[0], tr.nlp["p"].shape[0]
                callback = _IterationCallback(f"iter_cb_{self.builds}", nx, ng, np_)
                opts = _casadi_options(options)
                opts["iteration_callback"] = callback
                if tr.hess_lag is not None:
                    opts["hess_lag"] = tr.hess_lag
                solver = ca.nlpsol("erm_nlp", "ipopt", tr.nlp, opts)
                cached = CachedSolver(tr, solver, callback, time.monotonic() - start)
                cached.size_bytes = max(resident_bytes() - before, expected // 4)
                cached.estimated_bytes = expected
            finally:
                self.building -= 1
            self._solvers[full_key] = cached
            self._sizes[full_key] = cached.size_bytes
            self.builds += 1
            self._evict()
            if full_key not in self._solvers:        # alone larger than the budget
                self._solvers[full_key] = cached
                self._sizes[full_key] = cached.size_bytes
            return cached

    def __len__(self) -> int:
        return len(self._solvers)
