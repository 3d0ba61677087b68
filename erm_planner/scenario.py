"""Scenarios: the per-robot defaults in ``config/<model>.yaml``."""

from __future__ import annotations

import copy
import os
import sys
from dataclasses import MISSING, dataclass, field, fields, replace
from pathlib import Path

import yaml

from .optimization.distributions import DISTRIBUTIONS
from .optimization.treatments import FORMULATIONS
from .robots import get_robot, robot_names


def config_dir() -> Path:
    """Where the scenario YAML files live.

    ``$ERM_PLANNER_CONFIG_DIR`` if set; else the source tree's ``config/`` (editable
    installs, tests); else the installed ``share/erm_planner/config``.
    """
    env = os.environ.get("ERM_PLANNER_CONFIG_DIR")
    if env:
        return Path(env)
    source = Path(__file__).resolve().parent.parent / "config"
    if (source / "block.yaml").exists():
        return source
    installed = Path(sys.prefix) / "share" / "erm_planner" / "config"
    if installed.exists():
        return installed
    try:
        from ament_index_python.packages import get_package_share_directory
        return Path(get_package_share_directory("erm_planner")) / "config"
    except Exception:
        return source


def _section(cls, data, where: str):
    """``cls(**data)`` for a YAML mapping; an unknown key is an error naming it."""
    if data is None:
        return cls()
    if not isinstance(data, dict):
        raise ValueError(f"scenario: {where}: expected a mapping, got {data!r}")
    known = [f.name for f in fields(cls)]
    unknown = sorted(set(data) - set(known))
    if unknown:
        raise ValueError(f"scenario: {where}: unknown key{'s' if len(unknown) > 1 else ''} "
                         f"{', '.join(map(repr, unknown))}; expected one of {known}")
    return cls(**data)


def _options(value, where: str) -> dict | None:
    """A mapping of IPOPT options, or None."""
    if value is None:
        return None
    if not isinstance(value, dict):
        raise ValueError(f"scenario: {where}: expected a mapping of IPOPT options, "
                         f"got {value!r}")
    return dict(value)


def _floats(values, where: str) -> list[float]:
    try:
        return [float(v) for v in values]
    except (TypeError, ValueError):
        raise ValueError(f"scenario: {where}: expected a list of numbers, got {values!r}") \
            from None


@dataclass(frozen=True)
class TerrainSection:
    """The planner's terrain model: flat ground, mean and standard deviation of the
    height (m; sigma_phi) and of the friction coefficient (sigma_mu), and the law of
    each (a registered distribution's name: gaussian, logistic)."""

    height_mean: float = 0.0
    height_sigma: float = 0.0
    friction_mean: float = 0.5
    friction_sigma: float = 0.0
    # a terrain profile along x (terrain_profile.TerrainProfile's fields: x, height_mean,
    # height_sigma, friction_mean, friction_sigma as lists or scalars, interpolation,
    # smoothing, correlation_length); None: flat terrain with the values above
    profile: dict | None = None
    height_distribution: str = "gaussian"
    friction_distribution: str = "gaussian"

    def __post_init__(self):
        for key in ("height_distribution", "friction_distribution"):
            value = getattr(self, key)
            if value not in DISTRIBUTIONS:
                raise ValueError(f"scenario: terrain: {key}: unknown distribution {value!r}; "
                                 f"expected one of {sorted(DISTRIBUTIONS)}")


@dataclass(frozen=True)
class PipelineStage:
    """One stage of a solve pipeline (``reference.pipeline``, ``erm.pipeline``): a solve
    warm-started from the previous stage's point (the first from the initial guess, or
    from the reference for the ERM pipeline).

    ``label``: names the stage in the plan's stage reports; ``handling``: its contact
    handling (None: the method's, i.e. the reference handling, or the request's ERM
    handling); ``relaxation_schedule``: one solve per s (None: the section's schedule,
    [0] for a strict handling); ``running_cost``: False for a feasibility stage (zero
    state and control weights); ``solver``: IPOPT options of this stage (over the
    scenario's ``solver`` and ``erm.warm_start_solver``; a request's ``solver_options``
    win over them); ``friction_sigma``, ``height_sigma``: the terrain sigmas of an ERM
    stage (None: the request's), e.g. the hopper's height ERM at sigma_phi = 0.1 that
    its combined ERM starts from. ``proximal``: the weight w of a term
    0.5 h w sum_k |x_k - x_k^0|^2 that keeps the stage near its start point x^0 (0:
    none). The authors' SNOPT finds a feasibility stage's point by minimum-norm steps
    from the guess; IPOPT with no objective at all goes anywhere in the feasible set
    (docs/replay-and-study.md, "Solve pipelines").
    """

    label: str
    handling: str | None = None
    relaxation_schedule: tuple[float, ...] | None = None
    running_cost: bool = True
    solver: dict = field(default_factory=dict)
    friction_sigma: float | None = None
    height_sigma: float | None = None
    proximal: float = 0.0


def _pipeline(data, where: str) -> tuple[PipelineStage, ...]:
    """A ``pipeline`` list of stage mappings, each checked like a section."""
    if data is None:
        return ()
    if not isinstance(data, (list, tuple)):
        raise ValueError(f"scenario: {where}: expected a list of stages, got {data!r}")
    stages = []
    for i, item in enumerate(data):
        at = f"{where}[{i}]"
        if not isinstance(item, dict) or "label" not in item:
            raise ValueError(f"scenario: {at}: expected a mapping with a 'label', got {item!r}")
        stage = _section(PipelineStage, item, at)
        if not isinstance(stage.label, str) or not stage.label:
            raise ValueError(f"scenario: {at}: label: expected a non-empty string")
        if not isinstance(stage.running_cost, bool):
            raise ValueError(f"scenario: {at}: running_cost: expected true or false")
        if not isinstance(stage.solver or {}, dict):
            raise ValueError(f"scenario: {at}: solver: expected a mapping")
        sigmas = {}
        for name in ("friction_sigma", "height_sigma"):
            value = getattr(stage, name)
            if value is not None:
                value = _floats([value], f"{at}: {name}")[0]
                if not value >= 0.0:
                    raise ValueError(f"scenario: {at}: {name}: must be >= 0, got {value}")
            sigmas[name] = value
        schedule = stage.relaxation_schedule
        if schedule is not None:
            schedule = tuple(_floats(schedule, f"{at}: relaxation_schedule"))
            if not schedule or any(s < 0 for s in schedule):
                raise ValueError(f"scenario: {at}: relaxation_schedule: expected a non-empty "
                                 f"list of numbers >= 0")
        proximal = _floats([stage.proximal], f"{at}: proximal")[0]
        if not proximal >= 0.0:
            raise ValueError(f"scenario: {at}: proximal: must be >= 0, got {proximal}")
        stages.append(replace(stage, relaxation_schedule=schedule, proximal=proximal,
                              solver=dict(stage.solver or {}), **sigmas))
    return tuple(stages)


def _by_formulation(data, where: str) -> dict[str, dict]:
    """A mapping of formulation names (FORMULATIONS) to option mappings; an unknown name or
    a value that is not a mapping is an error naming it."""
    if not data:
        return {}
    if not isinstance(data, dict):
        raise ValueError(f"scenario: {where}: expected a mapping of formulation names")
    unknown = sorted(set(data) - set(FORMULATIONS))
    if unknown:
        raise ValueError(f"scenario: {where}: unknown formulations {unknown}; expected "
                         f"some of {list(FORMULATIONS)}")
    for name, options in data.items():
        if not isinstance(options or {}, dict):
            raise ValueError(f"scenario: {where}: {name}: expected a mapping of IPOPT "
                             f"options, got {options!r}")
    return {name: dict(options or {}) for name, options in data.items()}


@dataclass(frozen=True)
class ReferenceSection:
    """The reference (non-robust) solve: its relaxation schedule s_1 > ... > 0, and its
    contact handling (default: strict for a schedule of [0], else relaxed).

    ``pipeline``: the chain of stages that leads to the reference (see
    :class:`PipelineStage`), e.g. a feasibility solve without running cost, then the
    optimal solve warm-started from it; empty: one stage per ``relaxation_schedule``
    entry with ``handling``.

    ``warm_start_multipliers``: each relaxation stage after the first starts from the
    previous stage's IPOPT multipliers as well as its primal point (IPOPT
    ``warm_start_init_point``; the stages share one NLP, so every multiplier maps), a
    primal-dual continuation of the relaxation schedule (not with a ``pipeline``: an
    error). Off by default: it changes which strict optimum the hopper's schedule
    reaches (docs/notebook/performance.md, the hopper).

    ``warm_start_solver``: IPOPT options of the relaxation stages after the first (over
    the scenario's ``solver``; a request's ``solver_options`` win), e.g. a small
    barrier for stages that start from the previous stage's point (not with a
    ``pipeline``, whose stages take options of their own: an error).
    """

    relaxation_schedule: tuple[float, ...] = (0.0,)
    handling: str | None = None
    pipeline: tuple[PipelineStage, ...] = ()
    warm_start_multipliers: bool = False
    warm_start_solver: dict = field(default_factory=dict)


@dataclass(frozen=True)
class ErmSection:
    """The ERM method's defaults.

    ``default_handling``: the handling of an ERM request that sets no sigma;
    ``relaxation_schedule``: of the complementarity pairs that stay enforced;
    ``sigma_sweep``: the sigmas of the study; ``friction_sigma``: a friction sigma the
    study's ERM plans add (the hopper's combined ERM); ``warm_start_solver``: IPOPT
    options of the warm-started stages (on top of ``solver``);
    ``warm_start_multipliers``: start those stages from the previous solution's IPOPT
    multipliers too (IPOPT ``warm_start_init_point``). ``formulation``: how the ERM
    handlings keep the deterministic sliding pairs when a request names no handling:
    ``complementarity`` (the paper's constraints) or ``penalty`` (an exact penalty,
    optimization/treatments/penalty.py), or ``warm-barrier`` (the complementarity NLP
    along the IPOPT path this section gives it: the cart's).
    ``formulation_warm_start_solver``: per formulation name, the options that replace
    ``warm_start_solver`` for a request with that formulation (the cart's
    ``warm-barrier``: a small monotone barrier).
    ``fallback_solver``: when the ERM chain's last stage does not converge, the chain
    runs once more from the point it started from (the reference, with its
    multipliers) with these IPOPT options over ``solver`` (None: no second try); the
    plan's stages then list both tries, the second labelled ``fallback: ``.
    """

    default_handling: str = "erm-friction"
    formulation: str = "complementarity"
    relaxation_schedule: tuple[float, ...] = (0.0,)
    sigma_sweep: tuple[float, ...] = ()
    friction_sigma: float | None = None
    warm_start_solver: dict = field(default_factory=dict)
    warm_start_multipliers: bool = False
    pipeline: tuple[PipelineStage, ...] = ()
    formulation_warm_start_solver: dict = field(default_factory=dict)
    fallback_solver: dict | None = None


@dataclass(frozen=True)
class LibrarySection:
    """How a request that starts from a stored plan (erm_planner.library) is solved.

    ``stages``: which stages of the method's chain run from such a start: ``final``
    (the default: only the chain's last stage, the last relaxation of the schedule or
    the last stage of a pipeline; the chains before it exist to bring a cold guess
    near the strict problem, which a converged neighbouring plan already is), or
    ``all`` (the whole chain, as from the initial guess but from the plan's point). An
    ERM request always skips the reference it would solve first.
    """

    stages: str = "final"


LIBRARY_STAGES = ("all", "final")


@dataclass(frozen=True)
class WorstCaseSection:
    """The friction set of the worst-case and robust-LCP methods."""

    frictions: tuple[float, ...] = (0.3, 0.7)


@dataclass
class Scenario:
    """A robot's defaults (``config/<model>.yaml``), with typed sections."""

    model: str
    duration: float
    knots: int
    initial_state: list
    goal_state: list
    state_weights: list
    control_weights: list
    terrain: TerrainSection
    erm_weight: float
    force_units: str = "force"
    distance_scale: float = 1.0
    initial_guess: str = "linear"
    reference: ReferenceSection = field(default_factory=ReferenceSection)
    erm: ErmSection = field(default_factory=ErmSection)
    worst_case: WorstCaseSection = field(default_factory=WorstCaseSection)
    library: LibrarySection = field(default_factory=LibrarySection)
    solver: dict = field(default_factory=dict)     # IPOPT options (checked by IPOPT)
    hessian: str = "exact"                         # exact | gauss-newton
    penalty_ratio: float = 0.1                     # rho / beta of the penalty treatment
    complementarity_tolerance: float = 1e-6        # of a plan reported as converged
    # actuator limits |u_i| <= control_limits[i] (N or N m), one per control input (or
    # one for all); every config/<robot>.yaml sets them; empty = unbounded
    control_limits: list = field(default_factory=list)
    # the dynamics defect's form (optimization.transcription.DYNAMICS_FORMS): "velocity"
    # (the paper's backward Euler) or "momentum" (exact momentum balance of coordinates the
    # Lagrangian does not depend on; the cart's)
    dynamics: str = "velocity"
    # speed limits |v_i| <= velocity_limits[i] (m/s or rad/s), one per coordinate; empty =
    # unbounded (a plan whose joints turn a large angle per knot is not resolved by its
    # time grid: the cart's)
    velocity_limits: list = field(default_factory=list)
    # the state weights Q of the closed-loop TVLQR (simulation/tracking.py); empty: the
    # planner's state_weights
    tracking_state_weights: list = field(default_factory=list)
    source: str = ""

    @property
    def fingerprint(self) -> str:
        """A hash of every setting of this scenario (not its ``source``): plans solved
        under another fingerprint are not started from (erm_planner.library)."""
        import hashlib
        import json
        from dataclasses import asdict
        settings = {k: v for k, v in asdict(self).items() if k != "source"}
        text = json.dumps(settings, sort_keys=True, default=repr)
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    @property
    def reference_schedule(self) -> list[float]:
        return list(self.reference.relaxation_schedule)

    @property
    def erm_schedule(self) -> list[float]:
        return list(self.erm.relaxation_schedule)

    @property
    def default_erm_handling(self) -> str:
        return self.erm.default_handling

    @property
    def worst_case_frictions(self) -> list[float]:
        return list(self.worst_case.frictions)

    @classmethod
    def from_mapping(cls, data: dict, source: str = "") -> Scenario:
        """A scenario from its YAML mapping; unknown or missing keys are errors naming them."""
        where = source or "scenario"
        if not isinstance(data, dict):
            raise ValueError(f"scenario: {where} does not hold a mapping")
        known = [f.name for f in fields(cls) if f.name != "source"]
        unknown = sorted(set(data) - set(known))
        if unknown:
            raise ValueError(f"scenario: {where}: unknown keys {unknown}")
        required = [f.name for f in fields(cls) if f.default is MISSING
                    and f.default_factory is MISSING]
        missing = [k for k in required if k not in data]
        if missing:
            raise ValueError(f"scenario: {where}: missing keys {missing}")
        data = dict(data)
        data["terrain"] = _section(TerrainSection, data.get("terrain"), f"{where}: terrain")
        if data["terrain"].profile is not None:
            from .terrain_profile import TerrainProfile
            try:      # validated here, so a bad file fails at load, naming the field
                TerrainProfile.from_dict(data["terrain"].profile, "terrain.profile")
            except ValueError as exc:
                raise ValueError(f"scenario: {where}: {exc}") from None
        reference = _section(ReferenceSection, data.get("reference"), f"{where}: reference")
        if not isinstance(reference.warm_start_multipliers, bool):
            raise ValueError(f"scenario: {where}: reference: warm_start_multipliers: "
                             f"expected true or false, got {reference.warm_start_multipliers!r}")
        if reference.warm_start_multipliers and reference.pipeline:
            raise ValueError(f"scenario: {where}: reference: warm_start_multipliers applies to "
                             f"the relaxation_schedule; it is not supported with a pipeline")
        if not isinstance(reference.warm_start_solver or {}, dict):
            raise ValueError(f"scenario: {where}: reference: warm_start_solver: expected a "
                             f"mapping of IPOPT options, got {reference.warm_start_solver!r}")
        if reference.warm_start_solver and reference.pipeline:
            raise ValueError(f"scenario: {where}: reference: warm_start_solver applies to "
                             f"the relaxation_schedule; a pipeline's stages take a 'solver'")
        reference = replace(reference,
                            warm_start_solver=dict(reference.warm_start_solver or {}))
        data["reference"] = replace(reference, relaxation_schedule=tuple(_floats(
            reference.relaxation_schedule, f"{where}: reference: relaxation_schedule")),
            pipeline=_pipeline(reference.pipeline, f"{where}: reference: pipeline"))
        erm = _section(ErmSection, data.get("erm"), f"{where}: erm")
        data["erm"] = replace(
            erm, relaxation_schedule=tuple(_floats(erm.relaxation_schedule,
                                                   f"{where}: erm: relaxation_schedule")),
            sigma_sweep=tuple(_floats(erm.sigma_sweep, f"{where}: erm: sigma_sweep")),
            friction_sigma=None if erm.friction_sigma is None else float(erm.friction_sigma),
            warm_start_solver=dict(erm.warm_start_solver or {}),
            warm_start_multipliers=bool(erm.warm_start_multipliers),
            pipeline=_pipeline(erm.pipeline, f"{where}: erm: pipeline"),
            formulation_warm_start_solver=_by_formulation(
                erm.formulation_warm_start_solver,
                f"{where}: erm: formulation_warm_start_solver"),
            fallback_solver=_options(erm.fallback_solver, f"{where}: erm: fallback_solver"))
        worst = _section(WorstCaseSection, data.get("worst_case"), f"{where}: worst_case")
        data["worst_case"] = replace(worst, frictions=tuple(_floats(
            worst.frictions, f"{where}: worst_case: frictions")))
        library = _section(LibrarySection, data.get("library"), f"{where}: library")
        if library.stages not in LIBRARY_STAGES:
            raise ValueError(f"scenario: {where}: library: stages: expected one of "
                             f"{list(LIBRARY_STAGES)}, got {library.stages!r}")
        data["library"] = library
        data["solver"] = dict(data.get("solver") or {})
        data["control_limits"] = _floats(data.get("control_limits") or [],
                                         f"{where}: control_limits")
        data["velocity_limits"] = _floats(data.get("velocity_limits") or [],
                                          f"{where}: velocity_limits")
        nq = len(data["initial_state"]) // 2
        if data["velocity_limits"] and (len(data["velocity_limits"]) != nq
                                        or min(data["velocity_limits"]) <= 0):
            raise ValueError(f"scenario: {where}: velocity_limits: expected {nq} positive "
                             f"numbers, got {data['velocity_limits']}")
        data["tracking_state_weights"] = _floats(data.get("tracking_state_weights") or [],
                                                 f"{where}: tracking_state_weights")
        if data["tracking_state_weights"] and (
                len(data["tracking_state_weights"]) != 2 * nq
                or min(data["tracking_state_weights"]) < 0):
            raise ValueError(f"scenario: {where}: tracking_state_weights: expected {2 * nq} "
                             f"non-negative numbers, got {data['tracking_state_weights']}")
        from .optimization.transcription import DYNAMICS_FORMS
        if data.get("dynamics", "velocity") not in DYNAMICS_FORMS:
            raise ValueError(f"scenario: {where}: dynamics: expected one of "
                             f"{list(DYNAMICS_FORMS)}, got {data['dynamics']!r}")
        return cls(**data, source=source)


_YAML_CACHE: dict = {}


def _parsed_yaml(path: Path):
    """yaml.safe_load of ``path``, parsed again only when the file changes (~6 ms a request)."""
    st = path.stat()
    key = (str(path.resolve()), st.st_mtime_ns, st.st_size)
    if key not in _YAML_CACHE:
        with open(path) as f:
            _YAML_CACHE[key] = yaml.safe_load(f) or {}
    return _YAML_CACHE[key]


def load_scenario(name_or_path: str) -> Scenario:
    """Load ``config/<name>.yaml`` for a model name, or a YAML file by path.

    A robot from URDF (docs/robots.md) has its scenario in its description (inline or
    a file the description names): its name gives that one.
    """
    path = Path(name_or_path)
    if name_or_path in robot_names():
        robot = get_robot(name_or_path)
        if robot.scenario_data is not None:
            return Scenario.from_mapping(copy.deepcopy(robot.scenario_data),
                                         source=robot.scenario)
        path = config_dir() / robot.scenario
    if not path.exists():
        raise ValueError(f"scenario: no scenario file {str(path)!r}")
    return Scenario.from_mapping(copy.deepcopy(_parsed_yaml(path)), source=str(path))
