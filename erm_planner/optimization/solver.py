"""CasADi + IPOPT: the solver options in one place, built solvers cached by shape.

``DEFAULT_SOLVER_OPTIONS`` are IPOPT options (without the ``ipopt.`` prefix) and
a few CasADi ``nlpsol`` options (keys that CasADi knows: ``print_time``, ...).
A scenario's ``solver:`` block and a request's overrides are merged on top.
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

from ..outcome import IPOPT_STATUS_OUTCOMES, Outcome
from .transcription import Transcription

DEFAULT_SOLVER_OPTIONS = {
    "linear_solver": "mumps",
    "hessian_approximation": "exact",
    "tol": 1e-8,
    "constr_viol_tol": 1e-8,
    "acceptable_iter": 0,          # never stop at the "acceptable" level: converge or fail
    "max_iter": 5000,
    "mu_strategy": "adaptive",     # needed by the relaxation schedules (see notes)
    "print_level": 0,
    "sb": "yes",
}

_CASADI_OPTIONS = {"print_time", "expand", "record_time", "error_on_fail", "bound_consistency",
                   "calc_lam_p", "calc_lam_x", "calc_f", "calc_g", "jit", "jit_options",
                   "compiler", "verbose"}

def merge_solver_options(*layers: dict | None) -> dict:
    options = dict(DEFAULT_SOLVER_OPTIONS)
    for layer in layers:
        for key, value in (layer or {}).items():
            key = key[len("ipopt."):] if key.startswith("ipopt.") else key
            options[key] = value
    return options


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


class SolverCache:
    """Built solvers keyed by problem shape and options; thread-safe.

    Holds at most ``max_size`` solvers and drops the least recently used beyond
    that, so a client cycling through many shapes cannot grow memory without bound.
    """

    def __init__(self, max_size: int = 32):
        self._solvers: OrderedDict = OrderedDict()
        self._lock = threading.Lock()
        self.max_size = max_size
        self.builds = 0

    def get(self, key, build_transcription: Callable[[], Transcription],
            options: dict) -> CachedSolver:
        full_key = (key, tuple(sorted((k, repr(v)) for k, v in options.items())))
        with self._lock:
            cached = self._solvers.get(full_key)
            if cached is not None:
                self._solvers.move_to_end(full_key)
                return cached
            start = time.monotonic()
            tr = build_transcription()
            nx, ng, np_ = tr.nlp["x"].shape[0], tr.nlp["g"].shape[0], tr.nlp["p"].shape[0]
            callback = _IterationCallback(f"iter_cb_{self.builds}", nx, ng, np_)
            opts = _casadi_options(options)
            opts["iteration_callback"] = callback
            if tr.hess_lag is not None:
                opts["hess_lag"] = tr.hess_lag
            solver = ca.nlpsol("erm_nlp", "ipopt", tr.nlp, opts)
            cached = CachedSolver(tr, solver, callback, time.monotonic() - start)
            self._solvers[full_key] = cached
            self.builds += 1
            while len(self._solvers) > self.max_size:
                self._solvers.popitem(last=False)
            return cached

    def __len__(self) -> int:
        return len(self._solvers)
