"""The robustness study of the paper (section V): plan, replay on perturbed terrain, tabulate.

For one model the study plans

* the reference (non-robust, at the mean terrain),
* ERM at each sigma of a sweep, each warm-started from the reference
  (``friction_sigma`` for the block, ``height_sigma`` for the cart and the hopper;
  the hopper's ERM also keeps the scenario's friction sigma, as in the paper),
* the worst case (the reference at the lowest friction of the set, as the paper's
  results do),

then replays each plan's controls open loop (:mod:`erm_planner.simulation`) on
every terrain of a perturbation set (frictions, height offsets, samples), and
writes to an output directory:

* ``table.csv`` and ``table.json``: per plan, the mean, standard deviation, min,
  max and range of the final position error (final x minus goal x) over the
  perturbations, the plan's status and solve time, LCP failures, and for the cart
  and the hopper the clearance statistics (mean and max over time of the lowest
  contact's distance to the terrain: the pendulum tip, the lower of toe and heel),
  from the planned trajectory and averaged over the replays;
* ``plans/*.json`` and ``replays/*.json``: every plan and replay in full;
* PNG figures: ``fig3ab_trajectories.png`` (x against time under every perturbation,
  reference vs ERM controls), ``fig3c_error_vs_sigma.png`` (mean and range of the
  final error against sigma), ``fig2_control_friction.png`` (planned control and
  friction force against time across sigma), ``fig4_terrain_distance.png`` (cart)
  or ``fig5_foot_height.png`` (hopper).

Parallelism: plans and replays are tasks run by a local process pool
(:class:`erm_planner.study.pool.MemoryBoundedPool`, one worker per core by default), or,
given ``scheduler="tcp://host:port"``, by an existing Dask distributed cluster
(``distributed.Client``); the cluster's workers must be able to import
``erm_planner``. The results do not depend on where the tasks ran: the terrain
samples are drawn here, from the seed, before any task starts.

Memory: each local worker keeps ``worker_memory_mb`` (resident memory above its
baseline, measured after each task; the rule of the planner service's solver worker,
:mod:`erm_planner.memory`) and is recycled between tasks when it cannot get back under
it. On Dask the budget is Dask's own per-worker ``memory_limit`` (``dask worker
--memory-limit``; its nanny restarts a worker beyond it and the scheduler reruns the
worker's tasks): a worker's solver cache keeps to the limit's ``target`` fraction
(``distributed.worker.memory.target``) above the worker's baseline, and a cluster whose
workers have no limit is named in a warning.
"""

from __future__ import annotations

import concurrent.futures
import csv
import math
import os
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from collections.abc import Callable

import numpy as np

from ..jsonio import write_json_atomic
from ..library import DEFAULT_MAX_BYTES, LibrarySettings, checked_candidates
from ..optimization.distributions import DISTRIBUTIONS
from ..robots import get_robot, is_description_path, robot_names
from ..scenario import load_scenario
from ..simulation.outcomes import (OUTCOMES, UPRIGHT, outcome_counts, outcome_summary,
                                   success_rate)
from ..simulation.simulator import error_stats
from ..simulation.terrain import Terrain, terrain_set
from ..terrain_profile import TerrainProfile
from .pool import MemoryBoundedPool

TABLE_COLUMNS = ("label", "method", "sigma", "plan_status", "solve_time", "replays",
                 "final_error_mean", "final_error_std", "final_error_min", "final_error_max",
                 "final_error_range", "lcp_failures", "max_lcp_residual",
                 "plan_clearance_mean", "plan_clearance_max",
                 "replay_clearance_mean", "replay_clearance_max",
                 # contact physics of the plan (erm_planner.diagnostics)
                 "min_phi", "distance_impulse_fraction", "max_phi_under_load",
                 "friction_cone_excess",
                 # how the replays ended (simulation/outcomes.py): the fraction that
                 # reached the goal, the count of each outcome, the counts as text, and
                 # the final error range over the replays that ended upright (reached or
                 # missed), the only ones whose final error measures a step taken
                 "success_rate", *OUTCOMES, "outcomes", "upright_final_error_range")
# with --closed-loop: each replay also runs under the plan's TVLQR (simulation/tracking.py);
# per loop ("open" / "closed") the final error statistics and the mean tracking RMS,
# control effort and contact-mode mismatch over the replays
LOOP_METRICS = ("tracking_rms", "control_effort", "mode_mismatch")
CLOSED_LOOP_COLUMNS = (
    "closed_final_error_mean", "closed_final_error_std", "closed_final_error_range",
    "closed_final_error_abs_mean",  "open_final_error_abs_mean",
    *(f"{loop}_{m}_mean" for m in LOOP_METRICS for loop in ("open", "closed")),
    "closed_aborted", "closed_success_rate", "closed_outcomes")


@dataclass
class StudyConfig:
    """What a study plans and replays.

    ``sigmas`` defaults to the scenario's ``erm.sigma_sweep``; ``frictions`` and
    ``height_offsets`` to the robot's study defaults
    (:attr:`erm_planner.robots.RobotSpec.study`); ``samples`` (with ``seed``) draws
    the unlisted terrain quantities from the reference request's distribution with
    ``sample_friction_sigma`` / ``sample_height_sigma`` (see
    :func:`erm_planner.simulation.terrain.terrain_set`). ``knots`` and
    ``duration`` override the scenario's horizon (for quick runs). ``workers``:
    local processes (default: one per core; 1 runs in this process).
    """

    model: str = "block"
    sigmas: list | None = None
    frictions: list | None = None
    height_offsets: list | None = None
    samples: int = 0
    seed: int = 0
    sample_friction_sigma: float = 0.0
    sample_height_sigma: float = 0.0
    dt: float | None = None
    integrator: str = "semi-implicit"
    workers: int | None = None
    scheduler: str | None = None
    knots: int | None = None
    duration: float | None = None
    worst_case: bool = True
    figures: bool = True
    max_solve_time: float | None = None
    erm_weight: float | None = None       # beta of the ERM plans; None: the scenario's
    contact_handling: str | None = None   # of the ERM plans; None: the request default
    # of the ERM plans (complementarity: the paper's; FORMULATIONS); None: the scenario's
    formulation: str | None = None
    closed_loop: bool = False             # also replay under the plans' TVLQR
    joint_stops: bool = False             # the joint limits as stops in the replays
    # each replay starts on the ground it replays (simulation/start.py), not at the
    # plan's first state
    start_on_terrain: bool = False
    # law of the uncertain height and friction of every plan (its ERM terms) and of the
    # sampled terrains; sample_distribution: of the sampled terrains only (None: the
    # plans'), to measure a plan against terrains of another law. None: the scenario's
    distribution: str | None = None
    sample_distribution: str | None = None
    # the plan library directory the plans start from and are added to (None: none; the
    # ERM plans start from the study's own reference either way); start: every
    # request's start (PlanRequest.start; cold reproduces a study without a library);
    # library_candidates: the nearest library plans each request is solved from, the
    # cheapest converged one kept (PlanLibrary's candidates)
    library: str | None = None
    library_mb: float = DEFAULT_MAX_BYTES / 1e6
    library_candidates: int = 1
    start: str | None = None
    # MB each local worker may hold above its baseline (measured; None: no budget)
    worker_memory_mb: float | None = 1024.0

    @property
    def library_settings(self) -> LibrarySettings | None:
        if not self.library:
            return None
        return LibrarySettings(str(self.library), int(self.library_mb * 1e6),
                               checked_candidates(self.library_candidates,
                                                  "library_candidates"))

    def resolved(self) -> StudyConfig:
        if self.model not in robot_names() and not is_description_path(self.model):
            raise ValueError(f"model: expected one of {list(robot_names())} or a robot "
                             f"description file (*.yaml), got {self.model!r}")
        # a description path stays the model (worker processes load it from there)
        scenario = load_scenario(get_robot(self.model).name)
        if TerrainProfile.from_dict(scenario.terrain.profile, "terrain.profile") is not None:
            # its ERM plans would follow the profile's sigmas, not the swept one, and the
            # replays here are of flat terrain: refused rather than measured wrongly
            raise ValueError(f"model: the {get_robot(self.model).name} scenario plans on a "
                             "terrain profile (terrain.profile), and the study sweeps one "
                             "scalar sigma over flat-terrain replays; study a profile with "
                             "`erm-plan terrain-demo` or erm_planner.study.terrain")
        if self.joint_stops and self.integrator != "semi-implicit":
            raise ValueError(f"joint_stops: the stops are rows of the semi-implicit step's "
                             f"LCP; use integrator semi-implicit, not {self.integrator!r}")
        checked_candidates(self.library_candidates, "library_candidates")
        defaults = get_robot(self.model).study
        out = StudyConfig(**asdict(self))
        if out.sigmas is None:
            out.sigmas = list(scenario.erm.sigma_sweep)
        out.sigmas = [float(s) for s in out.sigmas]
        if any(not (s > 0 and math.isfinite(s)) for s in out.sigmas):
            raise ValueError(f"sigmas: must be positive numbers, got {out.sigmas}")
        if out.frictions is None and out.height_offsets is None and not out.samples:
            out.frictions = _list(defaults.frictions)
            out.height_offsets = _list(defaults.height_offsets)
        if out.workers is None:
            out.workers = os.cpu_count() or 1
        if out.worker_memory_mb is not None and not (
                out.worker_memory_mb > 0 and math.isfinite(out.worker_memory_mb)):
            raise ValueError(f"worker_memory_mb: must be a positive number of MB, got "
                             f"{out.worker_memory_mb}")
        for key in ("distribution", "sample_distribution"):
            value = getattr(out, key)
            if value is not None and value not in DISTRIBUTIONS:
                raise ValueError(f"{key}: unknown distribution {value!r}; expected one of "
                                 f"{sorted(DISTRIBUTIONS)}")
        return out


def _list(values):
    return None if values is None else list(values)


@dataclass
class StudyResult:
    config: StudyConfig
    table: list                       # rows: dicts with TABLE_COLUMNS
    terrains: list                    # Terrain per replay index
    plans: dict = field(default_factory=dict)     # label -> PlanResult
    replays: dict = field(default_factory=dict)   # label -> [ReplayResult]
    output: str = ""
    wall_time: float = 0.0
    closed_loop: dict = field(default_factory=dict)   # label -> [ReplayResult] (TVLQR)

    def row(self, label: str) -> dict:
        for r in self.table:
            if r["label"] == label:
                return r
        raise KeyError(label)


# ----------------------------------------------------------------------- tasks ---
# Module-level functions, so that worker processes (local or Dask) import them.

_PLANNER = None
_PLANNER_LIBRARY: LibrarySettings | None = None    # the library _PLANNER was made with
_HOLDERS: list = []      # what _PLANNER keeps, as memory holders (kept alive here)


def _task_planner(library: LibrarySettings | None = None):
    """This worker's Planner (made anew when the library differs), its solver cache
    under the process's memory budget: the local pool's (set by its worker), else on a
    Dask worker one made from the worker's memory_limit, else none."""
    global _PLANNER, _PLANNER_LIBRARY
    from ..memory import process_budget, set_process_budget
    from ..planner import Planner
    from ..service.solver_worker import memory_holders

    if _PLANNER is None or _PLANNER_LIBRARY != library:
        budget = process_budget()
        if budget is None:
            budget = _dask_worker_budget()
            set_process_budget(budget)
        _PLANNER = Planner(library=library.open() if library is not None else None)
        _PLANNER_LIBRARY = library
        _HOLDERS[:] = memory_holders(_PLANNER)      # reported in the memory budget's fits
        if budget is not None:
            _PLANNER.solvers.memory_budget = budget
            _PLANNER.solvers.max_bytes = budget.budget
    return _PLANNER


def _dask_worker_budget():
    """On a Dask worker with a memory_limit: a MemoryBudget of the limit's target
    fraction above the worker's present RSS (the nanny enforces the limit itself)."""
    try:
        from distributed import get_worker
        worker = get_worker()
    except (ImportError, ValueError):
        return None
    import dask

    from ..memory import MemoryBudget, resident_bytes
    limit = getattr(getattr(worker, "memory_manager", None), "memory_limit", None)
    if not limit:
        return None
    target = dask.config.get("distributed.worker.memory.target", 0.6) or 0.6
    room = int(float(target) * limit) - resident_bytes()
    return MemoryBudget(max(room, 1))


def plan_task(request: dict, warm_start: dict | None = None,
              library: LibrarySettings | None = None) -> dict:
    """Solve one request (a PlanRequest as a dict); returns the PlanResult as a dict.

    ``library``: the plan library this worker's planner starts from and adds to (its
    directory shared by the pool's processes); None: no library. On a Dask worker the
    memory budget is kept here after the solve (a local pool's worker keeps it itself,
    and recycles)."""
    from ..memory import process_budget
    from ..request import PlanRequest
    from ..result import PlanResult

    planner = _task_planner(library)
    warm = PlanResult.from_dict(warm_start) if warm_start else None
    result = planner.plan(PlanRequest(**request), warm_start=warm)
    budget = process_budget()
    if budget is not None and _in_dask_worker():
        budget.fit()
    return result.to_dict()


def _in_dask_worker() -> bool:
    try:
        from distributed import get_worker
        get_worker()
        return True
    except (ImportError, ValueError):
        return False


def replay_task(plan: dict, terrains: list, dt: float | None,
                integrator: str = "semi-implicit", closed_loop: bool = False,
                joint_stops: bool = False, start_on_terrain: bool = False) -> list:
    """Replay one plan on terrains (dicts); returns ReplayResult dicts.

    ``closed_loop``: each dict also carries, under ``"closed_loop"``, the replay on the
    same terrain under the plan's TVLQR; ``joint_stops``: the joint limits as stops in
    the simulator (:class:`~erm_planner.simulation.simulator.Simulator`);
    ``start_on_terrain``: each replay starts on its terrain
    (:func:`~erm_planner.simulation.simulator.replay`)."""
    from ..result import PlanResult
    from ..simulation.simulator import replay
    from ..simulation.tracking import tvlqr

    p = PlanResult.from_dict(plan)
    gains = tvlqr(p) if closed_loop else None
    out = []
    for t in terrains:
        terrain = Terrain.from_dict(t)
        r = replay(p, terrain, dt, integrator=integrator, joint_stops=joint_stops,
                   start_on_terrain=start_on_terrain).to_dict()
        if gains is not None:
            r["closed_loop"] = replay(p, terrain, dt, integrator=integrator,
                                      controller=gains, joint_stops=joint_stops,
                                      start_on_terrain=start_on_terrain).to_dict()
        out.append(r)
    return out


# --------------------------------------------------------------------- engines ---
# Every engine is a concurrent.futures.Executor: this process (workers = 1), a local
# ProcessPoolExecutor, or a Dask cluster through distributed's ClientExecutor. The
# study only submits tasks and waits on their futures.

class _InlineExecutor(concurrent.futures.Executor):
    """Runs each task at submission, in this process (workers = 1)."""

    name = "this process"

    def submit(self, fn, /, *args, **kwargs):
        future: concurrent.futures.Future = concurrent.futures.Future()
        try:
            future.set_result(fn(*args, **kwargs))
        except BaseException as exc:
            future.set_exception(exc)
        return future


class _DaskExecutor:
    """An existing Dask distributed cluster, by scheduler address."""

    def __init__(self, address: str, say: Callable[[str], None] = print):
        from distributed import Client

        self.client = Client(address, set_as_default=False)
        self.executor = self.client.get_executor(pure=False)
        self.name = f"dask cluster at {address}"
        workers = self.client.scheduler_info().get("workers", {})
        limits = {addr: info.get("memory_limit") for addr, info in workers.items()}
        unlimited = sorted(addr for addr, limit in limits.items() if not limit)
        if unlimited:
            say(f"[study] warning: dask workers without a memory limit (their memory is "
                f"not bounded; start them with --memory-limit): {', '.join(unlimited)}")
        elif limits:
            self.name += (f" (memory_limit {min(limits.values()) / 1e6:.0f}"
                          f"-{max(limits.values()) / 1e6:.0f} MB per worker)")

    def submit(self, fn, *args):
        return self.executor.submit(fn, *args)

    def shutdown(self, wait=True, cancel_futures=False):
        self.executor.shutdown(wait=wait)
        self.client.close()


def _executor(config: StudyConfig, say: Callable[[str], None] = print):
    if config.scheduler:
        return _DaskExecutor(config.scheduler, say)
    if (config.workers or 1) <= 1:
        return _InlineExecutor()
    budget = (int(config.worker_memory_mb * 1e6) if config.worker_memory_mb is not None
              else None)
    return MemoryBoundedPool(config.workers or 1, budget, log=say)


# ----------------------------------------------------------------------- study ---

def _requests(config: StudyConfig) -> tuple[dict, list[tuple[str, float, dict]]]:
    scenario = load_scenario(get_robot(config.model).name)
    base = {"model": config.model}
    for key in ("knots", "duration", "max_solve_time", "start"):
        if getattr(config, key) is not None:
            base[key] = getattr(config, key)
    erm_weight: dict = {} if config.erm_weight is None else {
        "erm_weight": float(config.erm_weight)}
    if config.contact_handling:
        erm_weight["contact_handling"] = config.contact_handling
    if config.formulation:
        erm_weight["formulation"] = config.formulation
    if config.distribution:
        base["height_distribution"] = base["friction_distribution"] = config.distribution
    study = get_robot(config.model).study
    field_name = study.sigma_field
    reference = {**base, "method": "reference", "request_id": "reference"}
    others = []
    for s in config.sigmas or []:
        req = {**base, **erm_weight, "method": "erm", field_name: s,
               "request_id": f"erm sigma={s:g}"}
        for key in study.erm_scenario_fields:
            value = getattr(scenario.erm, key, None)
            if value is not None:
                req[key] = float(value)
        others.append((f"erm sigma={s:g}", s, req))
    if config.worst_case:
        others.append(("worst-case", float("nan"),
                       {**base, "method": "worst-case", "request_id": "worst-case"}))
    return reference, others


def _plan_clearance(model, plan) -> np.ndarray:
    height = float(plan.request.height_mean)
    return np.array([float(np.min(np.asarray(model.phi(q, height)))) for q in plan.q])


def run_study(config: StudyConfig, output: str | os.PathLike | None = None,
              progress: Callable[[str], None] | None = None) -> StudyResult:
    """Run the study; write its table, plans, replays and figures under ``output``."""
    from ..result import PlanResult

    say = progress or (lambda line: print(line, flush=True))
    config = config.resolved()
    start = time.monotonic()
    reference_req, others = _requests(config)
    scenario = load_scenario(get_robot(config.model).name)
    nominal = Terrain(friction=scenario.terrain.friction_mean,
                      height=scenario.terrain.height_mean)
    sample_law = config.sample_distribution or config.distribution
    terrains = terrain_set(nominal, config.frictions, config.height_offsets, config.samples,
                           config.seed, config.sample_friction_sigma, config.sample_height_sigma,
                           sample_law or scenario.terrain.friction_distribution,
                           sample_law or scenario.terrain.height_distribution)
    terrain_dicts = [t.to_dict() for t in terrains]
    labels = ["reference"] + [label for label, _, _ in others]
    sigma_of = {"reference": float("nan"), **{label: s for label, s, _ in others}}
    method_of = {"reference": "reference",
                 **{label: req["method"] for label, _, req in others}}
    total = 2 * len(labels)
    done_count = 0
    engine = _executor(config, say)
    say(f"[study] {config.model}: {len(labels)} plans x {len(terrains)} terrains on {engine.name}")

    plans: dict[str, PlanResult] = {}
    replays: dict[str, list] = {}
    closed: dict[str, list] = {}
    try:
        def tick(text):
            nonlocal done_count
            done_count += 1
            say(f"[study {done_count}/{total}] {text} ({time.monotonic() - start:.1f} s)")

        chunks = max(1, min(len(terrains), config.workers or 1))
        pending: dict = {}

        def submit_replays(label, plan_dict):
            parts = [terrain_dicts[i::chunks] for i in range(chunks)]
            parts = [p for p in parts if p]
            for j, part in enumerate(parts):
                pending[engine.submit(replay_task, plan_dict, part, config.dt,
                                      config.integrator, config.closed_loop,
                                      config.joint_stops, config.start_on_terrain)] = \
                    ("replay", label, j, len(parts))

        ref_future = engine.submit(plan_task, reference_req, None,
                                   config.library_settings)
        ref_dict = ref_future.result()
        plans["reference"] = PlanResult.from_dict(ref_dict)
        tick(f"planned reference: {plans['reference'].summary()}")
        warm = ref_dict if plans["reference"].success else None
        submit_replays("reference", ref_dict)
        for label, _, req in others:
            pending[engine.submit(plan_task, req, warm if req["method"] == "erm" else None,
                                  config.library_settings)] = \
                ("plan", label, 0, 1)
        parts_done: dict[str, dict] = {}
        while pending:
            done, _ = concurrent.futures.wait(
                list(pending), return_when=concurrent.futures.FIRST_COMPLETED)
            for future in done:
                kind, label, j, n_parts = pending.pop(future)
                value = future.result()
                if kind == "plan":
                    plans[label] = PlanResult.from_dict(value)
                    tick(f"planned {label}: {plans[label].summary()}")
                    if plans[label].u is not None:
                        submit_replays(label, value)
                    else:
                        replays[label] = []
                        tick(f"no replays of {label}: the plan has no trajectory")
                else:
                    parts_done.setdefault(label, {})[j] = value
                    if len(parts_done[label]) == n_parts:
                        merged, merged_closed = _merged_replays(parts_done[label],
                                                                len(terrains), n_parts)
                        replays[label] = merged
                        if config.closed_loop:
                            closed[label] = merged_closed
                        errs = error_stats([r.final_position_error for r in merged])
                        tick(f"replayed {label} on {len(merged)} terrains: "
                             f"{outcome_summary(r.outcome for r in merged)}; final error "
                             f"mean {errs['mean']:+.3f} m, range {errs['range']:.3f} m")
    finally:
        engine.shutdown(wait=True, cancel_futures=True)

    robot = get_robot(config.model)
    model = robot.model()
    table = [_table_row(config, robot, model, label, method_of[label], sigma_of[label],
                        plans[label], replays.get(label, []), closed.get(label, []))
             for label in labels]

    result = StudyResult(config=config, table=table, terrains=terrains, plans=plans,
                         replays=replays, output=str(output or ""),
                         wall_time=time.monotonic() - start, closed_loop=closed)
    if output is not None:
        _write_study(result, Path(output), labels, say)
    result.wall_time = time.monotonic() - start
    say(f"[study] done in {result.wall_time:.1f} s")
    return result


def _merged_replays(parts: dict[int, list], n_terrains: int,
                    n_parts: int) -> tuple[list, list]:
    """(open-loop, closed-loop) replays in terrain order from the replay tasks' ``parts``
    (part j holds terrains j, j + n_parts, ...; a closed-loop replay rides with its
    open-loop one)."""
    from ..simulation.simulator import ReplayResult

    merged: list = [None] * n_terrains
    merged_closed: list = [None] * n_terrains
    for jj, part in parts.items():
        for k, r in enumerate(part):
            c = r.pop("closed_loop", None)
            merged[jj + k * n_parts] = ReplayResult.from_dict(r)
            if c is not None:
                merged_closed[jj + k * n_parts] = ReplayResult.from_dict(c)
    return merged, merged_closed


def _table_row(config: StudyConfig, robot, model, label: str, method: str, sigma: float,
               plan, reps: list, closed_reps: list) -> dict:
    """One plan's row of the study's table (TABLE_COLUMNS, and CLOSED_LOOP_COLUMNS with
    ``closed_loop``)."""
    err = error_stats([r.final_position_error for r in reps])
    row = {"label": label, "method": method, "sigma": sigma,
           "plan_status": plan.status, "solve_time": float(plan.solve_time),
           "replays": len(reps),
           "final_error_mean": err["mean"], "final_error_std": err["std"],
           "final_error_min": err["min"], "final_error_max": err["max"],
           "final_error_range": err["range"],
           "lcp_failures": int(sum(len(r.lcp_failures) for r in reps)),
           "max_lcp_residual": float(max((r.max_lcp_residual for r in reps),
                                         default=float("nan")))}
    if robot.study.clearance is not None and plan.q is not None:
        c = _plan_clearance(model, plan)
        rc = [float(np.nanmean(r.clearance)) for r in reps]
        rmax = [float(np.nanmax(r.clearance)) for r in reps]
        row.update(plan_clearance_mean=float(c.mean()), plan_clearance_max=float(c.max()),
                   replay_clearance_mean=float(np.mean(rc)) if rc else float("nan"),
                   replay_clearance_max=float(np.mean(rmax)) if rmax else float("nan"))
    else:
        row.update(plan_clearance_mean=float("nan"), plan_clearance_max=float("nan"),
                   replay_clearance_mean=float("nan"), replay_clearance_max=float("nan"))
    contact = plan.contact
    row.update(min_phi=contact.min_phi,
               distance_impulse_fraction=contact.distance_impulse_fraction,
               max_phi_under_load=contact.max_phi_under_load,
               friction_cone_excess=contact.friction_cone_excess)
    row.update(_outcome_columns(reps))
    if config.closed_loop:
        row.update(_loop_columns(reps, closed_reps))
    return row


def _write_study(result: StudyResult, out: Path, labels: list[str],
                 say: Callable[[str], None]) -> None:
    """Write the study's plans, replays, table and (``figures``) figures under ``out``."""
    from ..simulation.simulator import write_replays

    config, plans, replays, closed = (result.config, result.plans, result.replays,
                                      result.closed_loop)
    (out / "plans").mkdir(parents=True, exist_ok=True)
    (out / "replays").mkdir(parents=True, exist_ok=True)
    for label in labels:
        name = _file_name(label)
        plans[label].to_json(out / "plans" / f"{name}.json")
        write_replays(out / "replays" / f"{name}.json", replays.get(label, []),
                      {"label": label, "plan": plans[label].request})
        if config.closed_loop:
            write_replays(out / "replays" / f"{name}_closed_loop.json",
                          closed.get(label, []),
                          {"label": label, "plan": plans[label].request,
                           "controller": "tvlqr"})
    write_table(result, out)
    if config.figures:
        from . import figures
        for path in figures.study_figures(result, out):
            say(f"[study] wrote {path}")
    say(f"[study] wrote {out / 'table.csv'} and {out / 'table.json'}")


def _outcome_columns(replays: list) -> dict:
    """The outcome columns of TABLE_COLUMNS for one plan's replays."""
    outcomes = [r.outcome for r in replays]
    upright = error_stats([r.final_position_error for r in replays if r.outcome in UPRIGHT])
    return {"success_rate": success_rate(outcomes), **outcome_counts(outcomes),
            "outcomes": outcome_summary(outcomes),
            "upright_final_error_range": upright["range"]}


def _loop_columns(open_loop: list, closed_loop: list) -> dict:
    """The CLOSED_LOOP_COLUMNS of one plan's open- and closed-loop replays."""
    def mean(values):                 # over the finite values, as the final-error stats
        return error_stats(values)["mean"]

    err = error_stats([r.final_position_error for r in closed_loop])
    row = {"closed_final_error_mean": err["mean"], "closed_final_error_std": err["std"],
           "closed_final_error_range": err["range"],
           "closed_final_error_abs_mean": mean([abs(r.final_position_error)
                                                for r in closed_loop]),
           "open_final_error_abs_mean": mean([abs(r.final_position_error) for r in open_loop]),
           "closed_aborted": sum(r.status == "aborted" for r in closed_loop),
           "closed_success_rate": success_rate([r.outcome for r in closed_loop]),
           "closed_outcomes": outcome_summary([r.outcome for r in closed_loop])}
    for m in LOOP_METRICS:
        row[f"open_{m}_mean"] = mean([getattr(r, m) for r in open_loop])
        row[f"closed_{m}_mean"] = mean([getattr(r, m) for r in closed_loop])
    return row


def _file_name(label: str) -> str:
    return label.replace(" sigma=", "_sigma_").replace(" ", "_").replace("/", "_")


def write_table(result: StudyResult, out: Path) -> None:
    rows = result.table
    columns = list(TABLE_COLUMNS) + (list(CLOSED_LOOP_COLUMNS) if result.config.closed_loop
                                     else [])
    with open(out / "table.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=columns)
        writer.writeheader()
        for row in rows:
            writer.writerow({k: ("" if isinstance(row[k], float) and not math.isfinite(row[k])
                                 else (f"{row[k]:.6g}" if isinstance(row[k], float) else row[k]))
                             for k in columns})
    config = asdict(result.config)
    data = {
        "model": result.config.model,
        "config": config,
        "terrains": [t.to_dict() for t in result.terrains],
        "table": rows,
        "final_errors": {label: [r.final_position_error for r in reps]
                         for label, reps in result.replays.items()},
        "closed_loop_final_errors": {
            label: [r.final_position_error for r in reps]
            for label, reps in result.closed_loop.items()},
        "wall_time": result.wall_time,
        "command": study_command(result.config, out),
    }
    write_json_atomic(out / "table.json", data, prefix=".table-")


def _values_argument(v, log: bool = False) -> str:
    """A list of numbers as ``erm-plan study`` reads it: ``first:last:count`` when evenly
    spaced (geometrically with ``log``), else comma-separated."""
    v = [float(x) for x in v]
    if len(v) > 2:
        spaced = np.geomspace(v[0], v[-1], len(v)) if log and v[0] > 0 and v[-1] > 0 \
            else np.linspace(v[0], v[-1], len(v))
        if np.allclose(v, spaced, rtol=1e-12, atol=1e-15):
            return f"{v[0]!r}:{v[-1]!r}:{len(v)}"
    return ",".join(repr(x) for x in v)


def _terrain_arguments(config: StudyConfig) -> list[str]:
    """The command line's sigmas, terrain grid and sampled terrains of ``config``."""
    values = _values_argument
    parts = []
    if config.sigmas is not None:
        parts += ["--sigmas", values(config.sigmas, log=True)]
    if config.frictions is not None:
        parts += ["--frictions", values(config.frictions)]
    if config.height_offsets is not None:
        # "=" keeps argparse from reading a leading minus as an option
        parts.append(f"--height-offsets={values(config.height_offsets)}")
    if config.samples:
        parts += ["--samples", str(config.samples), "--seed", str(config.seed)]
        if config.sample_friction_sigma:
            parts += ["--sample-friction-sigma", f"{config.sample_friction_sigma:g}"]
        if config.sample_height_sigma:
            parts += ["--sample-height-sigma", f"{config.sample_height_sigma:g}"]
    return parts


def study_command(config: StudyConfig, output) -> str:
    """The ``erm-plan study`` command line that runs ``config`` (for tables and docs)."""
    parts = ["erm-plan", "study", "--model", config.model, *_terrain_arguments(config)]
    for flag, value in (("--dt", config.dt), ("--knots", config.knots),
                        ("--duration", config.duration),
                        ("--max-solve-time", config.max_solve_time)):
        if value is not None:
            parts += [flag, f"{value:g}"]
    if config.integrator != "semi-implicit":
        parts += ["--integrator", config.integrator]
    if config.closed_loop:
        parts.append("--closed-loop")
    if config.joint_stops:
        parts.append("--joint-stops")
    if config.start_on_terrain:
        parts.append("--start-on-terrain")
    if not config.worst_case:
        parts.append("--no-worst-case")
    if config.scheduler:
        parts += ["--scheduler", config.scheduler]
    elif config.workers is not None:
        parts += ["--workers", str(config.workers)]
    parts += ["--output", str(output)]
    return " ".join(parts)


def format_table(rows: list) -> str:
    """The table as aligned text (for the terminal and the README)."""
    cols = ["label", "plan_status", "outcomes", "final_error_mean", "final_error_std",
            "final_error_range", "final_error_min", "final_error_max",
            "upright_final_error_range"]
    if any(math.isfinite(r.get("plan_clearance_mean", float("nan"))) for r in rows):
        cols += ["plan_clearance_mean", "replay_clearance_mean"]
    cols += ["min_phi", "distance_impulse_fraction", "max_phi_under_load"]
    if any("closed_final_error_mean" in r for r in rows):
        cols += ["closed_outcomes", "closed_final_error_mean", "closed_final_error_range",
                 "open_control_effort_mean", "closed_control_effort_mean",
                 "closed_tracking_rms_mean", "closed_mode_mismatch_mean"]
    cols += ["solve_time"]

    signed = {"final_error_mean", "final_error_min", "final_error_max",
              "closed_final_error_mean"}

    def fmt(col, v):
        if isinstance(v, float):
            if not math.isfinite(v):
                return ""
            if col == "solve_time":
                return f"{v:.1f}"
            return f"{v:+.3f}" if col in signed else f"{v:.3f}"
        return str(v)

    cells = [cols] + [[fmt(c, r[c]) for c in cols] for r in rows]
    widths = [max(len(row[i]) for row in cells) for i in range(len(cols))]
    return "\n".join("  ".join(c.ljust(w) for c, w in zip(row, widths)) for row in cells)
