"""Plan results and their JSON form."""

from __future__ import annotations

import json
import os
import tempfile
from dataclasses import asdict, dataclass, field

import numpy as np

# Outcomes a plan can end with ("success" is the only one that carries a usable plan).
OUTCOMES = ("success", "invalid_request", "unknown_model", "unknown_method", "invalid_terrain",
            "invalid_state", "invalid_horizon", "solver_failed", "infeasible", "max_iterations",
            "timeout", "numerical_error", "canceled")


@dataclass
class StageReport:
    label: str
    handling: str
    relaxation: float
    friction: float
    outcome: str
    solver_status: str
    iterations: int
    solve_time: float
    objective: float


@dataclass
class PlanResult:
    """A solved (or failed) plan.

    Arrays: ``time`` and ``q``/``v`` have one row per knot (N); ``u``,
    ``lambda_normal``, ``lambda_tangent_pos``, ``lambda_tangent_neg`` and ``gamma`` one
    row per interval (N - 1): row k acts between knot k and k+1 (zero-order hold) and
    pairs with the state at knot k+1 in the backward-Euler dynamics.
    """

    status: str
    message: str
    request: dict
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

    ARRAYS = ("time", "q", "v", "u", "lambda_normal", "lambda_tangent_pos",
              "lambda_tangent_neg", "gamma")

    @property
    def success(self) -> bool:
        return self.status == "success"

    @property
    def request_id(self) -> str:
        return str(self.request.get("request_id", ""))

    @property
    def states(self) -> np.ndarray:
        """x = (q, v) per knot, N x 2nq."""
        return np.hstack([self.q, self.v])

    def to_dict(self) -> dict:
        out = {}
        for key, value in asdict(self).items():
            if isinstance(value, np.ndarray):
                value = value.tolist()
            elif key == "multipliers" and value is not None:
                value = {name: np.asarray(v).tolist() for name, v in value.items()}
            elif isinstance(value, float) and not np.isfinite(value):
                value = None
            out[key] = value
        return out

    @classmethod
    def from_dict(cls, data: dict) -> "PlanResult":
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
        path = os.fspath(path)
        directory = os.path.dirname(os.path.abspath(path))
        fd, tmp = tempfile.mkstemp(prefix=".plan-", suffix=".json", dir=directory)
        try:
            with os.fdopen(fd, "w") as f:
                json.dump(self.to_dict(), f, indent=1)
            os.replace(tmp, path)
        except BaseException:
            if os.path.exists(tmp):
                os.unlink(tmp)
            raise

    @classmethod
    def from_json(cls, path: str | os.PathLike) -> "PlanResult":
        with open(path) as f:
            return cls.from_dict(json.load(f))

    def summary(self) -> str:
        req = self.request
        head = (f"{req.get('model')} {req.get('method')} ({req.get('contact_handling')}): "
                f"{self.status}")
        if self.status in ("success", "solver_failed", "infeasible", "max_iterations",
                           "timeout", "canceled", "numerical_error") and self.solver_status:
            return (f"{head} [{self.solver_status}] cost={self.cost:.6g} "
                    f"iterations={self.iterations} time={self.solve_time:.3f}s "
                    f"max_compl={self.max_complementarity_violation:.2e} "
                    f"max_dyn={self.max_dynamics_residual:.2e}")
        return f"{head}: {self.message}"
