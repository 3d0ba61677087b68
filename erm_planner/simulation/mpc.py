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
The controller models the terrain as the plan does (it does not know the true one): it
only sees the state the true terrain produced, as a robot would.

Each distinct number of knots is a new NLP (one build per re-solve, cached by the
planner), so a re-solve every knot of a 101-knot plan builds 100 solvers; the default
``replan_every`` = 10 builds 10. Between re-solves the latest solution's controls are
applied open loop (``between="open-loop"``, the default) or tracked by that solution's
own TVLQR (``between="tvlqr"``, :func:`.tracking.tvlqr`, following the reported contact
state). A re-solve that does not converge is counted in ``failures``; until the next
re-solve the previous solution's controls are kept (``fallback="hold"``, the default)
or the robot is tracked back to the plan by the plan's TVLQR (``fallback="tvlqr"``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np


REPLAN_EVERY = 10
STARTS = ("shifted", "cold")
FALLBACKS = ("tvlqr", "hold")
BETWEEN = ("tvlqr", "open-loop")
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
    replan_every: int = REPLAN_EVERY
    solves: list = field(default_factory=list)
    # after a failed re-solve: "tvlqr" (track the plan) or "hold" (the last controls)
    fallback: str = "hold"
    # between re-solves: "tvlqr" (track the latest solution) or "open-loop" (its controls)
    between: str = "open-loop"
    # where each re-solve starts: "shifted" (the previous solution shifted to its knot)
    # or "cold" (the scenario's initial guess, the whole chain: what the shift saves)
    start: str = "shifted"

    def __post_init__(self):
        if int(self.replan_every) < 1:
            raise ValueError(f"replan_every: must be at least 1, got {self.replan_every}")
        if self.fallback not in FALLBACKS:
            raise ValueError(f"fallback: expected one of {FALLBACKS}, got {self.fallback!r}")
        if self.between not in BETWEEN:
            raise ValueError(f"between: expected one of {BETWEEN}, got {self.between!r}")
        if self.start not in STARTS:
            raise ValueError(f"start: expected one of {STARTS}, got {self.start!r}")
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

    @property
    def failures(self) -> int:
        return sum(1 for s in self.solves if s.status != "success")

    def control(self, k: int, t: float, q, v, contact=None) -> np.ndarray:
        """The controller callback; ``contact`` is unused (each re-solve finds the
        contact modes from the simulated state itself)."""
        N = self._time.size
        k = int(k)
        if k >= self._next and N - k >= MIN_KNOTS:
            self._resolve(k, np.concatenate([np.asarray(q, float), np.asarray(v, float)]))
            self._next = k + int(self.replan_every)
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
        horizon = (N - 1 - k) * self._h
        request = PlanRequest(
            model=req.model, method=req.method, contact_handling=req.contact_handling,
            friction_mean=req.friction_mean, friction_sigma=req.friction_sigma,
            height_mean=req.height_mean, height_sigma=req.height_sigma,
            erm_weight=req.erm_weight, initial_state=[float(x) for x in state],
            goal_state=list(req.goal_state), duration=horizon, knots=N - k,
            worst_case_frictions=list(req.worst_case_frictions),
            control_limits=list(req.control_limits) or None, formulation=req.formulation,
            hessian=req.hessian, height_distribution=req.height_distribution,
            friction_distribution=req.friction_distribution,
            terrain_profile=req.terrain_profile, request_id=f"{req.request_id}-mpc{k}",
            start="cold" if self.start == "cold" else None)
        first = np.concatenate([np.asarray(self._solution.q[offset], dtype=float),
                                np.asarray(self._solution.v[offset], dtype=float)])
        if self.start == "shifted" and offset == 0 and np.allclose(state, first, rtol=0.0,
                                                                    atol=1e-9):
            # the state is the solution's own start: the re-solve's problem is the one
            # that solution solved (the controller's terrain model is the plan's), so it
            # is its answer already
            self.solves.append(SolveRecord(k, "success", 0, 0.0, horizon, "plan"))
            return
        try:
            if self.start == "cold":
                result = self.planner.plan(request)
            else:
                result = self.planner.plan(request, start_plan=shifted_plan(
                    self._solution, offset, state))
        except InvalidRequestError as exc:
            # the simulated state is not a start the planner accepts (a contact deeper in
            # the terrain the controller believes in than its tolerance): a failed
            # re-solve, the previous controls kept
            self.solves.append(SolveRecord(k, exc.code.value, 0, 0.0, horizon, "", str(exc)))
            self._failed, self._tracker = True, None
            guess["x"][:, 0] = state
            self._blocks = guess
            self._solution = shifted_plan(self._solution, offset, state)
            self._start = k
            return
        self.solves.append(SolveRecord(k, str(getattr(result.status, "value", result.status)),
                                       int(sum(s.iterations for s in result.stages)),
                                       float(result.solve_time), horizon,
                                       result.start.source,
                                       "" if result.success else result.message))
        self._failed = not result.success
        self._tracker = None
        if result.success:
            self._blocks = _plan_blocks(result)
            self._solution = result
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
        return {"replan_every": int(self.replan_every), "solves": len(self.solves),
                "fallback": self.fallback, "between": self.between,
                "failures": self.failures,
                "iterations": int(sum(s.iterations for s in self.solves)),
                "solve_time": float(sum(s.solve_time for s in self.solves)),
                "per_solve": [{"knot": s.knot, "status": s.status,
                               "iterations": s.iterations, "solve_time": s.solve_time,
                               "real_time_factor": s.real_time_factor,
                               "message": s.message}
                              for s in self.solves]}


def _plan_blocks(plan) -> dict[str, np.ndarray]:
    """A plan's trajectories as the planner's variable blocks (PlanResult.iterate: x as
    (2 nq, N), the per-interval blocks as (rows, N - 1))."""
    n_int = len(plan.time) - 1
    return {name: np.asarray(block if name == "x" else block[:, :n_int], dtype=float)
            for name, block in plan.iterate().blocks.items()}
