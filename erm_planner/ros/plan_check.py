"""The simulator's checks of a plan it is sent: one it cannot trust is refused, with a report.

A PlannedTrajectory is replayed step by step at its own time points, so a plan whose
time array is not finite, not increasing, far finer or far longer than any plan the
planner makes would cost the simulator without bound (a first interval of 1e-5 s, a
300 s horizon) or leave a torn recording (``time[-1] = inf``). :func:`check_plan`
refuses such a plan before anything is simulated or written, with the reason; the
limits are the planner's own (``erm_planner.request``: MAX_KNOTS, MAX_DURATION).
"""

from __future__ import annotations

import math

import numpy as np

from ..request import MAX_DURATION, MAX_KNOTS
from .conversions import MAX_ID_CHARS, trajectory_arrays, trajectory_layout

STEP_TOLERANCE = 1e-6       # relative: the planner's knots are equally spaced


class PlanRefused(ValueError):
    """A plan the simulator does not replay; the message says why."""


def check_plan(msg, nq: int, nu: int, nc: int) -> None:
    """Raise :class:`PlanRefused` unless ``msg`` is a plan the planner could have made
    for a robot with ``nq`` coordinates, ``nu`` inputs and ``nc`` contacts: at most
    MAX_ID_CHARS of request_id; 2..MAX_KNOTS knots; the model's dimensions; array sizes
    that fit them (:func:`~.conversions.trajectory_arrays`' check, so the replay reads
    what is checked here); finite values; time finite, strictly increasing, equally
    spaced (the planner's h = duration / (knots - 1)), starting at 0 and at most
    MAX_DURATION long."""
    if len(msg.request_id) > MAX_ID_CHARS:
        raise PlanRefused(f"request_id: {len(msg.request_id)} characters, more than "
                          f"{MAX_ID_CHARS}")
    n = int(msg.num_knots)
    if not 2 <= n <= MAX_KNOTS:
        raise PlanRefused(f"num_knots: must be between 2 and {MAX_KNOTS}, got {n}")
    for name, got, want in (("nq", msg.nq, nq), ("nu", msg.nu, nu), ("nc", msg.nc, nc)):
        if int(got) != want:
            raise PlanRefused(f"{name}: the model {msg.request.model!r} has {want}, "
                              f"the plan says {int(got)}")
    try:            # the sizes of conversions.trajectory_layout, as the replay reads them
        arrays = trajectory_arrays(msg)
    except ValueError as exc:
        raise PlanRefused(str(exc)) from None
    if not all(np.all(np.isfinite(a)) for a in arrays.values()):
        # name the first value as the message holds it (lambda_tangent interleaved)
        for name in trajectory_layout(msg):
            arr = np.asarray(getattr(msg, name), dtype=float)
            if not np.all(np.isfinite(arr)):
                bad = int(np.flatnonzero(~np.isfinite(arr))[0])
                raise PlanRefused(f"{name}[{bad}] is {arr[bad]!r}: a plan must be finite")
    time = arrays["time"]
    steps = np.diff(time)
    if abs(time[0]) > 1e-9:
        raise PlanRefused(f"time[0]: must be 0, got {time[0]!r}")
    if np.any(steps <= 0):
        k = int(np.flatnonzero(steps <= 0)[0])
        raise PlanRefused(f"time: must be strictly increasing, time[{k + 1}] = "
                          f"{time[k + 1]!r} after time[{k}] = {time[k]!r}")
    horizon = float(time[-1])
    if horizon > MAX_DURATION:
        raise PlanRefused(f"time: the horizon {horizon:g} s is longer than the planner's "
                          f"limit of {MAX_DURATION:g} s")
    h = horizon / (n - 1)
    worst = float(np.max(np.abs(steps - h)))
    if worst > STEP_TOLERANCE * h:
        k = int(np.argmax(np.abs(steps - h)))
        raise PlanRefused(f"time: steps must be equal (h = duration / (knots - 1) = {h:g} s), "
                          f"step {k} is {steps[k]:g} s")
    duration = float(msg.request.duration)
    if duration > 0 and not math.isclose(horizon, duration, rel_tol=1e-6, abs_tol=1e-9):
        raise PlanRefused(f"time: the horizon {horizon:g} s is not the request's duration "
                          f"{duration:g} s")
