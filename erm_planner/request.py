"""Plan requests: what a user asks for, validated and completed from the scenario."""

from __future__ import annotations

import copy
import json
import math
import dataclasses
from dataclasses import asdict, dataclass, field, fields, replace

import numpy as np

from .optimization.distributions import DISTRIBUTIONS
from .optimization.transcription import HESSIANS
from .optimization.treatments import (CONTACT_HANDLINGS, FORMULATIONS, default_handling,
                                      handlings_for)
from .library import DEFAULT_START, START_MODES
from .outcome import REQUEST_ERRORS, Outcome
from .robots import get_robot, is_description_path, robot_names
from .scenario import Scenario, load_scenario
from .solve_plan import (WARM_START_INIT_POINT, ChainSettings, LayeredOptions, Problem,
                         SolvePlan, build_stages, resolved_pipeline)
from .terrain_profile import TerrainProfile, TerrainProfileError

METHODS = ("reference", "erm", "worst-case")
MAX_KNOTS = 1001
MAX_DURATION = 60.0
MAX_SIGMA = 100.0
MAX_FRICTION = 10.0
MAX_HEIGHT = 100.0
MAX_STATE_ABS = 1e4
MAX_CONTROL_LIMIT = 1e6      # N or N m: the largest actuator limit a request may set
MAX_FRICTION_SET = 50      # the robust LCP adds 2 constraints per friction, knot and contact
# how far (m) a contact of the start or goal state may lie inside the terrain it is planned
# on before the request is refused, beyond 3 sigma_phi of the terrain's height there (a
# state that deep inside an uncertain terrain is still one of the terrains it describes)
PENETRATION_TOLERANCE = 0.005
PENETRATION_SIGMAS = 3.0
LIMIT_TOLERANCE = 1e-9     # a state this close outside a joint or speed limit is on it


# the version of ResolvedRequest.to_json's form
RESOLVED_REQUEST_VERSION = 1


class InvalidRequestError(ValueError):
    """A request field is missing, out of range or inconsistent.

    ``code`` is the :class:`~erm_planner.outcome.Outcome` (one of
    :data:`~erm_planner.outcome.REQUEST_ERRORS`: invalid_request, unknown_model,
    unknown_method, invalid_terrain, invalid_state, invalid_horizon); ``field`` names
    the field.
    """

    def __init__(self, code: Outcome | str, field_name: str, message: str):
        super().__init__(f"{field_name}: {message}")
        self.code = Outcome(code)
        if self.code not in REQUEST_ERRORS:
            raise ValueError(f"{self.code!r} is not a request error")
        self.field = field_name


@dataclass
class PlanRequest:
    """A planning request. ``None`` fields take the scenario's defaults.

    Attributes:
        model: a registered robot (block, cart, hopper, or one loaded from a
            description), or the path of a robot description file (*.yaml,
            docs/robots.md), loaded and registered under its name.
        method: reference (non-robust), erm, or worst-case.
        contact_handling: override of the method's contact handling
            (strict, relaxed, erm-friction, erm-distance, erm-combined, robust-lcp).
        friction_mean, friction_sigma: the friction coefficient's mean and standard
            deviation (sigma_mu).
        height_mean, height_sigma: the terrain height (m) and the standard deviation
            of the contact distance phi (sigma_phi, m).
        erm_weight: beta.
        initial_state, goal_state: (q, v), 2 nq values each.
        duration (s), knots: the horizon and its number of knots N.
        worst_case_frictions: the friction set of the worst-case method.
        max_solve_time: wall-clock limit (s) for the whole plan; 0/None = none.
        control_limits: actuator limits, |u_i| <= control_limits[i] (one value: every
            input); None = the scenario's ``control_limits``.
        solver_options: IPOPT option overrides.
        request_id: echoed back in the result.
        hessian: exact or gauss-newton second derivatives (default: the scenario's).
        formulation: complementarity (the paper's) or penalty (the sliding
            complementarity as an exact penalty): the form of the ERM method's default
            contact handling (default: the scenario's ``erm.formulation``); or
            warm-barrier (the complementarity NLP, solved along the IPOPT path the
            scenario gives that name: the cart's default; in a scenario that gives it
            no options, the same as complementarity). A scenario may give a
            formulation warm-start options of its own
            (``erm.formulation_warm_start_solver``: the cart's ``warm-barrier``).
        height_distribution, friction_distribution: the law of the uncertain height and
            friction (a registered distribution: gaussian, logistic), with the mean and
            standard deviation above; the ERM terms and the simulator's sampled
            terrains use it (default: the scenario's ``terrain`` section, else gaussian).
        terrain_profile: a terrain profile along x (a
            :class:`~erm_planner.terrain_profile.TerrainProfile` or its dict: x,
            height_mean, height_sigma, friction_mean, friction_sigma per sample); it
            replaces the scalar height and friction fields for the contacts. None: the
            scenario's ``terrain.profile``; an empty one (``{}`` or an empty x): flat.
        start: where the solve starts (erm_planner.library.START_MODES): ``library``
            (the default: the nearest plan of the planner's plan library, mapped onto
            this request, else the initial guess), ``cold`` (the scenario's initial
            guess; reproduces the answer of a planner without a library) or ``best``
            (both; the cheaper converged plan is answered, both are reported).
    """

    model: str = "block"
    method: str = "reference"
    contact_handling: str | None = None
    friction_mean: float | None = None
    friction_sigma: float | None = None
    height_mean: float | None = None
    height_sigma: float | None = None
    erm_weight: float | None = None
    initial_state: list | None = None
    goal_state: list | None = None
    duration: float | None = None
    knots: int | None = None
    worst_case_frictions: list | None = None
    max_solve_time: float | None = None
    solver_options: dict = field(default_factory=dict)
    request_id: str = ""
    hessian: str | None = None
    formulation: str | None = None
    control_limits: list | None = None
    height_distribution: str | None = None
    friction_distribution: str | None = None
    terrain_profile: dict | TerrainProfile | None = None
    start: str | None = None

    def to_dict(self) -> dict:
        out = asdict(self)
        if isinstance(self.terrain_profile, TerrainProfile):
            out["terrain_profile"] = self.terrain_profile.to_dict()
        return out


@dataclass
class ResolvedRequest:
    """A validated request with every default filled in."""

    request_id: str
    model: str
    method: str
    contact_handling: str
    friction_mean: float
    friction_sigma: float
    height_mean: float
    height_sigma: float
    erm_weight: float
    initial_state: list
    goal_state: list
    duration: float
    knots: int
    worst_case_frictions: list
    max_solve_time: float
    relaxation_schedule: list
    reference_schedule: list
    force_units: str
    distance_scale: float
    state_weights: list
    control_weights: list
    initial_guess: str
    # the solve plan (erm_planner.solve_plan): the problem and its stages, each with
    # its handling, relaxation, sigmas, proximal weight and fully layered IPOPT options
    plan: SolvePlan
    # second derivatives IPOPT uses: exact, or gauss-newton (optimization.transcription)
    hessian: str = "exact"
    # rho / beta of the penalty treatment (optimization/treatments/penalty.py)
    penalty_ratio: float = 0.1
    formulation: str = "complementarity"
    # the handling of the reference stages (the reference method's own, or the reference
    # an ERM / worst-case plan starts from)
    reference_handling: str = "strict"
    # largest complementarity violation (max of a*b, -a, -b over the pairs kept) of a plan
    # reported as converged; a penalty or Gauss-Newton solve above it is polished
    complementarity_tolerance: float = 1e-6
    # the non-penetrating distance ERM (treatments/nonpenetrating.py): phi * lambda_N <=
    # standoff_distance (m) * standoff_load * weight
    standoff_distance: float = 0.01
    standoff_load: float = 0.01
    # |u_i| <= control_limits[i] (N or N m), one per control input (empty: unbounded);
    # variable bounds of u
    control_limits: list = field(default_factory=list)
    # how the transcription writes the dynamics defect (transcription.DYNAMICS_FORMS): the
    # scenario's
    dynamics: str = "velocity"
    # |v_i| <= velocity_limits[i] (m/s or rad/s), one per coordinate (empty: unbounded);
    # variable bounds of v, the scenario's
    velocity_limits: list = field(default_factory=list)
    # Q of the closed-loop TVLQR (simulation/tracking.py), the scenario's; empty: the
    # state weights
    tracking_state_weights: list = field(default_factory=list)
    # a robot from URDF: the absolute path of its description file (docs/robots.md), so a
    # process that has not registered the robot (the node's solver worker, a study
    # worker, a replay) can load it; "" for the built-in robots
    robot_description: str = ""
    # the laws of the uncertain height and friction (optimization/distributions)
    height_distribution: str = "gaussian"
    friction_distribution: str = "gaussian"
    # the terrain profile (TerrainProfile.to_dict(), validated), or None: flat terrain at
    # height_mean with friction_mean
    terrain_profile: dict | None = None
    # where the solve starts (PlanRequest.start)
    start: str = "library"
    # Scenario.fingerprint of the scenario resolved against: a stored plan is a start
    # only for requests of the same fingerprint (erm_planner.library)
    scenario_fingerprint: str = ""

    def to_dict(self) -> dict:
        return asdict(self)

    def to_json(self) -> str:
        """The request as versioned JSON text, ``{"version": RESOLVED_REQUEST_VERSION,
        "request": to_dict()}`` (what a planned trajectory carries)."""
        return json.dumps({"version": RESOLVED_REQUEST_VERSION, "request": self.to_dict()},
                          separators=(",", ":"))

    @classmethod
    def from_json(cls, text: str) -> ResolvedRequest:
        """The inverse of :meth:`to_json`; a ValueError says what does not fit."""
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ValueError(f"request: not JSON ({exc})") from None
        if not isinstance(data, dict) or not isinstance(data.get("request"), dict):
            raise ValueError('request: expected a JSON object {"version": ..., '
                             '"request": {...}}')
        if data.get("version") != RESOLVED_REQUEST_VERSION:
            raise ValueError(f"request: version {data.get('version')!r} is not this "
                             f"planner's ({RESOLVED_REQUEST_VERSION})")
        return cls.from_dict(data["request"])

    @property
    def profile(self) -> TerrainProfile | None:
        """The terrain profile as a TerrainProfile (None: flat terrain).

        Built and validated once, not on every access (the planner, the simulator and
        the replay read it several times per plan): kept beside a copy of the
        ``terrain_profile`` it was built from, and built again only when that field no
        longer equals the copy (assigned anew or edited in place). The cache is no
        dataclass field, so ``to_dict`` / JSON, ``==`` and ``repr`` never see it; it is
        set with ``object.__setattr__`` (so it keeps working if the class is frozen) and left out
        of pickles and copies (:meth:`__getstate__`).
        """
        source = self.terrain_profile
        cached = self.__dict__.get(_PROFILE_CACHE)
        if cached is not None and _equal(cached[0], source):
            return cached[1]
        profile = TerrainProfile.from_dict(source)
        object.__setattr__(self, _PROFILE_CACHE, (copy.deepcopy(source), profile))
        return profile

    def __getstate__(self) -> dict:
        """Pickles and copies (the solver worker's requests) without the profile cache."""
        state = dict(self.__dict__)
        state.pop(_PROFILE_CACHE, None)
        return state

    @classmethod
    def from_dict(cls, data: dict) -> ResolvedRequest:
        """The inverse of :meth:`to_dict` (a plan JSON's ``request``). Keys this version
        does not know are an error naming them; fields with a default may be missing."""
        if not isinstance(data.get("plan"), (dict, SolvePlan)):
            raise ValueError("request: no solve plan ('plan'): a plan written before "
                             "requests carried their solve plan; plan its request again")
        names = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - names)
        if unknown:
            raise ValueError(f"request: unknown keys {unknown}")
        plan = data["plan"]
        try:
            if isinstance(plan, dict):
                plan = SolvePlan.from_dict(plan)
            return cls(**{**data, "plan": plan})
        except TypeError as exc:
            raise ValueError(f"request: {exc}") from None

    @property
    def step(self) -> float:
        """The knot step h = duration / (knots - 1)."""
        return self.duration / (self.knots - 1)


_PROFILE_CACHE = "_profile_cache"     # ResolvedRequest.profile's (source copy, profile)


def _equal(a, b) -> bool:
    """``a == b`` for the profile cache: False where it cannot say (numpy arrays)."""
    try:
        return bool(a == b)
    except (TypeError, ValueError):
        return False


def _finite(value, field_name, code="invalid_request", lower=None, upper=None,
            lower_open=False) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise InvalidRequestError(code, field_name, f"expected a number, got {value!r}") from None
    if not math.isfinite(x):
        raise InvalidRequestError(code, field_name, f"must be finite, got {x}")
    if lower is not None and (x <= lower if lower_open else x < lower):
        rel = ">" if lower_open else ">="
        raise InvalidRequestError(code, field_name, f"must be {rel} {lower}, got {x}")
    if upper is not None and x > upper:
        raise InvalidRequestError(code, field_name, f"must be <= {upper}, got {x}")
    return x


def _state(values, field_name, nx) -> list:
    try:
        arr = np.asarray(values, dtype=float).ravel()
    except (TypeError, ValueError):
        raise InvalidRequestError("invalid_state", field_name,
                                  f"expected {nx} numbers, got {values!r}") from None
    if arr.size != nx:
        raise InvalidRequestError("invalid_state", field_name,
                                  f"expected {nx} values (q and v), got {arr.size}")
    if not np.all(np.isfinite(arr)):
        raise InvalidRequestError("invalid_state", field_name, "must be finite")
    if np.any(np.abs(arr) > MAX_STATE_ABS):
        raise InvalidRequestError("invalid_state", field_name,
                                  f"values must be within +-{MAX_STATE_ABS:g}")
    return arr.tolist()


def _control_limits(values, nu: int) -> list[float]:
    """Actuator limits: ``nu`` positive values (or one, for every input), at most
    MAX_CONTROL_LIMIT each."""
    try:
        arr = np.asarray(values, dtype=float).ravel()
    except (TypeError, ValueError):
        raise InvalidRequestError("invalid_request", "control_limits",
                                  f"expected {nu} numbers, got {str(values)[:80]!r}") from None
    if arr.size == 0:
        return []                        # the scenario sets none: unbounded
    if arr.size == 1:
        arr = np.full(nu, arr[0])
    if arr.size != nu:
        raise InvalidRequestError("invalid_request", "control_limits",
                                  f"expected {nu} values (one per control input) or one, "
                                  f"got {arr.size}")
    if not np.all(np.isfinite(arr)) or np.any(arr <= 0) or np.any(arr > MAX_CONTROL_LIMIT):
        raise InvalidRequestError("invalid_request", "control_limits",
                                  f"each must be > 0 and <= {MAX_CONTROL_LIMIT:g}, "
                                  f"got {arr.tolist()[:8]}{' ...' if arr.size > 8 else ''}")
    return arr.tolist()


def _distribution(value, field_name: str) -> str:
    """A registered distribution's name, else an error naming the field and the names."""
    if not isinstance(value, str) or value not in DISTRIBUTIONS:
        raise InvalidRequestError("invalid_terrain", field_name,
                                  f"unknown distribution {value!r}; expected one of "
                                  f"{sorted(DISTRIBUTIONS)}")
    return value


def _is_integer(value) -> bool:
    if isinstance(value, bool):
        return False
    if isinstance(value, (int, np.integer)):
        return True
    return isinstance(value, float) and value.is_integer()


def _pick(value, default):
    return default if value is None else value


def _with_formulation(handling: str, formulation: str) -> str:
    """The scenario's default ERM handling in the request's formulation."""
    uncertain = set(CONTACT_HANDLINGS[handling].uncertain)
    return default_handling("erm", uncertain, formulation) or handling


def _registered_model(request: PlanRequest) -> PlanRequest:
    """``request`` with its model a registered robot's name (a description file is
    loaded and registered), else INVALID_REQUEST / UNKNOWN_MODEL; its method checked."""
    if isinstance(request.model, str) and is_description_path(request.model):
        try:   # a robot description file: loaded and registered under its name
            robot = get_robot(request.model)
        except ValueError as exc:
            raise InvalidRequestError("invalid_request", "model", str(exc)) from None
        request = replace(request, model=robot.name)
    if not isinstance(request.model, str) or request.model not in robot_names():
        raise InvalidRequestError("unknown_model", "model",
                                  f"unknown model {request.model!r}; expected one of "
                                  f"{list(robot_names())} or a robot description file "
                                  f"(*.yaml)")
    if not isinstance(request.method, str) or request.method not in METHODS:
        raise InvalidRequestError("unknown_method", "method",
                                  f"unknown method {request.method!r}; expected one of "
                                  f"{list(METHODS)}")
    return request


@dataclass(frozen=True)
class _TerrainValues:
    """The request's terrain after the scenario's defaults, checked."""

    friction_mean: float
    friction_sigma: float
    height_mean: float
    height_sigma: float
    height_distribution: str
    friction_distribution: str


def _terrain_values(request: PlanRequest, terrain) -> _TerrainValues:
    return _TerrainValues(
        friction_mean=_finite(_pick(request.friction_mean, terrain.friction_mean),
                              "friction_mean", "invalid_terrain", 0.0, MAX_FRICTION,
                              lower_open=True),
        friction_sigma=_finite(_pick(request.friction_sigma, terrain.friction_sigma),
                               "friction_sigma", "invalid_terrain", 0.0, MAX_SIGMA),
        height_mean=_finite(_pick(request.height_mean, terrain.height_mean),
                            "height_mean", "invalid_terrain", -MAX_HEIGHT, MAX_HEIGHT),
        height_sigma=_finite(_pick(request.height_sigma, terrain.height_sigma),
                             "height_sigma", "invalid_terrain", 0.0, MAX_SIGMA),
        height_distribution=_distribution(
            request.height_distribution or terrain.height_distribution,
            "height_distribution"),
        friction_distribution=_distribution(
            request.friction_distribution or terrain.friction_distribution,
            "friction_distribution"))


def _knots(request: PlanRequest, scenario: Scenario) -> int:
    knots_value = _pick(request.knots, scenario.knots)
    if not _is_integer(knots_value):
        raise InvalidRequestError("invalid_horizon", "knots",
                                  f"expected an integer, got {knots_value!r}")
    knots = int(knots_value)
    if not 2 <= knots <= MAX_KNOTS:
        raise InvalidRequestError("invalid_horizon", "knots",
                                  f"must be between 2 and {MAX_KNOTS}, got {knots}")
    return knots


def _worst_case_frictions(request: PlanRequest, scenario: Scenario) -> list[float]:
    frictions = _pick(request.worst_case_frictions, scenario.worst_case_frictions)
    if not isinstance(frictions, (list, tuple)) or len(frictions) == 0:
        raise InvalidRequestError("invalid_terrain", "worst_case_frictions",
                                  "expected a non-empty list of friction coefficients")
    if len(frictions) > MAX_FRICTION_SET:
        raise InvalidRequestError("invalid_terrain", "worst_case_frictions",
                                  f"at most {MAX_FRICTION_SET} frictions, got {len(frictions)}")
    return [_finite(m, "worst_case_frictions", "invalid_terrain", 0.0, MAX_FRICTION,
                    lower_open=True) for m in frictions]


def _request_profile(request: PlanRequest, scenario: Scenario):
    """The request's terrain profile (None: flat); a worst-case plan takes none."""
    profile = _terrain_profile(request.terrain_profile, scenario)
    if profile is not None and request.method == "worst-case":
        raise InvalidRequestError("invalid_terrain", "terrain_profile",
                                  "the worst-case method plans over a friction set on flat "
                                  "terrain; a terrain profile needs method reference or erm")
    return profile


def _formulation(request: PlanRequest, scenario: Scenario) -> str:
    formulation = _pick(request.formulation, scenario.erm.formulation)
    if formulation not in FORMULATIONS:
        raise InvalidRequestError("invalid_request", "formulation",
                                  f"expected one of {list(FORMULATIONS)}, got {formulation!r}")
    return formulation


def _scenario_reference_handling(scenario: Scenario) -> str:
    """The scenario's reference handling (default: strict for the schedule [0],
    else relaxed), checked to be one."""
    handling = scenario.reference.handling or (
        "strict" if scenario.reference_schedule == [0.0] else "relaxed")
    if handling not in handlings_for("reference"):
        raise InvalidRequestError("invalid_request", "scenario",
                                  f"reference.handling {handling!r} is not a "
                                  f"reference handling: {handlings_for('reference')}")
    return handling


def _default_erm_handling(terrain: _TerrainValues, profile, formulation: str,
                          scenario: Scenario) -> str:
    """An ERM request's handling when it names none: the one for its uncertain
    parameters (the profile's, on a profile) in its formulation, else the scenario's."""
    uncertain = {name for name, sigma in (("friction_sigma", terrain.friction_sigma),
                                          ("height_sigma", terrain.height_sigma)) if sigma > 0}
    if profile is not None:       # the profile's sigmas, not the scalar ones
        uncertain = ({"friction_sigma"} if profile.has_friction_uncertainty
                     else set()) | ({"height_sigma"} if profile.has_height_uncertainty
                                    else set())
    return (default_handling("erm", uncertain, formulation)
            or _with_formulation(scenario.default_erm_handling, formulation))


def _named_handling(request: PlanRequest) -> str | None:
    """The contact handling the request names (None: none), checked to be one."""
    handling = request.contact_handling or None
    if handling is not None and handling not in CONTACT_HANDLINGS:
        raise InvalidRequestError("unknown_method", "contact_handling",
                                  f"unknown contact handling {handling!r}; expected one of "
                                  f"{sorted(CONTACT_HANDLINGS)}")
    return handling


def _contact_handling(request: PlanRequest, handling: str | None, reference_handling: str,
                      terrain: _TerrainValues, profile, formulation: str,
                      scenario: Scenario) -> str:
    """The request's contact handling: ``handling`` (the one it names) or the default,
    checked against its method."""
    if handling is None:
        handling = (_default_erm_handling(terrain, profile, formulation, scenario)
                    if request.method == "erm" else reference_handling)
    allowed = handlings_for(request.method)
    if handling not in allowed:
        raise InvalidRequestError("unknown_method", "contact_handling",
                                  f"{handling!r} does not fit method {request.method!r}; "
                                  f"expected one of {list(allowed)}")
    return handling


def _start_and_hessian(request: PlanRequest, scenario: Scenario) -> tuple[str, str]:
    start = _pick(request.start or None, DEFAULT_START)
    if start not in START_MODES:
        raise InvalidRequestError("invalid_request", "start",
                                  f"expected one of {list(START_MODES)} (empty: "
                                  f"{DEFAULT_START}), got {start!r}")
    hessian = _pick(request.hessian, scenario.hessian)
    if hessian not in HESSIANS:
        raise InvalidRequestError("invalid_request", "hessian",
                                  f"expected one of {list(HESSIANS)}, got {hessian!r}")
    return start, hessian


def resolve_request(request: PlanRequest, scenario: Scenario | None = None, *,
                    node_options: dict | None = None) -> ResolvedRequest:
    """Validate ``request`` and fill its defaults from ``scenario`` (or config/<model>.yaml).
    ``node_options``: the planner node's IPOPT options (its ``solver.*`` parameters), a
    layer under the request's own ``solver_options`` (solve_plan.layered_options)."""
    request = _registered_model(request)
    scenario = scenario or load_scenario(request.model)
    if scenario.model != request.model:
        raise InvalidRequestError("invalid_request", "scenario",
                                  f"scenario is for model {scenario.model!r}, "
                                  f"request is for {request.model!r}")
    nq, nu, _ = get_robot(request.model).dimensions
    nx = 2 * nq
    terrain = _terrain_values(request, scenario.terrain)
    friction_mean, friction_sigma = terrain.friction_mean, terrain.friction_sigma
    height_distribution = terrain.height_distribution
    friction_distribution = terrain.friction_distribution
    erm_weight = _finite(_pick(request.erm_weight, scenario.erm_weight), "erm_weight",
                         "invalid_request", 0.0, 1e12)
    duration = _finite(_pick(request.duration, scenario.duration), "duration",
                       "invalid_horizon", 0.0, MAX_DURATION, lower_open=True)
    knots = _knots(request, scenario)
    initial_state = _state(_pick(request.initial_state, scenario.initial_state),
                           "initial_state", nx)
    goal_state = _state(_pick(request.goal_state, scenario.goal_state), "goal_state", nx)
    frictions = _worst_case_frictions(request, scenario)
    max_solve_time = _finite(_pick(request.max_solve_time, 0.0), "max_solve_time",
                             "invalid_request", 0.0, 86400.0)
    profile = _request_profile(request, scenario)
    named_handling = _named_handling(request)
    formulation = _formulation(request, scenario)
    reference_schedule = scenario.reference_schedule
    reference_handling = _scenario_reference_handling(scenario)
    handling = _contact_handling(request, named_handling, reference_handling, terrain,
                                 profile, formulation, scenario)
    if request.method == "reference" or (request.method == "worst-case"
                                         and "reference" in CONTACT_HANDLINGS[handling].methods):
        reference_handling = handling
    if reference_handling == "strict":
        reference_schedule = [0.0]
    schedule = scenario.erm_schedule if request.method == "erm" else reference_schedule
    if not isinstance(request.solver_options, dict):
        raise InvalidRequestError("invalid_request", "solver_options", "expected a mapping")
    control_limits = _control_limits(_pick(request.control_limits, scenario.control_limits),
                                     nu)
    state_weights = [float(w) for w in scenario.state_weights]
    control_weights = [float(w) for w in scenario.control_weights]
    start, hessian = _start_and_hessian(request, scenario)
    resolved = ResolvedRequest(
        request_id=str(request.request_id or ""), model=request.model, method=request.method,
        robot_description=get_robot(request.model).source,
        contact_handling=handling, friction_mean=friction_mean, friction_sigma=friction_sigma,
        height_mean=terrain.height_mean, height_sigma=terrain.height_sigma,
        erm_weight=erm_weight,
        initial_state=initial_state, goal_state=goal_state, duration=duration, knots=knots,
        worst_case_frictions=frictions, max_solve_time=max_solve_time,
        relaxation_schedule=schedule, reference_schedule=reference_schedule,
        force_units=scenario.force_units, distance_scale=float(scenario.distance_scale),
        state_weights=state_weights, control_weights=control_weights,
        initial_guess=scenario.initial_guess, control_limits=control_limits,
        plan=_solve_plan(request, scenario, handling, reference_handling, schedule,
                         reference_schedule, formulation, hessian, knots, friction_mean,
                         frictions, height_distribution, friction_distribution, profile,
                         dict(node_options or {})),
        hessian=hessian, formulation=formulation, reference_handling=reference_handling,
        penalty_ratio=scenario.penalty_ratio,
        complementarity_tolerance=scenario.complementarity_tolerance,
        height_distribution=height_distribution, friction_distribution=friction_distribution,
        dynamics=scenario.dynamics, velocity_limits=list(scenario.velocity_limits),
        tracking_state_weights=list(scenario.tracking_state_weights),
        terrain_profile=None if profile is None else profile.to_dict(),
        start=start, scenario_fingerprint=scenario.fingerprint)
    check_states_and_sizes(resolved)
    return resolved


def check_states_and_sizes(req: ResolvedRequest) -> None:
    """The checks of a resolved request against its robot, before anything is solved:

    * the per-state and per-control vectors have the robot's sizes (``state_weights``:
      2 nq, ``control_weights``: nu), else INVALID_REQUEST naming the expected count;
    * the start and the goal (``initial_state``, ``goal_state``) lie within the robot's
      joint limits (its configuration bounds: a URDF's <limit>, a description's
      ``joint_bounds``) and the scenario's ``velocity_limits``, else INVALID_STATE
      naming the coordinate, its value and its limits;
    * no contact of the start or the goal lies deeper inside the terrain than
      PENETRATION_TOLERANCE + PENETRATION_SIGMAS sigma_phi (phi from the model's
      contact positions against the request's terrain: flat at ``height_mean``, or its
      terrain profile's surface), else INVALID_STATE naming the contact and the depth.

    Each error names the field and the fix.
    """
    spec = get_robot(req.model)
    model = spec.model()
    nq, nu = model.nq, model.nu
    coordinates = list(model.coordinate_names)
    if len(req.state_weights) != 2 * nq:
        raise InvalidRequestError(
            "invalid_request", "state_weights",
            f"expected {2 * nq} values (one per state: q then v of the {nq} coordinates "
            f"{coordinates}), got {len(req.state_weights)}; fix the scenario's "
            f"state_weights")
    if len(req.control_weights) != nu:
        raise InvalidRequestError(
            "invalid_request", "control_weights",
            f"expected {nu} values (one per control input {list(model.control_names)}), "
            f"got {len(req.control_weights)}; fix the scenario's control_weights")
    speeds = np.asarray(req.velocity_limits, dtype=float)
    profile = req.profile
    for field_name in ("initial_state", "goal_state"):
        state = np.asarray(getattr(req, field_name), dtype=float)
        q, v = state[:nq], state[nq:]
        for i, name in enumerate(coordinates):
            lo, hi = float(model.q_lower[i]), float(model.q_upper[i])
            if not lo - LIMIT_TOLERANCE <= q[i] <= hi + LIMIT_TOLERANCE:
                raise InvalidRequestError(
                    "invalid_state", field_name,
                    f"coordinate {i} ({name}) = {q[i]:.6g} is outside its joint limits "
                    f"[{lo:.6g}, {hi:.6g}] (the robot's configuration bounds); give a "
                    f"value within them")
            if speeds.size and abs(v[i]) > speeds[i] + LIMIT_TOLERANCE:
                raise InvalidRequestError(
                    "invalid_state", field_name,
                    f"velocity {nq + i} ({name}) = {v[i]:.6g} exceeds the scenario's "
                    f"velocity_limits[{i}] = {speeds[i]:.6g}; give a speed within it")
        positions = np.asarray(model.contact_positions(q), dtype=float).reshape(2, -1)
        px, pz = positions[0], positions[1]
        phi: np.ndarray
        sigma: np.ndarray
        surface: np.ndarray
        if profile is None:
            phi = pz - req.height_mean
            sigma = np.full(px.shape, req.height_sigma)
            surface = np.full(px.shape, req.height_mean)
        else:
            phi = np.asarray(profile.distance(px, pz), dtype=float).reshape(-1)
            sigma = np.asarray(profile.evaluate("height_sigma", px), dtype=float).reshape(-1)
            surface = np.asarray(profile.evaluate("height_mean", px), dtype=float).reshape(-1)
        allowed = PENETRATION_TOLERANCE + PENETRATION_SIGMAS * sigma
        deepest = int(np.argmin(phi + allowed))
        if phi[deepest] < -allowed[deepest]:
            raise InvalidRequestError(
                "invalid_state", field_name,
                f"contact {model.contact_names[deepest]!r} is {-phi[deepest]:.4g} m inside "
                f"the terrain (phi = {phi[deepest]:.4g} m at x = {px[deepest]:.4g}, the "
                f"terrain's height there {surface[deepest]:.4g} m); at most "
                f"{allowed[deepest]:.4g} m is accepted ({PENETRATION_TOLERANCE:g} m + "
                f"{PENETRATION_SIGMAS:g} sigma_phi): raise the state's contacts to the "
                f"terrain or set the terrain's height (height_mean / terrain_profile) "
                f"where the robot stands")


def _terrain_profile(value, scenario: Scenario) -> TerrainProfile | None:
    """The request's terrain profile (None: the scenario's; empty: flat), validated; a
    bad one is INVALID_TERRAIN naming the field (``terrain_profile.height_sigma``)."""
    if value is None:
        value = scenario.terrain.profile
    try:
        return TerrainProfile.from_dict(value)
    except TerrainProfileError as exc:
        raise InvalidRequestError("invalid_terrain", exc.field,
                                  str(exc).split(": ", 1)[1]) from None


def _solve_plan(request: PlanRequest, scenario: Scenario, handling: str,
                reference_handling: str, schedule: list, reference_schedule: list,
                formulation: str, hessian: str, knots: int, friction_mean: float,
                frictions: list, height_distribution: str, friction_distribution: str,
                profile: TerrainProfile | None, node_options: dict) -> SolvePlan:
    """The request's solve plan (erm_planner.solve_plan): its problem, its stages and
    their IPOPT options, layered from the scenario's, the node's (``node_options``)
    and the request's."""
    # an ERM request's formulation may name warm-start options of its own in the
    # scenario (the cart's); the formulation is the ERM method's setting, so the other
    # methods' warm stages (robust LCP, chance constraints) keep erm.warm_start_solver
    warm_start_solver = (scenario.erm.formulation_warm_start_solver.get(
        formulation, scenario.erm.warm_start_solver) if request.method == "erm"
        else scenario.erm.warm_start_solver)
    # a warm-started stage (ERM, robust LCP) starts from the previous solution's
    # multipliers as well when the scenario sets erm.warm_start_multipliers
    multipliers = {WARM_START_INIT_POINT: "yes"} if scenario.erm.warm_start_multipliers \
        else {}
    layers = LayeredOptions(
        scenario=scenario.solver, request=request.solver_options,
        warm={**warm_start_solver, **multipliers}, reference_later=None, node=node_options)
    if scenario.reference.warm_start_solver:
        layers.reference_later = layers.layered(scenario.reference.warm_start_solver)

    def error(message: str) -> InvalidRequestError:
        return InvalidRequestError("invalid_request", "scenario", message)

    # the reference pipeline's warm stages keep erm.warm_start_solver (the formulation
    # is the ERM stages' setting)
    reference_layers = dataclasses.replace(
        layers, warm={**scenario.erm.warm_start_solver, **multipliers})
    chain = ChainSettings(
        method=request.method, handling=handling, reference_handling=reference_handling,
        reference_schedule=reference_schedule, relaxation_schedule=schedule,
        friction_mean=friction_mean, worst_case_frictions=frictions,
        reference_pipeline=resolved_pipeline(scenario.reference.pipeline, "reference",
                                             reference_handling, reference_schedule,
                                             reference_layers, error),
        erm_pipeline=resolved_pipeline(scenario.erm.pipeline, "erm", handling,
                                       scenario.erm_schedule, layers, error)
        if request.method == "erm" else [],
        reference_warm_start_multipliers=scenario.reference.warm_start_multipliers)
    fallback = (layers.layered({WARM_START_INIT_POINT: "yes"}, scenario.erm.fallback_solver)
                if scenario.erm.fallback_solver is not None and request.method == "erm"
                else None)
    robot = get_robot(request.model)
    problem = Problem(robot=request.model, description=robot.source, knots=knots,
                      force_units=scenario.force_units, dynamics=scenario.dynamics,
                      hessian=hessian, height_distribution=height_distribution,
                      friction_distribution=friction_distribution,
                      n_frictions=len(frictions),
                      profile_samples=profile.samples if profile is not None else 0,
                      interpolation=profile.interpolation if profile is not None else "")
    return SolvePlan(problem=problem, stages=build_stages(chain, layers, hessian),
                     fallback_options=fallback, stored_plan_stages=scenario.library.stages)
