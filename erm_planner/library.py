"""The plan library: converged plans kept with what describes their request, so that a
new request starts from the nearest plan the service already has instead of the
scenario's initial guess.

ROS-free. A :class:`PlanLibrary` is held by a :class:`~erm_planner.planner.Planner`
(``Planner(library=...)``); the planner asks it for the nearest entry of a request
(:meth:`PlanLibrary.nearest`), maps that plan onto the request's own boundary states,
horizon and knots (:func:`mapped_iterate`) and stores every converged plan it answers
(:meth:`PlanLibrary.add`).

Which entries a request may start from: only plans of the same robot (its model's
identity: the description and URDF of a robot from URDF, the module source of a
built-in robot) solved under the same scenario (a fingerprint of the scenario
mapping) with the same force units and variable layout (:func:`family_of`). An
entry of a changed URDF or scenario is therefore never used. Among those, the
nearest by :func:`request_distance`.

Persistence: with a directory, each entry is one JSON file written atomically
(``<id>.json``, format :data:`FORMAT`); a file that does not parse or is not of
this format is skipped with a warning, never loaded. The directory is read again
when it changes, so processes that share it (a study's worker pool, several
nodes) see each other's plans. ``max_bytes`` bounds the entries' total size (their
JSON text); past it the least recently used entries are evicted (their files
removed). Without a directory the library lives in memory only and starts empty.
"""

from __future__ import annotations

import hashlib
import inspect
import json
import logging
import math
import os
import threading
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .jsonio import to_jsonable, write_json_atomic
from .optimization.transcription import Iterate

if TYPE_CHECKING:
    from .result import PlanResult

LOG = logging.getLogger("erm_planner.library")

FORMAT = "erm_planner.plan_library/1"
DEFAULT_MAX_BYTES = 256 * 2**20

# How a request asks to start (PlanRequest.start):
#   library: from the nearest library plan when there is one, else cold;
#   cold:    from the scenario's initial guess (the library is not read, only added to);
#   best:    both, the cheaper converged plan answered, both reported.
START_MODES = ("library", "cold", "best")
DEFAULT_START = "library"

# What a plan started from (StartReport.source).
SOURCE_COLD = "cold"
SOURCE_LIBRARY = "library"
SOURCE_PLAN = "plan"            # a plan or iterate the caller gave (warm_start, MPC)

# The scales of request_distance: a difference of one scale in any one feature is a
# distance of 1. States in their own units (m, rad, m/s, rad/s), as are terrain
# heights and sigma_phi; a relative horizon change of 100 %; a friction change of 0.2;
# a factor of 10 in beta; a method or contact handling other than the request's.
DISTANCE_SCALES = {"state": 1.0, "height": 1.0, "height_sigma": 1.0, "friction": 0.2,
                   "friction_sigma": 0.2, "duration": 1.0, "knots": 1.0,
                   "erm_weight_decades": 1.0, "handling": 1.0, "terrain_profile": 1.0}


@dataclass
class StartReport:
    """Where a plan's solve started, as every answer reports it.

    ``mode``: the request's start (START_MODES). ``source``: what the answered plan
    started from (cold, library, plan). ``entry``: the library entry's id; ``distance``:
    :func:`request_distance` from the request to it (NaN for a cold start).
    ``note``: why a library start was not taken or did not hold (empty otherwise).
    ``alternative``: with ``start: best``, the other start's outcome (source, status,
    cost, iterations, entry).
    """

    mode: str = DEFAULT_START
    source: str = SOURCE_COLD
    entry: str = ""
    distance: float = float("nan")
    note: str = ""
    alternative: dict | None = None

    def to_dict(self) -> dict:
        return to_jsonable(asdict(self))

    @classmethod
    def from_dict(cls, data: dict | None) -> StartReport:
        if not data:
            return cls()
        data = dict(data)
        if data.get("distance") is None:
            data["distance"] = float("nan")
        return cls(**{k: v for k, v in data.items() if k in cls.__dataclass_fields__})

    def describe(self) -> str:
        """One line: ``library entry 3fa2.. (distance 0.5)``, ``cold``, with the note."""
        text = self.source
        if self.source == SOURCE_LIBRARY:
            text = f"library entry {self.entry} (distance {self.distance:.3g})"
        if self.note:
            text += f"; {self.note}"
        return text


# ---------------------------------------------------------------- what a request is
def robot_identity(model: str, description: str = "") -> str:
    """The identity of robot ``model``'s definition: a robot from URDF its model identity
    (its description and URDF), a built-in robot the hash of its module's source.
    ``description``: the robot's description file, loaded when this process has not
    registered the robot (a solver worker, a study worker)."""
    from .robots import get_robot, robot_names

    if description and model not in robot_names():
        get_robot(description)
    spec = get_robot(model)
    if spec.identity:
        return spec.identity
    try:
        source = inspect.getsource(inspect.getmodule(spec.factory))  # type: ignore[arg-type]
    except (OSError, TypeError):
        source = spec.factory.__qualname__
    return f"{model}@{hashlib.sha256(source.encode()).hexdigest()[:16]}"


def family_of(req) -> str:
    """The key of the plans ``req`` (a ResolvedRequest) may start from: the same robot
    definition, scenario and variable layout (force units, dynamics form)."""
    key = {"robot": robot_identity(req.model, req.robot_description),
           "scenario": req.scenario_fingerprint,
           "force_units": req.force_units, "dynamics": req.dynamics,
           "state_size": len(req.initial_state)}
    return hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()[:20]


def request_features(req) -> dict:
    """What describes a request for :func:`request_distance` (JSON-ready)."""
    return {"model": req.model, "method": req.method, "contact_handling": req.contact_handling,
            "initial_state": [float(x) for x in req.initial_state],
            "goal_state": [float(x) for x in req.goal_state],
            "duration": float(req.duration), "knots": int(req.knots),
            "height_mean": float(req.height_mean), "height_sigma": float(req.height_sigma),
            "friction_mean": float(req.friction_mean),
            "friction_sigma": float(req.friction_sigma), "erm_weight": float(req.erm_weight),
            "terrain_profile": _profile_key(req.terrain_profile)}


def _profile_key(profile) -> str:
    if not profile:
        return ""
    return hashlib.sha256(json.dumps(to_jsonable(profile), sort_keys=True).encode()
                          ).hexdigest()[:16]


def request_distance(a: dict, b: dict) -> float:
    """The distance between two requests' features (:func:`request_features`): the
    Euclidean norm of their differences, each divided by its DISTANCE_SCALES entry."""
    s = DISTANCE_SCALES
    terms = [np.subtract(a["initial_state"], b["initial_state"]) / s["state"],
             np.subtract(a["goal_state"], b["goal_state"]) / s["state"]]
    scalars = [(a["height_mean"] - b["height_mean"]) / s["height"],
               (a["height_sigma"] - b["height_sigma"]) / s["height_sigma"],
               (a["friction_mean"] - b["friction_mean"]) / s["friction"],
               (a["friction_sigma"] - b["friction_sigma"]) / s["friction_sigma"],
               (a["duration"] - b["duration"]) / max(a["duration"], 1e-9) / s["duration"],
               (a["knots"] - b["knots"]) / max(a["knots"], 1) / s["knots"],
               _decades(a["erm_weight"], b["erm_weight"]) / s["erm_weight_decades"],
               (0.0 if (a["method"], a["contact_handling"])
                == (b["method"], b["contact_handling"]) else 1.0) / s["handling"],
               (0.0 if a["terrain_profile"] == b["terrain_profile"] else 1.0)
               / s["terrain_profile"]]
    total = sum(float(np.dot(t, t)) for t in terms) + sum(x * x for x in scalars)
    return math.sqrt(total)


def _same_sigmas(a: dict, b: dict) -> bool:
    """Whether two requests' features are of the same contact handling and terrain
    sigmas (sigma_phi, sigma_mu): ERM plans of one robust problem's family."""
    return (a["contact_handling"] == b["contact_handling"]
            and math.isclose(a["height_sigma"], b["height_sigma"], rel_tol=1e-9, abs_tol=1e-12)
            and math.isclose(a["friction_sigma"], b["friction_sigma"], rel_tol=1e-9,
                             abs_tol=1e-12))


def _decades(x: float, y: float) -> float:
    if x <= 0 or y <= 0:
        return 0.0 if x == y else 1.0
    return math.log10(x / y)


# ---------------------------------------------------------------- mapping a plan
def mapped_iterate(plan, req) -> Iterate:
    """The start point of ``req`` (a ResolvedRequest) from a converged ``plan`` (a
    PlanResult of the same robot), on ``req``'s own knots, horizon and boundary states.

    Retimed and interpolated: each trajectory is taken as a function of the phase
    s = t / T and sampled at the request's knots (states) or interval midpoints (the
    per-interval blocks); velocities are scaled by T_plan / T_req; contact impulses
    (force_units impulse) by the ratio of the knot steps. Shifted: the positions
    move by (1 - s) dq0 + s dqf, the boundary offsets of the request from the mapped
    plan; the velocities by the drift (dqf - dq0) / T of that shift (so the kinematic
    rows of the dynamics stay consistent), then by (1 - s) dv0 + s dvf, their own
    boundary offsets after it. The multipliers are kept only
    when the knots are the same (their layout depends on them)."""
    N = int(req.knots)
    T = float(req.duration)
    t_plan = np.asarray(plan.time, dtype=float)
    T_plan = float(t_plan[-1])
    s_plan = t_plan / T_plan
    s = np.linspace(0.0, 1.0, N)
    nq = int(np.shape(plan.q)[1])
    q = _resample(np.asarray(plan.q, dtype=float), s_plan, s)
    v = _resample(np.asarray(plan.v, dtype=float), s_plan, s) * (T_plan / T)
    x0, xf = np.asarray(req.initial_state, dtype=float), np.asarray(req.goal_state, dtype=float)
    dq0, dqf = x0[:nq] - q[0], xf[:nq] - q[-1]
    q = q + (1.0 - s)[:, None] * dq0 + s[:, None] * dqf
    v = v + ((dqf - dq0) / T)[None, :]
    dv0, dvf = x0[nq:] - v[0], xf[nq:] - v[-1]
    v = v + (1.0 - s)[:, None] * dv0 + s[:, None] * dvf
    mid_plan = 0.5 * (s_plan[1:] + s_plan[:-1])
    mid = 0.5 * (s[1:] + s[:-1])
    impulse = (T / (N - 1)) / (T_plan / (len(t_plan) - 1)) \
        if getattr(plan, "force_units", "force") == "impulse" else 1.0
    blocks = {"x": np.vstack([q.T, v.T])}
    for name in ("u", "lambda_normal", "lambda_tangent_pos", "lambda_tangent_neg", "gamma"):
        values = np.asarray(getattr(plan, name), dtype=float)
        mapped = _resample(values, mid_plan, mid)
        if name.startswith("lambda"):
            mapped = mapped * impulse
        elif name == "gamma":
            mapped = mapped * (T_plan / T)       # a sliding speed
        blocks[name] = mapped.T
    same_layout = len(t_plan) == N and plan.multipliers is not None
    return Iterate(blocks=blocks, multipliers=dict(plan.multipliers) if same_layout else None)


def _resample(values: np.ndarray, at: np.ndarray, to: np.ndarray) -> np.ndarray:
    """Rows of ``values`` (one per point of ``at``) linearly interpolated at ``to``."""
    if values.shape[0] == to.size and np.allclose(at, to):
        return values.copy()
    return np.stack([np.interp(to, at, values[:, j]) for j in range(values.shape[1])],
                    axis=1) if values.shape[1] else np.zeros((to.size, 0))


def shifted_plan(plan, knot: int, state=None):
    """The tail of ``plan`` from ``knot`` on, its time starting at 0 (a receding-horizon
    re-solve's start), with its first state replaced by ``state`` when given."""
    import dataclasses

    k = int(knot)
    time_ = np.asarray(plan.time, dtype=float)[k:] - float(plan.time[k])
    q, v = np.array(plan.q[k:], dtype=float), np.array(plan.v[k:], dtype=float)
    if state is not None:
        nq = q.shape[1]
        q[0], v[0] = state[:nq], state[nq:]
    tail = {name: np.array(getattr(plan, name)[k:], dtype=float)
            for name in ("u", "lambda_normal", "lambda_tangent_pos", "lambda_tangent_neg",
                         "gamma")}
    return dataclasses.replace(plan, time=time_, q=q, v=v, multipliers=None, **tail)


# ---------------------------------------------------------------- the library
def checked_candidates(value, name: str = "candidates") -> int:
    """``value`` as the number of library entries a request is solved from; a
    ValueError naming ``name`` (the field, flag or parameter it came from) below 1."""
    if isinstance(value, bool) or int(value) != value or int(value) < 1:
        raise ValueError(f"{name}: must be a whole number of at least 1 (the nearest "
                         f"library plans each request is solved from), got {value}")
    return int(value)


@dataclass(frozen=True)
class LibrarySettings:
    """How a process that plans opens its library (picklable: the node's solver worker
    and a study's workers open their own). ``directory`` "": in memory only.
    ``candidates``: as :class:`PlanLibrary`'s."""

    directory: str = ""
    max_bytes: int = DEFAULT_MAX_BYTES
    candidates: int = 1

    def __post_init__(self):
        checked_candidates(self.candidates)

    def open(self) -> PlanLibrary:
        return PlanLibrary(self.directory or None, max_bytes=self.max_bytes,
                           candidates=self.candidates)


@dataclass
class LibraryEntry:
    """One stored plan: its id, family, request features and the plan itself."""

    id: str
    family: str
    features: dict
    plan: PlanResult
    created: float = field(default_factory=time.time)
    used: float = field(default_factory=time.time)
    size: int = 0                 # bytes of its JSON text

    def document(self) -> dict:
        return {"format": FORMAT, "id": self.id, "family": self.family,
                "features": self.features, "created": self.created,
                "plan": self.plan.to_dict()}


class PlanLibrary:
    """Converged plans by family; the nearest one of a request is its start.

    ``directory``: where entries persist (None: in memory only). ``max_bytes``: the
    budget of the entries' JSON text, least recently used evicted past it.
    ``max_distance``: entries farther than this from a request are not used (inf: any
    entry of the family). ``candidates``: how many entries (:meth:`starts_for`) the
    planner solves a request from, answering the cheapest converged plan (1: the
    nearest only; more costs each one's solve). Thread-safe.
    """

    def __init__(self, directory: str | os.PathLike | None = None,
                 max_bytes: int = DEFAULT_MAX_BYTES, max_distance: float = math.inf,
                 candidates: int = 1):
        self.candidates = checked_candidates(candidates)
        self.directory = Path(directory).expanduser() if directory else None
        self.max_bytes = int(max_bytes)
        self.max_distance = float(max_distance)
        self._entries: dict[str, LibraryEntry] = {}
        self._lock = threading.RLock()
        self._seen: dict[str, tuple[int, int]] = {}     # file name -> (mtime_ns, size)
        self._skipped: set[str] = set()
        self.evictions = 0
        if self.directory is not None:
            self.directory.mkdir(parents=True, exist_ok=True)
            self._scan()

    # -- reading -----------------------------------------------------------------------
    def __len__(self) -> int:
        with self._lock:
            self._scan()
            return len(self._entries)

    @property
    def bytes(self) -> int:
        """The entries' total size (their JSON text), what ``max_bytes`` bounds."""
        with self._lock:
            return sum(e.size for e in self._entries.values())

    def entries(self) -> list[LibraryEntry]:
        with self._lock:
            self._scan()
            return list(self._entries.values())

    def nearest(self, req, method: str | None = None, within: float | None = None,
                same_sigmas: bool = False) -> tuple[LibraryEntry, float] | None:
        """The nearest entry of ``req``'s family (of ``method`` when given; with the
        request's contact handling and terrain sigmas when ``same_sigmas``; within
        ``within``, else ``max_distance``) and its distance, or None."""
        ranked = self._ranked(req, method, within, same_sigmas)
        if not ranked:
            return None
        ranked[0][0].used = time.time()
        return ranked[0]

    def _ranked(self, req, method: str | None = None, within: float | None = None,
                same_sigmas: bool = False) -> list[tuple[LibraryEntry, float]]:
        """The entries :meth:`nearest` chooses among, nearest first (ties by id)."""
        family = family_of(req)
        features = request_features(req)
        limit = self.max_distance if within is None else within
        with self._lock:
            self._scan()
            found = []
            for entry in self._entries.values():
                if entry.family != family or (method is not None
                                              and entry.features["method"] != method):
                    continue
                if same_sigmas and not _same_sigmas(features, entry.features):
                    continue
                d = request_distance(features, entry.features)
                if d <= limit:
                    found.append((entry, d))
        return sorted(found, key=lambda match: (match[1], match[0].id))

    def start_for(self, req) -> tuple[LibraryEntry, float] | None:
        """The entry ``req`` starts from: the first of :meth:`starts_for`, or None."""
        starts = self.starts_for(req, 1)
        return starts[0] if starts else None

    def starts_for(self, req, count: int) -> list[tuple[LibraryEntry, float]]:
        """The ``count`` entries ``req`` may start from, in the order it prefers them.

        An ERM request starts from the nearest ERM plans of its own terrain sigmas and
        contact handling (its own request's plan first, at distance 0), through the
        chain's final stage; then from the nearest reference plans, whose ERM chain it
        then runs as a cold ERM plan runs it from its reference: starts from ERM plans
        of other sigmas reach other local optima, cheaper or far costlier
        (docs/plan-library.md); then from the nearest plans of any method. Any other
        request starts only from the nearest plans of its own method, else cold: a
        reference started from an ERM plan (of a problem with other residual terms)
        lands at costlier optima than its cold chain reaches."""
        if req.method != "erm":
            tiers = [self._ranked(req, method=req.method)]
        else:
            tiers = [self._ranked(req, method="erm", same_sigmas=True),
                     self._ranked(req, method="reference"), self._ranked(req)]
        chosen: list[tuple[LibraryEntry, float]] = []
        for match in (m for tier in tiers for m in tier):
            if len(chosen) == count:
                break
            if all(match[0].id != c[0].id for c in chosen):
                chosen.append(match)
        now = time.time()
        for entry, _ in chosen:
            entry.used = now
        return chosen

    def status(self) -> dict:
        """What ``~/status`` and the benches report of the library."""
        with self._lock:
            return {"entries": len(self._entries), "bytes": self.bytes,
                    "max_bytes": self.max_bytes, "evictions": self.evictions,
                    "candidates": self.candidates,
                    "directory": str(self.directory) if self.directory else ""}

    # -- writing -----------------------------------------------------------------------
    def add(self, req, plan) -> LibraryEntry | None:
        """Keep converged ``plan`` of ``req``; a plan of the same request replaces the
        older one. Returns the entry (None for a plan that is not a success)."""
        if not plan.success or plan.q is None:
            return None
        features = request_features(req)
        family = family_of(req)
        entry_id = hashlib.sha256(json.dumps([family, features], sort_keys=True)
                                  .encode()).hexdigest()[:16]
        entry = LibraryEntry(entry_id, family, features, plan)
        text = json.dumps(to_jsonable(entry.document()))
        entry.size = len(text)
        if entry.size > self.max_bytes:
            LOG.warning("plan library: a plan of %d bytes is over the budget of %d bytes; "
                        "not kept", entry.size, self.max_bytes)
            return None
        with self._lock:
            self._entries[entry_id] = entry
            if self.directory is not None:
                path = self.directory / f"{entry_id}.json"
                write_json_atomic(path, entry.document(), prefix=".entry-")
                st = path.stat()
                self._seen[path.name] = (st.st_mtime_ns, st.st_size)
            self._evict()
        return entry

    def clear(self) -> None:
        with self._lock:
            for entry_id in list(self._entries):
                self._remove(entry_id)

    def _evict(self) -> None:
        while self.bytes > self.max_bytes and len(self._entries) > 1:
            oldest = min(self._entries.values(), key=lambda e: (e.used, e.id))
            self._remove(oldest.id)
            self.evictions += 1

    def _remove(self, entry_id: str) -> None:
        self._entries.pop(entry_id, None)
        if self.directory is not None:
            path = self.directory / f"{entry_id}.json"
            self._seen.pop(path.name, None)
            try:
                path.unlink()
            except FileNotFoundError:
                pass

    # -- the directory -----------------------------------------------------------------
    def _scan(self) -> None:
        """Load entries written since the last scan (by this or another process) and
        forget those whose files are gone."""
        if self.directory is None:
            return
        try:
            names = {p.name: p for p in self.directory.glob("*.json")}
        except OSError as exc:
            LOG.warning("plan library: cannot read %s: %s", self.directory, exc)
            return
        for name in list(self._seen):
            if name not in names:
                self._seen.pop(name)
                self._entries.pop(name[:-len(".json")], None)
        for name, path in names.items():
            try:
                st = path.stat()
            except OSError:
                continue
            stamp = (st.st_mtime_ns, st.st_size)
            if self._seen.get(name) == stamp:
                continue
            self._seen[name] = stamp
            entry = self._read(path)
            if entry is not None:
                entry.size = st.st_size
                self._entries[entry.id] = entry
        self._evict()

    def _read(self, path: Path) -> LibraryEntry | None:
        from .result import PlanResult

        try:
            with open(path) as f:
                doc = json.load(f)
            if not isinstance(doc, dict) or doc.get("format") != FORMAT:
                raise ValueError(f"not a plan library entry of format {FORMAT!r}")
            if doc.get("id") != path.stem:
                raise ValueError("its id does not match its file name")
            plan = PlanResult.from_dict(doc["plan"])
            if not plan.success or plan.q is None:
                raise ValueError("its plan is not a converged one")
            features = doc["features"]
            if not isinstance(features, dict) or "goal_state" not in features:
                raise ValueError("its request features are missing")
            return LibraryEntry(doc["id"], str(doc["family"]), features, plan,
                                created=float(doc.get("created", 0.0)),
                                used=float(doc.get("created", 0.0)))
        except Exception as exc:      # a damaged or foreign file is skipped, never loaded
            if path.name not in self._skipped:
                self._skipped.add(path.name)
                LOG.warning("plan library: skipping %s: %s", path, exc)
            return None
