"""Faults injected into the planner's solves, for the tests of the solver worker.

The planner node solves with a job function (``erm_planner.service.solver_worker.
run_job`` unless it is given another); the tests give it :func:`faulty_job`, which
solves as ``run_job`` does unless the request's id ends in ``#fault=KIND`` (or
``#fault=KIND@ITERATION``), in which case the solve misbehaves as :data:`FAULTS` says.
It is a module-level function so that the worker process can unpickle it by name (the
worker's ``sys.path`` is the test process's, test/ included). Nothing under
erm_planner/ imports this module.
"""

from __future__ import annotations

import ctypes
import dataclasses
import math
import os
import time

from erm_planner.outcome import Outcome
from erm_planner.request import InvalidRequestError
from erm_planner.service.solver_worker import run_job

FAULT_MARKER = "#fault="
FAULTS = {
    "abort": "os.abort() in the solver at its third iteration (SIGABRT)",
    "segfault": "a NULL pointer read in the solver at its third iteration (SIGSEGV)",
    "exit": "os._exit(3) in the solver at its third iteration",
    "exception": "a Python exception raised before the solve",
    "hang": "the solver stops answering (ignores cancels and time limits) at its third "
            "iteration",
    "nan": "a NaN in the NLP's parameters (the solver meets NaN: Invalid_Number_Detected)",
    "nan-result": "a converged solve whose returned trajectory holds a NaN",
}
FAULT_ITERATION = 2          # iteration (0-based progress report) at which faults fire


def fault_of(request_id: str) -> str | None:
    """The fault a request_id asks for (``...#fault=KIND`` or ``...#fault=KIND@ITERATION``),
    or None."""
    if FAULT_MARKER not in request_id:
        return None
    return request_id.rsplit(FAULT_MARKER, 1)[1]


def parse_fault(fault: str) -> tuple[str, int]:
    """``KIND`` or ``KIND@ITERATION`` -> (kind, iteration); ValueError if malformed."""
    kind, _, at = fault.partition("@")
    if kind not in FAULTS:
        raise ValueError(f"unknown fault {kind!r}; expected one of {sorted(FAULTS)}")
    iteration = FAULT_ITERATION
    if at:
        if not at.isdigit():
            raise ValueError(f"fault iteration must be a number, got {at!r}")
        iteration = int(at)
    return kind, iteration


def faulty_job(planner, request, on_progress, should_stop):
    """:func:`~erm_planner.service.solver_worker.run_job` with the fault the request's
    id names, if any (a malformed one is an invalid request naming request_id)."""
    fault = fault_of(request.request_id or "")
    if fault is None:
        return run_job(planner, request, on_progress, should_stop)
    try:
        kind, at = parse_fault(fault)
    except ValueError as exc:
        raise InvalidRequestError(Outcome.INVALID_REQUEST.value, "request_id",
                                  str(exc)) from None
    if kind == "exception":
        raise RuntimeError("injected fault: exception")
    if kind == "nan":
        request = dataclasses.replace(
            request, state_weights=[math.nan] + list(request.state_weights[1:]))
    count = {"n": 0}
    crash = kind in ("abort", "segfault", "exit", "hang")

    def progress(p):
        if crash and count["n"] == at:
            _fire(kind)
        count["n"] += 1
        if on_progress is not None:
            on_progress(p)

    result = run_job(planner, request, progress, should_stop)
    if kind == "nan-result" and result.q is not None and result.q.size:
        result.q = result.q.copy()
        result.q[result.q.shape[0] // 2, 0] = math.nan
    return result


def _fire(fault: str):
    if fault == "abort":
        os.abort()
    if fault == "segfault":
        ctypes.string_at(0)
    if fault == "exit":
        os._exit(3)
    if fault == "hang":
        while True:              # deaf to the cancel Event and to the deadline
            time.sleep(3600)
