"""The solve plan: what a resolved request solves, stage by stage, with which options.

:func:`erm_planner.request.resolve_request` builds one :class:`SolvePlan` per request
(``ResolvedRequest.plan``); the planner only runs it. The plan is typed and frozen, and
it travels with the request (a plan JSON, the planned trajectory message), so whoever
reads a plan knows exactly how it was solved.

* :class:`Problem`: what fixes the NLP apart from the contact handling: the robot, the
  knots, the force units, the dynamics form, the Hessian, the laws of the uncertain
  height and friction, the terrain profile's sampling. :meth:`Problem.shape` is the one
  place a :class:`~erm_planner.optimization.transcription.ProblemShape` is made.
* :class:`Stage`: one IPOPT solve: its label, its contact handling (after every
  default), its relaxation s, the friction it is solved at, its sigmas, its proximal
  weight, its Hessian, its running cost, whether it starts from the previous point's
  multipliers, and its IPOPT options fully layered (:func:`layered_options`).
* :class:`SolvePlan`: the problem, the method's chain of stages (the reference part
  marked), the polish a final stage gets when its point misses the strict
  complementarity, and the ERM chain's second try. :meth:`SolvePlan.stages_for` is the
  one rule of which stages a start runs.
* :class:`Start`: where one solve starts: the initial guess (:meth:`Start.cold`), a
  converged plan of the request's knots given as it is (:meth:`Start.given`), or a
  stored plan mapped onto the request (:meth:`Start.stored_plan`: a library entry, a
  receding-horizon re-solve's shifted plan). The planner makes one, asks the plan for
  its stages and runs them.

IPOPT options are layered in :func:`layered_options` only (later wins): the library's
defaults (optimization.solver.DEFAULT_SOLVER_OPTIONS), the scenario's ``solver``, the
layers of the stage's kind (a warm-started stage's ``erm.warm_start_solver`` and
``warm_start_init_point``, a reference stage's ``reference.warm_start_solver``, a
pipeline stage's own ``solver``, the ERM chain's ``erm.fallback_solver``), then the
planner node's ``solver.*`` parameters (the server's choice for every plan), and last the
request's own ``solver_options`` (the one plan's choice).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

from .library import SOURCE_COLD, SOURCE_LIBRARY, SOURCE_PLAN, mapped_iterate
from .optimization.transcription import Iterate, ProblemShape
from .optimization.treatments import CONTACT_HANDLINGS, get_contact_handling, handlings_for

# IPOPT's option to start from given multipliers as well as from a given point
WARM_START_INIT_POINT = "warm_start_init_point"
# the label prefix of the stages of an ERM chain's second try (the scenario's
# erm.fallback_solver), after its first try did not converge
FALLBACK_STAGE_PREFIX = "fallback: "
# the version of the plan's serialized form (ResolvedRequest.to_dict)
PLAN_VERSION = 1


# the library's IPOPT options (without the ``ipopt.`` prefix), under every other layer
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


def layered_options(scenario_solver: dict | None, *layers: dict | None,
                    node_options: dict | None = None,
                    request_options: dict | None = None) -> dict:
    """The full IPOPT options of a stage: DEFAULT_SOLVER_OPTIONS, the scenario's
    ``solver``, ``layers`` in order, the planner node's ``solver.*`` parameters
    (``node_options``), then the request's own ``solver_options`` (later wins;
    ``ipopt.`` prefixes dropped)."""
    options = dict(DEFAULT_SOLVER_OPTIONS)
    for layer in (scenario_solver, *layers, node_options, request_options):
        for key, value in (layer or {}).items():
            key = key[len("ipopt."):] if key.startswith("ipopt.") else key
            options[key] = value
    return options


@dataclass(frozen=True)
class Problem:
    """What fixes the NLP of a request apart from the contact handling."""

    robot: str                 # the registered robot's name
    description: str           # its description file ("" for the built-in robots)
    knots: int
    force_units: str           # force or impulse
    dynamics: str              # transcription.DYNAMICS_FORMS
    hessian: str               # the request's: exact or gauss-newton
    height_distribution: str
    friction_distribution: str
    n_frictions: int           # the worst-case friction set's size
    profile_samples: int = 0   # 0: flat terrain
    interpolation: str = ""    # the profile's (terrain_profile.INTERPOLATIONS)

    def shape(self, model_key: str, stage: Stage) -> ProblemShape:
        """The NLP shape of ``stage`` on the robot whose ``RobotModel.shape_key`` is
        ``model_key``: what a solver is cached and built by."""
        return ProblemShape.of(model_key, self.knots, get_contact_handling(stage.handling),
                               self.force_units, self.n_frictions, stage.hessian,
                               self.height_distribution, self.friction_distribution,
                               self.dynamics, self.profile_samples, self.interpolation)


@dataclass(frozen=True)
class Stage:
    """One IPOPT solve of a plan, with every setting it runs with."""

    label: str
    handling: str              # the contact handling (treatments.CONTACT_HANDLINGS)
    relaxation: float          # s
    friction: float            # the mean friction it is solved at
    hessian: str               # exact or gauss-newton
    # the IPOPT options, fully layered (layered_options); warm_start_init_point only on
    # a stage that reuses multipliers
    solver_options: dict
    # whether it starts from the multipliers of the point it starts from (IPOPT
    # warm_start_init_point; used only when that point has multipliers)
    reuse_multipliers: bool = False
    running_cost: bool = True          # False: a feasibility stage (zero weights)
    friction_sigma: float | None = None   # None: the request's
    height_sigma: float | None = None
    proximal: float = 0.0              # weight of the pull towards its start states
    reference: bool = False            # part of the reference an ERM plan starts from
    # the strict stage that polishes this (final) stage's point when it misses the strict
    # complementarity conditions (a penalty or Gauss-Newton stage); None: none
    polish: Stage | None = None

    def ipopt_options(self, have_multipliers: bool) -> dict:
        """The options of this solve: without warm_start_init_point when it does not
        start from multipliers (none given, or a stage that does not reuse them)."""
        if self.reuse_multipliers and have_multipliers:
            return dict(self.solver_options)
        return {k: v for k, v in self.solver_options.items() if k != WARM_START_INIT_POINT}

    @classmethod
    def from_dict(cls, data: dict) -> Stage:
        data = dict(data)
        polish = data.pop("polish", None)
        return cls(**data, polish=cls.from_dict(polish) if polish is not None else None)


@dataclass(frozen=True)
class SolvePlan:
    """A request's problem and its stages (see the module's docstring)."""

    problem: Problem
    stages: tuple[Stage, ...]
    # the options of the ERM chain's second try (erm.fallback_solver, layered), or None
    fallback_options: dict | None = None
    # the scenario's library.stages: "final" (a start from a stored plan runs only the
    # chain's last stage) or "all"
    stored_plan_stages: str = "final"
    version: int = PLAN_VERSION

    def stages_for(self, start: Start, method: str) -> list[Stage]:
        """The stages ``start`` runs of this plan of a ``method`` request: from the
        initial guess the whole chain; from a given plan an ERM plan skips its
        reference; from a stored plan also, and with ``stored_plan_stages: final`` only
        the chain's last stage runs (of an ERM chain only when the stored plan is of
        the same method and contact handling)."""
        stages = list(self.stages)
        if start.iterate is not None and method == "erm":
            stages = [s for s in stages if not s.reference]
        if start.stored and self.stored_plan_stages == "final" and (
                method != "erm" or start.same_handling):
            return stages[-1:]
        return stages

    def fallback(self, stages: list[Stage]) -> list[Stage]:
        """The second try of the warm-started chain among ``stages`` (from its first
        warm-started stage to the end) with the fallback options; [] without them."""
        if self.fallback_options is None:
            return []
        first = next((i for i, s in enumerate(stages) if _starts_from_plan(s)), None)
        if first is None:
            return []
        return [_with_options(s, f"{FALLBACK_STAGE_PREFIX}{s.label}", self.fallback_options)
                for s in stages[first:]]

    @classmethod
    def from_dict(cls, data: dict) -> SolvePlan:
        """The inverse of ``dataclasses.asdict`` (a plan JSON's ``request.plan``)."""
        data = dict(data)
        version = data.get("version", PLAN_VERSION)
        if version != PLAN_VERSION:
            raise ValueError(f"request.plan: version {version} is not this planner's "
                             f"({PLAN_VERSION})")
        return cls(problem=Problem(**data.pop("problem")),
                   stages=tuple(Stage.from_dict(s) for s in data.pop("stages")), **data)


# why a given warm start was set aside (Start.given)
UNUSABLE_WARM_START = "the given warm start is not usable (failed, or other knots): solved cold"


@dataclass(frozen=True)
class Start:
    """Where one solve starts (see the module's docstring), as its answer reports it.

    ``source``: library.SOURCE_* (cold, a plan the caller gave, a library entry).
    ``iterate``: the start point (None: the scenario's initial guess). ``stored``: the
    point is a stored plan mapped onto the request (library.mapped_iterate), not a
    converged plan of the request's own knots taken as it is. ``same_handling``: that
    stored plan is of the request's method and contact handling. ``entry``,
    ``distance``: the library entry and library.request_distance to it. ``note``: why
    the start is not the one asked for ("" when it is).
    """

    source: str = SOURCE_COLD
    iterate: Iterate | None = None
    stored: bool = False
    same_handling: bool = False
    entry: str = ""
    distance: float = math.nan
    note: str = ""

    @classmethod
    def cold(cls, note: str = "") -> Start:
        """From the scenario's initial guess: the whole chain."""
        return cls(note=note)

    @classmethod
    def given(cls, warm_start, knots: int) -> Start:
        """From ``warm_start`` (a PlanResult or an Iterate) as it is; cold, saying so,
        when it is not usable: a failed plan, or one of other knots than ``knots``."""
        if warm_start is not None and not isinstance(warm_start, Iterate):  # a PlanResult
            warm_start = warm_start.iterate() \
                if warm_start.success and warm_start.q is not None else None
        if warm_start is None or warm_start.knots != knots:
            return cls.cold(UNUSABLE_WARM_START)
        return cls(SOURCE_PLAN, warm_start)

    @classmethod
    def stored_plan(cls, plan, req, entry: str = "",
                    distance: float = math.nan) -> Start:
        """From ``plan`` (a converged PlanResult of the same robot) mapped onto ``req``
        (a ResolvedRequest): a library entry's when ``entry`` names it, else a plan the
        caller gave (a receding-horizon re-solve's shifted plan)."""
        stored = plan.request
        return cls(SOURCE_LIBRARY if entry else SOURCE_PLAN, mapped_iterate(plan, req),
                   stored=True, entry=entry, distance=distance,
                   same_handling=(stored.method, stored.contact_handling)
                   == (req.method, req.contact_handling))


def _with_options(stage: Stage, label: str, options: dict) -> Stage:
    """``stage`` under ``label`` with ``options`` as its own (and its polish with them)."""
    def retuned(s: Stage, may_reuse: bool) -> Stage:
        return dataclasses.replace(s, solver_options=_reuse_rule(options, may_reuse),
                                   reuse_multipliers=_reuses(options, may_reuse))

    polish = stage.polish and retuned(stage.polish, _starts_from_plan(stage.polish))
    return dataclasses.replace(retuned(stage, _starts_from_plan(stage)
                                       or stage.reuse_multipliers),
                               label=label, polish=polish)


def _starts_from_plan(stage: Stage) -> bool:
    return get_contact_handling(stage.handling).starts_from_plan


def _reuses(options: dict, may_reuse: bool) -> bool:
    return may_reuse and options.get(WARM_START_INIT_POINT) == "yes"


def _reuse_rule(options: dict, may_reuse: bool) -> dict:
    """``options`` without warm_start_init_point unless the stage reuses multipliers."""
    if _reuses(options, may_reuse):
        return dict(options)
    return {k: v for k, v in options.items() if k != WARM_START_INIT_POINT}


@dataclass
class LayeredOptions:
    """The option layers of one request (see the module's docstring)."""

    scenario: dict                      # the scenario's solver
    request: dict                       # the request's solver_options
    warm: dict                          # layers of a stage that starts from a plan
    reference_later: dict | None        # reference.warm_start_solver (None: none)
    node: dict = field(default_factory=dict)   # the planner node's solver.* parameters

    def layered(self, *layers: dict | None) -> dict:
        """:func:`layered_options` with ``layers`` between the scenario's and the
        node's."""
        return layered_options(self.scenario, *layers, node_options=self.node,
                               request_options=self.request)

    def plain(self) -> dict:
        return self.layered()

    def of_kind(self, warm: bool) -> dict:
        return self.layered(self.warm if warm else None)


@dataclass
class _Draft:
    """A stage being built: its settings and its own options (None: its kind's)."""

    label: str
    handling: str
    relaxation: float
    friction: float
    own_options: dict | None = None
    running_cost: bool = True
    friction_sigma: float | None = None
    height_sigma: float | None = None
    proximal: float = 0.0
    reuse_multipliers: bool = False     # reference.warm_start_multipliers
    reference: bool = False
    hessian: str | None = None          # None: the request's


def _finish(draft: _Draft, layers: LayeredOptions, hessian: str, final: bool,
            complementarity_polish: bool = True) -> Stage:
    """The typed stage of ``draft``: its options layered and the reuse decided; a final
    stage also gets the polish it may need."""
    handling = get_contact_handling(draft.handling)
    warm = handling.starts_from_plan
    options = draft.own_options if draft.own_options is not None else layers.of_kind(warm)
    if draft.reuse_multipliers:
        # (a request or scenario that sets warm_start_init_point wins)
        options = {WARM_START_INIT_POINT: "yes", **options}
    may_reuse = warm or draft.reuse_multipliers
    stage_hessian = draft.hessian or hessian
    polish = None
    if final and complementarity_polish and (handling.strict_counterpart
                                             or stage_hessian != "exact"):
        target = handling.strict_counterpart or handling.name
        polish = _finish(_Draft(f"polish ({target}) s={draft.relaxation:g}", target,
                                draft.relaxation, draft.friction,
                                own_options=draft.own_options,
                                running_cost=draft.running_cost,
                                friction_sigma=draft.friction_sigma,
                                height_sigma=draft.height_sigma, hessian="exact"),
                         layers, hessian, final=False)
    return Stage(label=draft.label, handling=draft.handling, relaxation=draft.relaxation,
                 friction=draft.friction, hessian=stage_hessian,
                 solver_options=_reuse_rule(options, may_reuse),
                 reuse_multipliers=_reuses(options, may_reuse),
                 running_cost=draft.running_cost, friction_sigma=draft.friction_sigma,
                 height_sigma=draft.height_sigma, proximal=draft.proximal,
                 reference=draft.reference, polish=polish)


@dataclass
class ChainSettings:
    """What the method's chain of stages is made of (resolve_request fills it)."""

    method: str
    handling: str                      # the request's contact handling
    reference_handling: str
    reference_schedule: list
    relaxation_schedule: list          # the method's own stages' schedule
    friction_mean: float
    worst_case_frictions: list
    reference_pipeline: list = field(default_factory=list)   # scenario.PipelineStage
    erm_pipeline: list = field(default_factory=list)
    reference_warm_start_multipliers: bool = False


def build_stages(chain: ChainSettings, layers: LayeredOptions, hessian: str) -> tuple[Stage, ...]:
    """The method's chain: the reference's stages, then the method's own (see
    erm_planner.planner's docstring for what each method runs)."""
    method_handling = get_contact_handling(chain.handling)

    def pipeline(stages, friction, prefix="", reference=False) -> list[_Draft]:
        # one solve per relaxation of each stage, labelled "<prefix><stage>: <handling> s=.."
        return [_Draft(f"{prefix}{st.label}: {name} s={s:g}", name, s, friction,
                       own_options=options, running_cost=bool(st.running_cost),
                       friction_sigma=st.friction_sigma, height_sigma=st.height_sigma,
                       proximal=float(st.proximal), reference=reference)
                for st, name, schedule, options in stages for s in schedule]

    def reference(friction, prefix="reference") -> list[_Draft]:
        if chain.reference_pipeline:
            return pipeline(chain.reference_pipeline, friction,
                            "" if prefix == "reference" else f"{prefix} ", reference=True)
        later = layers.reference_later
        return [_Draft(f"{prefix} s={s:g}", chain.reference_handling, s, friction,
                       own_options=later if i > 0 else None,
                       reuse_multipliers=chain.reference_warm_start_multipliers and i > 0,
                       reference=True)
                for i, s in enumerate(chain.reference_schedule)]

    drafts: list[_Draft]
    if chain.method == "reference":
        drafts = reference(chain.friction_mean)
    elif chain.method == "worst-case":
        lowest = min(chain.worst_case_frictions)
        if method_handling.needs_friction_set:
            drafts = reference(chain.friction_mean) + [
                _Draft(f"robust-lcp s={s:g}", chain.handling, s, chain.friction_mean)
                for s in chain.relaxation_schedule]
        else:
            drafts = reference(lowest, prefix=f"worst-case mu={lowest:g}")
    else:
        drafts = reference(chain.friction_mean)
        if chain.erm_pipeline:
            drafts += pipeline(chain.erm_pipeline, chain.friction_mean)
        else:
            drafts += [_Draft(f"{chain.handling} s={s:g}", chain.handling, s,
                              chain.friction_mean) for s in chain.relaxation_schedule]
    return tuple(_finish(d, layers, hessian, final=i == len(drafts) - 1)
                 for i, d in enumerate(drafts))


def resolved_pipeline(stages, method: str, handling: str, schedule: list, layers: LayeredOptions,
                      error) -> list[tuple]:
    """The scenario's pipeline for ``method`` with every default filled in, as
    (stage, handling, relaxation schedule, its options layered) tuples: a stage without a
    handling takes ``handling`` (the method's), one without a schedule ``schedule`` ([0]
    for strict); its options are layered with the stage's own ``solver`` between the
    scenario's (and, for a warm-started stage, the warm layers) and the request's.
    ``error(message)`` is raised for a stage whose handling does not fit."""
    out = []
    for stage in stages:
        name = stage.handling or handling
        if name not in CONTACT_HANDLINGS or method not in CONTACT_HANDLINGS[name].methods:
            raise error(f"{method} pipeline stage {stage.label!r}: handling {name!r} is "
                        f"not one of {handlings_for(method)}")
        h = CONTACT_HANDLINGS[name]
        stage_schedule = list(stage.relaxation_schedule) if stage.relaxation_schedule \
            is not None else ([0.0] if name == "strict" else list(schedule))
        options = layers.layered(layers.warm if h.starts_from_plan else None, stage.solver)
        out.append((stage, name, stage_schedule, options))
    return out
