"""The planner: a request in, a PlanResult out.

Methods and the stages they run:

* ``reference``: the non-robust problem at the mean terrain, through the scenario's
  relaxation schedule (one strict stage for block and cart; s = 10 ... 0 for the
  hopper), each stage warm-started from the last.
* ``erm``: the reference first (or a given ``warm_start`` result), then the ERM
  problem warm-started from it, through the ERM schedule.
* ``worst-case``: the reference solved at the lowest friction of the set (as the
  paper's results do), or with ``contact_handling: robust-lcp`` the robust LCP
  counterpart of section IV-B over the whole set, warm-started from the reference.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from collections.abc import Callable

import numpy as np

from .diagnostics import contact_diagnostics, weight_scale
from .library import PlanLibrary, StartReport
from .optimization.solver import (CachedSolver, IterationInfo, SolveOutcome, SolverCache,
                                  SolverTooLarge, estimated_solver_bytes)
from .optimization.transcription import Iterate, transcription_of
from .optimization.treatments import PAIR_NAMES, ContactHandling, get_contact_handling
from .outcome import Outcome
from .robots import RobotModel, get_robot, robot_names
from .request import InvalidRequestError, PlanRequest, ResolvedRequest, resolve_request
from .result import PlanResult, StageReport
from .scenario import Scenario
from .solve_plan import FALLBACK_STAGE_PREFIX, Stage, Start

# the label prefix of a plan's stages solved without the actuator bounds, before the plan
# went beyond a limit and was solved again with them (Planner.plan)
UNBOUNDED_STAGE_PREFIX = "without control limits: "
# A feasibility stage (no running cost) of the solve without the actuator bounds runs at
# most this many IPOPT iterations: with no cost on the controls nothing there holds them
# inside the limits, and a projection that has not settled by then (the default cart's
# takes ~1750) hands over to the solve within the limits, from the same start, instead
# of running on to max_iter and an optimal stage whose plan is solved again anyway.
UNBOUNDED_FEASIBILITY_MAX_ITER = 2500
UNSETTLED_FEASIBILITY = "the feasibility stage did not settle without the control limits"


@dataclass
class Progress:
    """Reported once per solver iteration while a plan is being solved."""

    stage: int               # 0-based index of the stage running
    stages: int              # number of stages planned
    stage_label: str
    iteration: IterationInfo


def complementarity_violation(values: dict, pairs, penalized=()) -> float:
    """The largest violation of ``0 <= a _|_ b >= 0`` over ``pairs``: max of a*b, -a, -b
    (from the transcription's diagnostics ``a_<pair>``, ``b_<pair>``), and for the
    ``penalized`` pairs (their product is a cost term) also -a*b: a negative product
    there is not a rounding matter, it is how a penalty plan lowers its cost below
    what the conditions allow (docs/distributions.md, "a negative total cost")."""
    violation = 0.0
    for pair in pairs:
        a, b = values[f"a_{pair}"], values[f"b_{pair}"]
        violation = max(violation, float(np.max(np.maximum(a * b, 0.0), initial=0.0)),
                        float(np.max(-np.minimum(a, 0.0), initial=0.0)),
                        float(np.max(-np.minimum(b, 0.0), initial=0.0)))
        if pair in penalized:
            violation = max(violation, float(np.max(-np.minimum(a * b, 0.0), initial=0.0)))
    return violation


class Planner:
    """Plans requests; keeps built models and solvers across requests.

    Thread-safe: concurrent ``plan`` calls on the same problem shape run one at a time.

    ``library``: the plan library (erm_planner.library) requests start from and every
    converged plan is added to; None: every request starts cold.
    """

    def __init__(self, library: PlanLibrary | None = None):
        self.solvers = SolverCache()
        self.library = library

    def model(self, name: str, description: str = "") -> RobotModel:
        """The model of robot ``name`` (the process's one, RobotSpec.model);
        ``description``: its description file, loaded when this process has not
        registered the robot (a robot from URDF)."""
        if description and (name not in robot_names()
                            or get_robot(name).source != description):
            get_robot(description)    # registers it, or names the clash
        return get_robot(name).model()

    # -- stages ---------------------------------------------------------------------
    def _solver(self, model: RobotModel, req: ResolvedRequest, stage: Stage,
                options: dict) -> CachedSolver:
        """The cached solver of ``stage``'s NLP shape with ``options``."""
        problem = req.plan.problem
        handling = get_contact_handling(stage.handling)
        shape = problem.shape(model.shape_key, stage)

        def build(knots: int):
            return transcription_of(model, dataclasses.replace(shape, knots=knots), handling)

        try:
            return self.solvers.get(
                shape, lambda: build(shape.knots), options,
                estimate=lambda: estimated_solver_bytes(shape.knots, build,
                                                        shape.without_knots()))
        except SolverTooLarge as exc:
            raise InvalidRequestError("invalid_request", "knots", str(exc)) from None

    @staticmethod
    def _needs_polish(req: ResolvedRequest, stage: Stage, tr, w, p) -> bool:
        """Whether the point ``w`` of ``stage`` (one with a polish stage: its formulation
        or Hessian is not the strict one) misses the strict complementarity conditions
        by more than ``req.complementarity_tolerance``."""
        handling = get_contact_handling(stage.handling)
        values = tr.diagnostic_values(w, p)
        return complementarity_violation(values, handling.enforced_pairs(),
                                         handling.penalized_pairs()) \
            > req.complementarity_tolerance

    @staticmethod
    def _initial_extra_blocks(tr, handling: ContactHandling, blocks: dict, missing: list,
                              w0: np.ndarray, p: np.ndarray) -> np.ndarray:
        """``w0`` with the treatments' own blocks that the start point lacks set from
        the pairs there (Treatment.initial_values; e.g. a slack w = max(a, 0))."""
        values = tr.diagnostic_values(w0, p)
        extra: dict[str, np.ndarray] = {}
        for pair in PAIR_NAMES:
            start = handling.treatment(pair).initial_values(values[f"a_{pair}"],
                                                            values[f"b_{pair}"])
            extra.update({k: v for k, v in start.items() if k in missing})
        return tr.variables.pack({**blocks, **extra}) if extra else w0

    @staticmethod
    def initial_guess(model: RobotModel, req: ResolvedRequest,
                      friction: float | None = None) -> dict[str, np.ndarray]:
        """The start point of a plan without a warm start: the boundary states
        interpolated, on the sliding branch at ``friction`` (default the request's
        mean; the worst case passes the friction its first stage is solved at, so the
        guess is a complementarity point of that stage: block worst case 48 -> 19
        IPOPT iterations, the same plan)."""
        N = req.knots
        mu = req.friction_mean if friction is None else friction
        x0, xf = np.asarray(req.initial_state), np.asarray(req.goal_state)
        if req.initial_guess == "zeros":
            x = np.zeros((model.nx, N))
            x[:, 0], x[:, -1] = x0, xf
            return {"x": x}
        s = np.linspace(0.0, 1.0, N)
        x = x0[:, None] + (xf - x0)[:, None] * s[None, :]
        x[model.nq:, 1:-1] = ((xf - x0)[:model.nq] / req.duration)[:, None]
        # Contacts touching the ground in the guess carry the weight and slide with
        # Coulomb friction opposing their velocity: a guess on the sliding branch
        # rather than at lambda = 0, where the complementarity corner traps IPOPT.
        q, v = x[:model.nq, 1:], x[model.nq:, 1:]
        n_int = N - 1
        # one mapped call per function for all knots (two casadi calls per knot cost ~20 ms)
        positions = np.asarray(model.contact_positions.map(n_int)(q))
        z = positions[1].reshape(n_int, model.nc).T
        phi = z - req.height_mean
        if req.profile is not None:       # touching the profile's mean height under it
            px = positions[0].reshape(n_int, model.nc).T
            phi = z - req.profile.evaluate("height_mean", px)
        touching = np.abs(phi) < 1e-3
        weight = model.total_mass * 9.81 / model.nc
        if req.force_units == "impulse":
            weight *= req.duration / (N - 1)
        lam_n = np.where(touching, weight, 0.0)
        jt = np.asarray(model.tangent_jacobian.map(n_int)(q)).reshape(model.nc, n_int, model.nq)
        vt = np.einsum("ckq,qk->ck", jt, v)
        sliding_force = mu * lam_n
        if req.profile is not None:
            sliding_force = req.profile.evaluate("friction_mean", px) * lam_n
        return {"x": x, "lambda_normal": lam_n,
                "lambda_tangent_pos": np.where(vt < 0, sliding_force, 0.0),
                "lambda_tangent_neg": np.where(vt > 0, sliding_force, 0.0),
                "gamma": np.where(touching, np.abs(vt), 0.0)}

    # -- planning -------------------------------------------------------------------
    def plan(self, request: PlanRequest | ResolvedRequest, *,
             scenario: Scenario | None = None,
             warm_start: PlanResult | Iterate | None = None,
             start_plan: PlanResult | None = None,
             on_progress: Callable[[Progress], None] | None = None,
             should_stop: Callable[[], bool] | None = None) -> PlanResult:
        """Solve ``request`` within its actuator limits, from the start it asks for.

        Where the solve starts (``result.start`` says which, :class:`StartReport`):

        * ``warm_start`` (a converged plan of the same knots, or an :class:`Iterate`):
          from that point, as given (``Start.given``: an ERM plan then skips its
          reference);
        * ``start_plan`` (a plan of the same robot, e.g. a receding-horizon solve's
          shifted previous plan): mapped onto the request and solved through the stages
          a stored plan needs (``Start.stored_plan``, the scenario's ``library.stages``);
        * else by the request's ``start``: ``library`` from the nearest plan of the
          planner's library, falling back to the cold chain (and saying so) when there
          is none or its solve does not converge; ``cold`` from the initial guess;
          ``best`` both, the cheaper converged plan answered and the other reported.

        Every converged plan is added to the library (when the planner has one).
        """
        req = request if isinstance(request, ResolvedRequest) else \
            resolve_request(request, scenario)
        run = _Runner(self, req, on_progress, should_stop)
        if warm_start is not None:
            result = run(Start.given(warm_start, req.knots))
        elif start_plan is not None:
            result = run(Start.stored_plan(start_plan, req))
        else:
            result = self._plan_from_library(req, run)
        result.start.mode = req.start
        if self.library is not None and result.success:
            self.library.add(req, result)
        return result

    def _plan_from_library(self, req: ResolvedRequest, run: _Runner) -> PlanResult:
        """The ``library`` / ``cold`` / ``best`` starts of :meth:`plan`."""
        matches = self.library.starts_for(req, self.library.candidates) \
            if self.library is not None and req.start != "cold" else []
        if not matches:
            return run(Start.cold("" if req.start == "cold" else
                                  "the planner has no plan library" if self.library is None
                                  else "no library plan of this robot and scenario"))
        entry, distance = matches[0]
        from_library = self._plan_from_entries(req, run, matches)
        if req.start == "library" and from_library.success:
            return from_library
        if not run.time_left():
            return from_library
        cold = run(Start.cold())
        if not from_library.success:
            cold.start.note = (f"the start from library entry {entry.id} (distance "
                               f"{distance:.3g}) ended {from_library.status.value} "
                               f"({from_library.solver_status}): solved cold")
            cold.start.alternative = _alternative(from_library)
            return cold
        # start: best -- the cheaper converged plan
        if cold.success and cold.cost < from_library.cost:
            cold.start.alternative = _alternative(from_library)
            cold.start.note = "start best: the cold plan is the cheaper"
            return cold
        from_library.start.alternative = _alternative(cold)
        from_library.start.note = "start best: the library start's plan is the cheaper" \
            if cold.success else f"start best: the cold solve ended {cold.status.value}"
        return from_library

    @staticmethod
    def _plan_from_entries(req: ResolvedRequest, run: _Runner,
                           matches: list) -> PlanResult:
        """``req`` solved from each library entry of ``matches`` (nearest first, while
        time is left): the cheapest converged plan, the other tries named in its start
        note and the next one in ``start.alternative``; the first try when none
        converged."""
        tries: list[PlanResult] = []
        for entry, distance in matches:
            if tries and not run.time_left():
                break
            tries.append(run(Start.stored_plan(entry.plan, req, entry=entry.id,
                                               distance=distance)))
        converged = [r for r in tries if r.success]
        if len(tries) == 1 or not converged:
            return tries[0]
        answer = min(converged, key=lambda r: r.cost)
        others = [r for r in tries if r is not answer]
        answer.start.alternative = _alternative(others[0])
        answer.start.note = f"the cheapest of {len(tries)} library starts; the others: " + \
            "; ".join(f"entry {r.start.entry} {r.status.value}, cost {r.cost:.6g}, "
                      f"{r.iterations} iterations" for r in others)
        return answer

    def _plan_within_limits(self, req: ResolvedRequest, start: Start, *,
                            on_progress: Callable[[Progress], None] | None = None,
                            should_stop: Callable[[], bool] | None = None) -> PlanResult:
        """Solve ``req`` from ``start`` within its actuator limits (``control_limits``).

        The limits are variable bounds of u, but finite bounds change IPOPT's iterates
        (barrier terms) even where they are never active, and the paper's plans would
        move. So the plan is solved without them first; only a plan whose controls go
        beyond a limit is solved again with the bounds (from the same start); its result
        counts both solves (iterations, solve time; the first solve's stages come first,
        labelled ``UNBOUNDED_STAGE_PREFIX``). A feasibility stage of the first solve that
        has not settled within UNBOUNDED_FEASIBILITY_MAX_ITER iterations ends it, and the
        solve with the bounds takes over likewise. If that fails, the request cannot be
        met within the limits: INFEASIBLE, naming them.
        """
        result = self._plan_once(req, start, on_progress=on_progress,
                                 should_stop=should_stop,
                                 feasibility_max_iter=UNBOUNDED_FEASIBILITY_MAX_ITER
                                 if req.control_limits else None)
        names = list(self.model(req.model, req.robot_description).control_names)
        beyond = _controls_beyond(result.u, req.control_limits, names) \
            if result.success else ""
        unsettled = result.message if result.message.startswith(UNSETTLED_FEASIBILITY) \
            else ""
        if not beyond and not unsettled:
            return result
        limited = req
        if req.max_solve_time > 0:        # one time limit for both solves
            left = req.max_solve_time - result.solve_time
            limited = dataclasses.replace(req, max_solve_time=max(left, 1e-3))
        bounded = self._plan_once(limited, start, on_progress=on_progress,
                                  should_stop=should_stop, control_limits=req.control_limits)
        bounded.request.max_solve_time = req.max_solve_time
        # the result accounts for both solves: the first one's stages (marked) come first
        bounded.solve_time += result.solve_time
        bounded.iterations += result.iterations
        bounded.stages = [dataclasses.replace(s, label=f"{UNBOUNDED_STAGE_PREFIX}{s.label}")
                          for s in result.stages] + bounded.stages
        if bounded.success:
            return bounded
        if bounded.status in (Outcome.CANCELED, Outcome.TIMEOUT):
            return bounded
        at = _controls_beyond(bounded.u, req.control_limits, names, margin=1e-3) or beyond
        bounded.status = Outcome.INFEASIBLE
        bounded.message = (f"not solvable within the actuator limits (control_limits): "
                           f"{at}; " + (f"without them the plan needs {beyond}"
                                        if beyond else unsettled)
                           + f" ({bounded.solver_status})")
        return bounded

    def _plan_once(self, req: ResolvedRequest, start: Start, *,
                   on_progress: Callable[[Progress], None] | None = None,
                   should_stop: Callable[[], bool] | None = None,
                   control_limits: list | None = None,
                   feasibility_max_iter: int | None = None) -> PlanResult:
        """Solve ``req`` from ``start`` through the stages that start needs.

        A solve that does not converge is returned with its failure status
        (``result.success`` is False), never as a success. ``feasibility_max_iter``: the
        iterations a feasibility stage may take; one that reaches them ends the solve
        (its message starts with UNSETTLED_FEASIBILITY).
        """
        model = self.model(req.model, req.robot_description)
        started = time.monotonic()
        deadline = started + req.max_solve_time if req.max_solve_time > 0 else None

        iterate = start.iterate
        stages = req.plan.stages_for(start, req.method)
        if iterate is None:
            iterate = Iterate(self.initial_guess(model, req, stages[0].friction))
        blocks = iterate.blocks
        # the multipliers of the point the next stage starts from (by constraint group)
        multipliers = iterate.multipliers

        reports: list[StageReport] = []
        outcome: SolveOutcome | None = None
        solver: CachedSolver | None = None
        polished = False
        # the point the warm-started chain started from (for its second try)
        chain_start: tuple | None = None
        fell_back = False
        unsettled = ""
        index = -1
        while index + 1 < len(stages):
            index += 1
            stage = stages[index]
            handling = get_contact_handling(stage.handling)
            warm_stage = handling.starts_from_plan
            options = stage.ipopt_options(have_multipliers=multipliers is not None)
            capped = feasibility_max_iter is not None and not stage.running_cost
            options = _with_max_iter(options, feasibility_max_iter if capped else None)
            reuse = multipliers if stage.reuse_multipliers else None
            solver = self._solver(model, req, stage, options)
            tr = solver.transcription
            p = self._parameters(tr, req, stage, blocks["x"] if stage.proximal else None)
            lbx, ubx = tr.bounds(req.initial_state, req.goal_state, control_limits,
                                 req.velocity_limits)
            w0 = np.clip(tr.variables.pack(blocks), lbx, ubx)
            missing = [b for b in handling.extra_variables if b not in blocks]
            if missing:
                w0 = np.clip(self._initial_extra_blocks(tr, handling, blocks, missing,
                                                        w0, p), lbx, ubx)
            lam_g0, lam_x0 = tr.pack_multipliers(reuse) if reuse is not None else (None, None)
            report = None
            if on_progress is not None:
                def report(info: IterationInfo, _i=index, _label=stage.label,
                           _listener=on_progress):
                    _listener(Progress(_i, len(stages), _label, info))

            outcome = solver.solve(w0, p, lbx, ubx, on_iteration=report,
                                   should_stop=should_stop, deadline=deadline,
                                   lam_g0=lam_g0, lam_x0=lam_x0)
            reports.append(StageReport(stage.label, stage.handling, stage.relaxation,
                                       stage.friction, outcome.outcome, outcome.solver_status,
                                       outcome.iterations, outcome.solve_time,
                                       outcome.objective))
            if capped and outcome.outcome is Outcome.MAX_ITERATIONS:
                unsettled = f"{stage.label} after {outcome.iterations} iterations"
                break
            if warm_stage and chain_start is None:
                chain_start = (index, blocks, multipliers)
            blocks = tr.variables.unpack(outcome.w)
            multipliers = tr.multipliers_by_group(outcome.lam_g, outcome.lam_x)
            if (index == len(stages) - 1 and warm_stage and chain_start is not None
                    and not fell_back and req.plan.fallback_options is not None
                    and not outcome.outcome.is_success
                    and outcome.outcome not in (Outcome.CANCELED, Outcome.TIMEOUT)):
                # the warm-started chain's second try (erm.fallback_solver), from its start
                fell_back = True
                first, blocks, multipliers = chain_start
                stages.extend(req.plan.fallback(stages[first:index + 1]))
                continue
            if outcome.outcome.stops_the_plan:
                break
            if (index == len(stages) - 1 and not polished and outcome.outcome.is_success
                    and stage.polish is not None
                    and self._needs_polish(req, stage, tr, outcome.w, p)):
                stages.append(stage.polish)
                polished = True
        assert solver is not None and outcome is not None, "a plan has at least one stage"
        last = stages[len(reports) - 1]
        result = self._result(req, model, solver,
                              self._parameters(solver.transcription, req, last), outcome,
                              reports, time.monotonic() - started, multipliers)
        result.start = StartReport(source=start.source, entry=start.entry,
                                   distance=start.distance, note=start.note)
        result.message = f"{UNSETTLED_FEASIBILITY} ({unsettled})" if unsettled \
            else result.message
        return result

    @staticmethod
    def _parameters(tr, req: ResolvedRequest, stage: Stage,
                    start_x: np.ndarray | None = None) -> np.ndarray:
        # a feasibility stage (running_cost False) has zero state and control weights;
        # one with a proximal weight is pulled towards the states it starts from
        weight = 1.0 if stage.running_cost else 0.0
        proximal = {}
        if stage.proximal and start_x is not None:
            proximal = {"proximal_weight": stage.proximal,
                        "proximal_point": np.asarray(start_x).ravel(order="F")}
        terrain = req.profile if tr.shape.profile_samples else None
        profile = terrain.parameter_values() if terrain is not None else {}
        return tr.parameters.pack(**proximal, **profile,
            h=req.duration / (req.knots - 1), friction_mean=stage.friction,
            friction_sigma=_pick(stage.friction_sigma, req.friction_sigma),
            height_mean=req.height_mean,
            height_sigma=_pick(stage.height_sigma, req.height_sigma),
            erm_weight=req.erm_weight,
            relaxation=stage.relaxation, distance_scale=req.distance_scale,
            penalty_ratio=req.penalty_ratio,
            standoff=req.standoff_distance * req.standoff_load
            * weight_scale(tr.model, req.force_units, req.duration / (req.knots - 1)),
            goal_state=req.goal_state,
            state_weights=[weight * w for w in req.state_weights],
            control_weights=[weight * w for w in req.control_weights],
            frictions=req.worst_case_frictions if tr.shape.n_frictions else [])

    def _result(self, req: ResolvedRequest, model: RobotModel, solver: CachedSolver,
                p: np.ndarray, outcome, reports, total_time: float,
                multipliers: dict | None) -> PlanResult:
        tr = solver.transcription
        blocks = tr.variables.unpack(outcome.w)
        values = tr.diagnostic_values(outcome.w, p)
        defects = values["defects"]
        violation = complementarity_violation(values, tr.handling.enforced_pairs(),
                                              tr.handling.penalized_pairs())
        x = blocks["x"]
        status = outcome.outcome
        message = outcome.message or ("converged" if status is Outcome.SUCCESS else
                                      f"solver stopped: {outcome.solver_status}")
        if status is Outcome.SUCCESS and violation > req.complementarity_tolerance:
            # never a converged plan whose complementarity is not met
            status = Outcome.SOLVER_FAILED
            message = (f"converged, but the complementarity conditions are violated by "
                       f"{violation:.2e} > {req.complementarity_tolerance:g}")
        if status is Outcome.SUCCESS and req.method == "erm" and any(
                r.outcome is not Outcome.SUCCESS for r in reports[:-1]):
            message = "converged (an earlier warm-start stage did not)"
        result = PlanResult(
            status=status, message=message, request=ResolvedRequest.from_dict(req.to_dict()),
            solver_status=outcome.solver_status,
            iterations=sum(r.iterations for r in reports), solve_time=total_time,
            cost=outcome.objective, erm_cost=float(values["erm_cost"].item()),
            max_complementarity_violation=violation,
            max_dynamics_residual=float(np.max(np.abs(defects))) if defects.size else 0.0,
            coordinate_names=list(model.coordinate_names), control_names=list(model.control_names),
            contact_names=list(model.contact_names), force_units=req.force_units,
            time=np.linspace(0.0, req.duration, req.knots),
            q=x[:model.nq].T.copy(), v=x[model.nq:].T.copy(), u=blocks["u"].T.copy(),
            lambda_normal=blocks["lambda_normal"].T.copy(),
            lambda_tangent_pos=blocks["lambda_tangent_pos"].T.copy(),
            lambda_tangent_neg=blocks["lambda_tangent_neg"].T.copy(),
            gamma=blocks["gamma"].T.copy(), stages=reports, build_time=solver.build_time,
            multipliers=multipliers)
        result.contact = contact_diagnostics(model, result)
        return result


def _controls_beyond(u: np.ndarray | None, limits: list, names: list[str],
                     margin: float = 0.0) -> str:
    """The actuator limits that controls ``u`` (N-1 x nu) reach, within ``margin``
    (relative), named (``u[0] (force) reaches +-2000 (max |u| 5e+04)``), or ''."""
    if not limits or u is None or u.size == 0:
        return ""
    hits = []
    for i, limit in enumerate(limits):
        peak = float(np.max(np.abs(u[:, i])))
        if not peak < (1.0 - margin) * limit:
            name = names[i] if i < len(names) else f"u{i}"
            hits.append(f"u[{i}] ({name}) limit +-{limit:g} (max |u| {peak:.4g})")
    return ", ".join(hits)


def _with_max_iter(options: dict, max_iter: int | None) -> dict:
    """``options`` with IPOPT's max_iter at most ``max_iter`` (None: as they are)."""
    if max_iter is None:
        return options
    return {**options, "max_iter": min(int(options.get("max_iter", max_iter)), max_iter)}


def _pick(value, default):
    return default if value is None else value


class _Runner:
    """One request's solves from one start or another, sharing its time limit."""

    def __init__(self, planner: Planner, req: ResolvedRequest, on_progress, should_stop):
        self.planner, self.req = planner, req
        self.on_progress, self.should_stop = on_progress, should_stop
        self.used = 0.0

    def time_left(self) -> bool:
        stopped = self.should_stop is not None and self.should_stop()
        return not stopped and (self.req.max_solve_time <= 0
                                or self.used < self.req.max_solve_time)

    def __call__(self, start: Start) -> PlanResult:
        req = self.req
        if req.max_solve_time > 0 and self.used > 0:
            req = dataclasses.replace(req, max_solve_time=max(
                req.max_solve_time - self.used, 1e-3))
        result = self.planner._plan_within_limits(req, start, on_progress=self.on_progress,
                                                  should_stop=self.should_stop)
        self.used += result.solve_time
        result.request.max_solve_time = self.req.max_solve_time
        return result


def _alternative(result: PlanResult) -> dict:
    """What an answer reports of the start it did not answer with."""
    return {"source": result.start.source, "entry": result.start.entry,
            "status": result.status.value, "solver_status": result.solver_status,
            "cost": result.cost, "iterations": result.iterations,
            "solve_time": result.solve_time}


_DEFAULT_PLANNER: Planner | None = None


def default_planner() -> Planner:
    """This process's :class:`Planner`, made on first use: one solver cache for
    :func:`plan` and the receding-horizon re-solves (simulation/mpc.py)."""
    global _DEFAULT_PLANNER
    if _DEFAULT_PLANNER is None:
        _DEFAULT_PLANNER = Planner()
    return _DEFAULT_PLANNER


def plan(request: PlanRequest, **kwargs) -> PlanResult:
    """Plan with the process-wide :func:`default_planner` (its solver cache is shared)."""
    return default_planner().plan(request, **kwargs)


__all__ = ["FALLBACK_STAGE_PREFIX", "Planner", "Progress", "default_planner", "plan",
           "PlanRequest", "PlanResult", "InvalidRequestError"]
