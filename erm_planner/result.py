"""Plan results and their JSON form."""

from __future__ import annotations

import os
from dataclasses import asdict, dataclass, field

import numpy as np

from .optimization.transcription import Iterate
from .diagnostics import ContactDiagnostics
from .jsonio import read_json, to_jsonable, write_json_atomic
from .library import StartReport
from .outcome import Outcome
from .request import ResolvedRequest

# Outcomes a plan can end with (SUCCESS is the only one that carries a usable plan).
OUTCOMES = tuple(o.value for o in Outcome
                 if o not in (Outcome.BUSY, Outcome.DUPLICATE_REQUEST, Outcome.UNKNOWN))


@dataclass
class StageReport:
    label: str
    handling: str
    relaxation: float
    friction: float
    outcome: Outcome
    solver_status: str
    iterations: int
    solve_time: float
    objective: float

    def __post_init__(self):
        self.outcome = Outcome.parse(self.outcome)
        if self.objective is None:          # NaN in JSON
            self.objective = float("nan")


@dataclass
class PlanResult:
    """A solved (or failed) plan.

    Arrays: ``time`` and ``q``/``v`` have one row per knot (N); ``u``,
    ``lambda_normal``, ``lambda_tangent_pos``, ``lambda_tangent_neg`` and ``gamma`` one
    row per interval (N - 1): row k acts between knot k and k+1 (zero-order hold) and
    pairs with the state at knot k+1 in the backward-Euler dynamics.
    """

    status: Outcome
    message: str
    request: ResolvedRequest
    solver_status: str = ""
    iterations: int = 0
    solve_time: float = 0.0
    cost: float = float("nan")
    erm_cost: float = 0.0
    max_complementarity_violation: float = float("nan")
    max_dynamics_residual: float = float("nan")
    coordinate_names: list = field(default_factory=list)
    control_names: list = field(default_factory=list)
    contact_names: list = field(default_factory=list)
    force_units: str = "force"
    time: np.ndarray | None = None
    q: np.ndarray | None = None
    v: np.ndarray | None = None
    u: np.ndarray | None = None
    lambda_normal: np.ndarray | None = None
    lambda_tangent_pos: np.ndarray | None = None
    lambda_tangent_neg: np.ndarray | None = None
    gamma: np.ndarray | None = None
    stages: list = field(default_factory=list)
    build_time: float = 0.0
    # The last stage's IPOPT multipliers by constraint group and variable block
    # (Transcription.multipliers_by_group), for warm starts that reuse them
    multipliers: dict | None = None
    # contact physics of the plan at the planner's terrain (erm_planner.diagnostics)
    contact: ContactDiagnostics = field(default_factory=ContactDiagnostics)
    # where the solve started: cold, or the plan library entry (and its distance)
    start: StartReport = field(default_factory=StartReport)

    ARRAYS = ("time", "q", "v", "u", "lambda_normal", "lambda_tangent_pos",
              "lambda_tangent_neg", "gamma")

    def __post_init__(self):
        self.status = Outcome.parse(self.status)
        if isinstance(self.request, dict):
            self.request = ResolvedRequest.from_dict(self.request)
        if not isinstance(self.contact, ContactDiagnostics):
            self.contact = ContactDiagnostics.from_dict(self.contact)
        if not isinstance(self.start, StartReport):
            self.start = StartReport.from_dict(self.start)

    @property
    def success(self) -> bool:
        return self.status is Outcome.SUCCESS

    @property
    def request_id(self) -> str:
        return self.request.request_id

    def iterate(self) -> Iterate:
        """This plan as a starting point for another solve (primal blocks and multipliers)."""
        assert self.q is not None and self.v is not None and self.u is not None, \
            "a result without trajectories (a refused request) has no iterate"
        assert (self.lambda_normal is not None and self.lambda_tangent_pos is not None
                and self.lambda_tangent_neg is not None and self.gamma is not None)
        return Iterate(blocks={"x": np.vstack([self.q.T, self.v.T]), "u": self.u.T,
                               "lambda_normal": self.lambda_normal.T,
                               "lambda_tangent_pos": self.lambda_tangent_pos.T,
                               "lambda_tangent_neg": self.lambda_tangent_neg.T,
                               "gamma": self.gamma.T},
                       multipliers=self.multipliers)

    @property
    def states(self) -> np.ndarray:
        """x = (q, v) per knot, N x 2nq."""
        assert self.q is not None and self.v is not None
        return np.hstack([self.q, self.v])

    def to_dict(self) -> dict:
        """JSON-ready: arrays as lists, NaN and infinity as None, enums as strings."""
        return to_jsonable(asdict(self))

    @classmethod
    def from_dict(cls, data: dict) -> PlanResult:
        data = dict(data)
        for key in cls.ARRAYS:
            if data.get(key) is not None:
                data[key] = np.asarray(data[key], dtype=float)
        if data.get("multipliers") is not None:
            data["multipliers"] = {name: np.asarray(v, dtype=float)
                                   for name, v in data["multipliers"].items()}
        for key in ("cost", "max_complementarity_violation", "max_dynamics_residual"):
            if data.get(key) is None:
                data[key] = float("nan")
        data["stages"] = [StageReport(**s) if isinstance(s, dict) else s
                          for s in data.get("stages", [])]
        return cls(**data)

    def to_json(self, path: str | os.PathLike) -> None:
        """Write atomically: a failed write never leaves a half-written file."""
        write_json_atomic(path, self.to_dict(), prefix=".plan-")

    @classmethod
    def from_json(cls, path: str | os.PathLike) -> PlanResult:
        return cls.from_dict(read_json(path))

    def summary(self) -> str:
        req = self.request
        head = f"{req.model} {req.method} ({req.contact_handling}): {self.status}"
        if self.solver_status:
            return (f"{head} [{self.solver_status}] cost={self.cost:.6g} "
                    f"iterations={self.iterations} time={self.solve_time:.3f}s "
                    f"max_compl={self.max_complementarity_violation:.2e} "
                    f"max_dyn={self.max_dynamics_residual:.2e} "
                    f"start={self.start.describe()}")
        return f"{head}: {self.message}"
