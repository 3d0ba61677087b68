"""Receding-horizon closed loop (MPC): re-solve the plan's problem from the simulated state.

At knots k = 0, K, 2K, ... (K = ``replan_every``) the planner solves the plan's own
contact-implicit problem (its request: model, method, contact handling, terrain model,
sigmas, beta, weights, actuator limits) over the remaining horizon, from the simulated
state (q, v) at knot k to the plan's goal at the plan's final time (N - k knots, the
plan's step), started from the previous solution shifted to knot k with its first
state replaced by the simulated one (at k = 0: from the plan itself), through the
planner's start from a stored plan (``Planner.plan(start_plan=...)``: mapped onto the
re-solve's request and solved through the stages such a start needs, as a plan library
start is). The solution's controls are applied, held per knot, until the next re-solve.
The controller models the terrain as the plan does (``terrain="plan"``, the default: it
does not know the true one): it only sees the state the true terrain produced, as a robot
would. With ``terrain="contacts"`` a robot standing on the ground knows where the ground is
under its feet: before each re-solve, each contact the simulator reports in contact (a
normal force above CONTACT_FORCE) in the step before and the one before that (a landed
contact: a touchdown step's contact may still be closing its gap, the contact model's
first-order prediction of it) measures the ground's height there
(its height, from the robot's contact kinematics at the simulated q, above the plan's
terrain mean at its position), and the controller's terrain is the plan's moved along the
vertical axis by the lowest of these offsets (:func:`ground_offset`), so that no contact
starts inside it: a flat terrain's ``height_mean``, or a terrain profile's height means,
shifted, the sigmas kept. The goal moves with the ground: the coordinate that moves the
whole robot straight up (a floating base's height, :func:`.start.vertical_coordinate`) of the goal
(and of a window's goal) is shifted by the same offset (a robot without one keeps its
goal). Without a landed contact (in the air, at touchdown, or before the first steps) the
belief stays as it was.

Each distinct number of knots is a new NLP (one build per re-solve, cached by the
planner), so a re-solve every knot of a 101-knot plan builds 100 solvers; the default
``replan_every`` = 10 builds 10. Between re-solves the latest solution's controls are
applied open loop (``between="open-loop"``, the default) or tracked by that solution's
own TVLQR (``between="tvlqr"``, :func:`.tracking.tvlqr`, following the reported contact
state). A re-solve that does not converge is counted in ``failures``; until the next
re-solve the previous solution's controls are kept (``fallback="hold"``, the default)
or the robot is tracked back to the plan by the plan's TVLQR (``fallback="tvlqr"``).

Fixed window (``window=H``; None, the default, is the shrinking horizon above): each
re-solve plans H knots (fewer only where fewer remain), over (H - 1) h, from the
simulated state at knot k to the plan's own state at knot k + H - 1 as the window's goal
(the plan's goal once the window reaches it), with the plan's request otherwise. The
window's goal is the request's goal: a fixed terminal state (the transcription's bounds
pin the last knot to it) and the target of the running cost. Where the simulated state
cannot reach it within the window (or the actuator limits), IPOPT ends without a
converged solution: the re-solve is counted in ``failures`` with its status and the
fallback applies; it is never recorded as a success. Windows of one length are one NLP
shape, so the planner's solver cache builds one solver for all of them (and one more for
each shorter window at the plan's end). Each window starts from the previous solution
shifted to its knot, continued beyond that solution's end by the plan itself (the
solution's last state is the plan's state there, the window's goal), so the applied
solution always reaches the plan's end. A window's solution covers H - 1 intervals, so
``replan_every`` is at most ``window - 1``; the first re-solve, at knot 0, is solved as
well (the plan's first H knots are not the window's optimum: the running cost's target
is the window's goal).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .start import ground_height, vertical_coordinate
from .terrain import Terrain


REPLAN_EVERY = 10
STARTS = ("shifted", "cold")
FALLBACKS = ("tvlqr", "hold")
BETWEEN = ("tvlqr", "open-loop")
TERRAINS = ("plan", "contacts")
# a contact is in contact (a measurement of the ground's height) when its normal force in
# the step before exceeds this (N): above the contact solution's round-off, far below any
# share of a robot's weight
CONTACT_FORCE = 1e-6
# the last re-solve is at a knot with at least this many knots left (the planner's
# minimum is 2)
MIN_KNOTS = 3


@dataclass
class SolveRecord:
    """One re-solve: the knot it started from, its outcome, iterations and time, and its
    real-time factor: solve time over the duration of the motion it plans (below 1, the
    re-solve is faster than the motion it plans)."""

    knot: int
    status: str
    iterations: int
    solve_time: float
    horizon: float = 0.0
    start: str = ""
    # the controller's terrain: its height offset from the plan's (m; 0 with terrain="plan")
    terrain_offset: float = 0.0
    # why a re-solve failed or was refused (the planner's message), empty on success
    message: str = ""

    @property
    def real_time_factor(self) -> float:
        return self.solve_time / self.horizon if self.horizon > 0 else float("inf")


@dataclass
class RecedingHorizon:
    """The MPC of one plan, for one replay (it keeps the latest solution as its state).

    ``control(k, t, q, v)`` is the simulator's controller callback (see
    :meth:`.simulator.Simulator.simulate`).
    """

    plan: Any                 # a PlanResult
    planner: Any = None       # a Planner (default: this process's)
    # knots between re-solves; None: REPLAN_EVERY, at most window - 1 (default_replan_every)
    replan_every: int | None = None
    solves: list = field(default_factory=list)
    # after a failed re-solve: "tvlqr" (track the plan) or "hold" (the last controls)
    fallback: str = "hold"
    # between re-solves: "tvlqr" (track the latest solution) or "open-loop" (its controls)
    between: str = "open-loop"
    # where each re-solve starts: "shifted" (the previous solution shifted to its knot)
    # or "cold" (the scenario's initial guess, the whole chain: what the shift saves)
    start: str = "shifted"
    # knots of every re-solve (fewer only where fewer remain); None: the plan's whole
    # remaining horizon (a shrinking horizon)
    window: int | None = None
    # the terrain each re-solve plans on: "plan" (the plan's terrain model) or "contacts"
    # (the plan's moved to the ground height the feet in contact measure)
    terrain: str = "plan"

    def __post_init__(self):
        self._every, self.window = checked_settings(self.replan_every, self.window)
        self.replan_every = self._every
        if self.fallback not in FALLBACKS:
            raise ValueError(f"fallback: expected one of {FALLBACKS}, got {self.fallback!r}")
        if self.between not in BETWEEN:
            raise ValueError(f"between: expected one of {BETWEEN}, got {self.between!r}")
        if self.start not in STARTS:
            raise ValueError(f"start: expected one of {STARTS}, got {self.start!r}")
        if self.terrain not in TERRAINS:
            raise ValueError(f"terrain: expected one of {TERRAINS}, got {self.terrain!r}")
        self._gains = None                    # the plan's TVLQR, built on the first failure
        self._failed = False                  # the latest re-solve failed
        self._tracker = None                  # the TVLQR of the latest solution
        if self.planner is None:
            from ..planner import default_planner
            self.planner = default_planner()
        plan = self.plan
        self._time = np.asarray(plan.time, dtype=float)
        self._h = float(self._time[1] - self._time[0])
        self._blocks = _plan_blocks(plan)     # the solution whose controls are applied
        self._solution = plan                 # that solution as a PlanResult
        self._start = 0                       # its first knot
        self._next = 0                        # the knot of the next re-solve
        from .tracking import control_limits
        self._lower, self._upper = control_limits(plan)
        self._offset = 0.0                    # the believed terrain's height over the plan's
        self._model = None                    # the robot's model (terrain="contacts")
        self._vertical: int | None = None     # its vertical base coordinate, if any
        self._touching = None                 # the contacts in contact in the step before
        if self.terrain == "contacts":
            from ..robots import get_robot
            self._model = get_robot(plan.request.model).model()
            self._vertical = vertical_coordinate(self._model, plan.q[-1])

    @property
    def failures(self) -> int:
        return sum(1 for s in self.solves if s.status != "success")

    def control(self, k: int, t: float, q, v, contact=None) -> np.ndarray:
        """The controller callback; ``contact`` (the simulator's ContactReport of the step
        before, None at the first step) is the terrain measurement with
        terrain="contacts" (each re-solve finds the contact modes from the simulated
        state itself)."""
        N = self._time.size
        k = int(k)
        landed = None
        if self.terrain == "contacts":
            # in contact in the step before and the one before that
            touching = in_contact(contact)
            if touching is not None and self._touching is not None:
                landed = touching & self._touching
            self._touching = touching
        if k >= self._next and N - k >= MIN_KNOTS:
            if self.terrain == "contacts":
                measured = ground_offset(self._model, self.plan.request, q, landed)
                if measured is not None:
                    self._offset = measured
            self._resolve(k, np.concatenate([np.asarray(q, float), np.asarray(v, float)]))
            self._next = k + self._every
        if self._failed and self.fallback == "tvlqr":
            if self._gains is None:
                from .tracking import tvlqr
                self._gains = tvlqr(self.plan)
            return self._gains.control(k, t, q, v, contact)
        if self._tracker is not None:
            # the solution's knots and times start at its first knot
            t0 = float(self._time[self._start])
            shifted = None if contact is None else type(contact)(
                contact.interval - self._start, contact.normal_force)
            return self._tracker.control(k - self._start, t - t0, q, v, shifted)
        u = self._blocks["u"]
        j = min(max(k - self._start, 0), u.shape[1] - 1)
        return np.clip(u[:, j], self._lower, self._upper)

    def _resolve(self, k: int, state: np.ndarray) -> None:
        from ..library import shifted_plan
        from ..planner import PlanRequest
        from ..request import InvalidRequestError

        req = self.plan.request
        N = self._time.size
        offset = k - self._start
        guess = {name: np.array(block[:, offset:], dtype=float)
                 for name, block in self._blocks.items()}
        knots = N - k if self.window is None else min(self.window, N - k)
        horizon = (knots - 1) * self._h
        # the window's goal: the plan's own state at its last knot (the plan's goal
        # where the window reaches the plan's end)
        goal = np.asarray(req.goal_state, dtype=float) if k + knots == N else \
            np.concatenate([self.plan.q[k + knots - 1], self.plan.v[k + knots - 1]])
        ground = self._offset
        terrain_profile = req.terrain_profile
        if ground != 0.0:
            # the controller's terrain and the goal moved to the measured ground
            goal = np.array(goal, dtype=float)
            if self._vertical is not None:
                goal[self._vertical] += ground
            if terrain_profile is not None:
                terrain_profile = dict(terrain_profile, height_mean=[
                    float(z) + ground for z in terrain_profile["height_mean"]])
        request = PlanRequest(
            model=req.model, method=req.method, contact_handling=req.contact_handling,
            friction_mean=req.friction_mean, friction_sigma=req.friction_sigma,
            height_mean=req.height_mean + ground, height_sigma=req.height_sigma,
            erm_weight=req.erm_weight, initial_state=[float(x) for x in state],
            goal_state=[float(x) for x in goal], duration=horizon, knots=knots,
            worst_case_frictions=list(req.worst_case_frictions),
            control_limits=list(req.control_limits) or None, formulation=req.formulation,
            hessian=req.hessian, height_distribution=req.height_distribution,
            friction_distribution=req.friction_distribution,
            terrain_profile=terrain_profile, request_id=f"{req.request_id}-mpc{k}",
            start="cold" if self.start == "cold" else None)
        first = np.concatenate([np.asarray(self._solution.q[offset], dtype=float),
                                np.asarray(self._solution.v[offset], dtype=float)])
        if self.start == "shifted" and self.window is None and offset == 0 and \
                ground == 0.0 and np.allclose(state, first, rtol=0.0, atol=1e-9):
            # the state is the solution's own start: the re-solve's problem is the one
            # that solution solved (the controller's terrain model is the plan's), so it
            # is its answer already
            self.solves.append(SolveRecord(k, "success", 0, 0.0, horizon, "plan", ground))
            return
        try:
            if self.start == "cold":
                result = self.planner.plan(request)
            else:
                result = self.planner.plan(request, start_plan=_first_knots(
                    shifted_plan(self._solution, offset, state), knots))
        except InvalidRequestError as exc:
            # the simulated state is not a start the planner accepts (a contact deeper in
            # the terrain the controller believes in than its tolerance): a failed
            # re-solve, the previous controls kept
            self.solves.append(SolveRecord(k, exc.code.value, 0, 0.0, horizon, "", ground,
                                           str(exc)))
            self._failed, self._tracker = True, None
            guess["x"][:, 0] = state
            self._blocks = guess
            self._solution = shifted_plan(self._solution, offset, state)
            self._start = k
            return
        self.solves.append(SolveRecord(k, str(getattr(result.status, "value", result.status)),
                                       int(sum(s.iterations for s in result.stages)),
                                       float(result.solve_time), horizon,
                                       result.start.source, ground,
                                       "" if result.success else result.message))
        self._failed = not result.success
        self._tracker = None
        if result.success:
            # a window's solution continued by the plan to the plan's end
            self._solution = result if k + knots == N else \
                _continued(result, self.plan, k + knots)
            self._blocks = _plan_blocks(self._solution)
            self._start = k
            if self.between == "tvlqr":
                from .tracking import tvlqr
                self._tracker = tvlqr(result, limits=(self._lower, self._upper))
        else:
            # keep the previous solution's controls from here on
            guess["x"][:, 0] = state
            self._blocks = guess
            self._solution = shifted_plan(self._solution, offset, state)
            self._start = k

    def summary(self) -> dict:
        """What a replay records of its MPC: re-solves, failures, iterations, time."""
        return {"replan_every": self._every, "window": self.window, "terrain": self.terrain,
                "solves": len(self.solves),
                "fallback": self.fallback, "between": self.between,
                "failures": self.failures,
                "iterations": int(sum(s.iterations for s in self.solves)),
                "solve_time": float(sum(s.solve_time for s in self.solves)),
                "per_solve": [{"knot": s.knot, "status": s.status,
                               "iterations": s.iterations, "solve_time": s.solve_time,
                               "real_time_factor": s.real_time_factor,
                               "terrain_offset": s.terrain_offset,
                               "message": s.message}
                              for s in self.solves]}


def in_contact(contact) -> np.ndarray | None:
    """The contacts in contact in a ContactReport (normal force above CONTACT_FORCE), as a
    mask; None without a report."""
    if contact is None:
        return None
    return np.asarray(contact.normal_force, dtype=float).reshape(-1) > CONTACT_FORCE


def ground_offset(model, request, q, touching) -> float | None:
    """The ground's height under the contacts ``touching`` (a mask, or None) at ``q`` above
    the terrain of ``request`` (a ResolvedRequest: flat at ``height_mean``, or its
    profile's height means), along the vertical axis (the last row of the model's contact
    positions; the profile's along the first): the lowest over those contacts, so none
    lies inside the terrain moved by it; None without one."""
    if touching is None or not np.any(touching):
        return None
    touching = np.asarray(touching, dtype=bool)
    positions = np.asarray(model.contact_positions(np.asarray(q, dtype=float)), dtype=float)
    positions = positions.reshape(-1, model.nc)
    along, height = positions[0], positions[-1]
    believed = Terrain(height=float(request.height_mean), profile=request.profile)
    return float(np.min((height - ground_height(believed, along))[touching]))


def _plan_blocks(plan) -> dict[str, np.ndarray]:
    """A plan's trajectories as the planner's variable blocks (PlanResult.iterate: x as
    (2 nq, N), the per-interval blocks as (rows, N - 1))."""
    n_int = len(plan.time) - 1
    return {name: np.asarray(block if name == "x" else block[:, :n_int], dtype=float)
            for name, block in plan.iterate().blocks.items()}


def horizon_for(plan, controller, replan_every: int | None = None):
    """The RecedingHorizon a replay's ``controller`` asks for: itself, ``"mpc"`` (one
    re-solving every ``replan_every`` knots) or what a callable makes from ``plan``
    (e.g. ``functools.partial(RecedingHorizon, window=8)``); None for any other."""
    if isinstance(controller, RecedingHorizon):
        return controller
    if isinstance(controller, str):
        return RecedingHorizon(plan, replan_every=replan_every) if controller == "mpc" \
            else None
    if callable(controller):
        horizon = controller(plan)
        if not isinstance(horizon, RecedingHorizon):
            raise ValueError(f"controller: a callable controller must make a RecedingHorizon "
                             f"from the plan, made {type(horizon).__name__}")
        return horizon
    return None


def default_replan_every(window: int | None = None) -> int:
    """Knots between re-solves when none is given: REPLAN_EVERY, at most window - 1 (a
    window's solution covers window - 1 intervals)."""
    return REPLAN_EVERY if window is None else min(REPLAN_EVERY, int(window) - 1)


def checked_settings(replan_every, window, names=("replan_every", "window")
                     ) -> tuple[int, int | None]:
    """(replan_every, window) checked, replan_every None as default_replan_every; a
    ValueError naming the field (``names``: the fields, flags or parameters they came
    from) and the fix."""
    window = None if window is None else checked_window(window, names[1])
    every = default_replan_every(window) if replan_every is None else replan_every
    if isinstance(every, bool) or int(every) != every or int(every) < 1:
        raise ValueError(f"{names[0]}: must be a whole number of at least 1, got {every}")
    if window is not None and int(every) > window - 1:
        raise ValueError(f"{names[0]}: at most {names[1]} - 1 = {window - 1} (a window's "
                         f"solution covers {names[1]} - 1 intervals), got {every}; "
                         f"re-solve more often or widen the window")
    return int(every), window


def checked_window(value, name: str = "window") -> int:
    """``value`` as a re-solve window in knots; a ValueError naming ``name`` (the field,
    flag or parameter it came from) below MIN_KNOTS."""
    if isinstance(value, bool) or int(value) != value or int(value) < MIN_KNOTS:
        raise ValueError(f"{name}: must be a whole number of at least {MIN_KNOTS} knots "
                         f"(the knots each re-solve plans), got {value}")
    return int(value)


_TRAJECTORIES = ("u", "lambda_normal", "lambda_tangent_pos", "lambda_tangent_neg", "gamma")


def _first_knots(plan, knots: int):
    """``plan``'s first ``knots`` knots (and their intervals): a window's start."""
    import dataclasses

    n = int(knots)
    return dataclasses.replace(
        plan, time=np.asarray(plan.time, dtype=float)[:n], q=np.asarray(plan.q)[:n],
        v=np.asarray(plan.v)[:n], multipliers=None,
        **{name: np.asarray(getattr(plan, name))[:n - 1] for name in _TRAJECTORIES})


def _continued(solution, plan, knot: int):
    """``solution`` (a window's, its time from 0, its last state the plan's at knot
    ``knot`` - 1) followed by ``plan``'s knots from ``knot`` on and its intervals from
    ``knot`` - 1 on, on one time axis."""
    import dataclasses

    j = int(knot)
    t_plan = np.asarray(plan.time, dtype=float)
    time_ = np.concatenate([np.asarray(solution.time, dtype=float),
                            float(solution.time[-1]) + t_plan[j:] - t_plan[j - 1]])
    join = {name: np.concatenate([np.asarray(getattr(solution, name), dtype=float),
                                  np.asarray(getattr(plan, name), dtype=float)[j - 1:]])
            for name in _TRAJECTORIES}
    return dataclasses.replace(
        solution, time=time_, multipliers=None,
        q=np.concatenate([np.asarray(solution.q, float), np.asarray(plan.q, float)[j:]]),
        v=np.concatenate([np.asarray(solution.v, float), np.asarray(plan.v, float)[j:]]),
        **join)
